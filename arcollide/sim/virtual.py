"""Virtual collisions: external torques added to a collision-free log as the observer sees them.

A virtual collision is a contact force ``F(t)`` (N, world frame, fixed
direction) at a point fixed on one link, turned into joint torque through
the model's point Jacobian along the log's own positions,
``tau_ext(t) = J_p(q(t))^T F(t)``
(:func:`arcollide.robot.dynamics.point_jacobian`), and added to the log the
way the momentum observer sees an external torque: the measured motor
torque becomes ``tau_m - tau_ext`` with ``q`` and ``q'`` unchanged. With the
observer's convention ``M q'' + C q' + g + tau_F = tau_m + tau_ext``
(:mod:`arcollide.detect.filters`, :mod:`arcollide.robot.dynamics`) the same
motion under an extra external torque needs exactly ``tau_ext`` less from
the motors, so the residual moves by ``+tau_ext`` seen through ``K/(s + K)``:
exact for the observer's equations.

What it leaves out is the controller's reaction to a real contact: a
position-controlled arm that is pushed falls behind its target, so a real
collision raises the velocity error (and the velocity-error gate's response
to it) and changes the motion that friction and the model terms see.
``tests/benchmarks/bench_virtual.py`` measures the difference against the
simulator's closed-loop collisions.

Shapes (``kind`` / ``shape``):

* ``hard`` / ``half_sine``: an impact, ``sin(pi s)`` over 5 to 50 ms;
* ``soft`` / ``push``: a hand pressing the arm, raised-cosine rise and fall
  over a quarter of the duration each, flat between (the simulator's push);
* ``soft`` / ``clamp``: a body part pinned against the arm, force rising
  linearly over 70 % of the duration while the arm drives into it, holding
  for 20 % and released over the last 10 %; soft contacts last 0.3 to 2 s.

Contact points are drawn on each link's surface along the segment from its
joint to the next joint origin (the model has no link geometry), mirroring
:func:`arcollide.sim.collisions.contact_sites`; on the last link the segment
ends at the tool point 5 cm out from the flange. Directions are random,
turned against the point's motion when it moves faster than 5 cm/s (as the
simulator does: a contact resists the motion that made it).

Everything is a plain function of arrays and :class:`~arcollide.logs.JointLog`;
every draw comes from ``numpy.random.SeedSequence`` of the caller's seed, so
a plan is the same for the same inputs and seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from arcollide.errors import SimError
from arcollide.logs.jointlog import JointLog
from arcollide.logs.phases import PHASES, motion_phases
from arcollide.robot.model import RobotModel

KINDS = ("hard", "soft")
"""Contact kinds: ``hard`` (impacts, transient in ISO/TS 15066 terms), ``soft`` (quasi-static)."""
LABEL_KINDS = {"hard": "impact", "soft": "push"}
"""The ``kind`` a labels sidecar gives each kind (the simulator's vocabulary, which tune and evaluate read)."""
SHAPES = {"hard": ("half_sine",), "soft": ("push", "clamp")}
"""Force profiles of each kind."""
HARD_DURATION_S = (0.005, 0.050)
"""Impact durations, s: a stiff contact's half-sine lasts a few ms, a padded one tens of ms."""
SOFT_DURATION_S = (0.3, 2.0)
"""Push and clamp durations, s: from a quick shove to a hand held against the arm."""
SURFACE_RADIUS_M = 0.05
"""Contact points lie this far off the line between joint origins: the link's surface (as the simulator)."""
TOOL_OFFSET_M = 0.05
"""The last link's segment ends this far out from the flange along its z axis (the simulator's tool point)."""
SEGMENT_RANGE = (0.1, 1.0)
"""Fraction of the segment from the joint (0) to the next joint origin (1) where contact points are drawn."""
MOVING_POINT_SPEED = 0.05
"""m/s: above it a contact's direction is turned against the point's motion (as the simulator)."""
PUSH_EDGE = 0.25
"""Fraction of a push's duration taken by its raised-cosine rise, and again by its fall."""
CLAMP_RISE, CLAMP_RELEASE = 0.7, 0.1
"""Fractions of a clamp's duration: linear rise, then plateau, then linear release."""
PHASE_FILTER_S = 0.02
"""Time constant, s, of the low-pass on the measured velocity that stands in for a missing target: long against
the encoder-step noise of a differentiated position (1 ms samples), short against a start or a reversal."""


@dataclass(frozen=True)
class VirtualCollision:
    """One virtual contact on one log.

    Attributes
    ----------
    kind : str
        ``hard`` or ``soft``.
    shape : str
        ``half_sine``, ``push`` or ``clamp``.
    start : float
        Onset in s on the log's clock.
    duration : float
        Length in s.
    link : int
        0-based link index (the body moved by joint ``link``).
    point : ndarray, shape (3,)
        Contact point in the link frame, m.
    direction : ndarray, shape (3,)
        Unit force direction in the world frame.
    peak_force : float
        Largest force magnitude, N.
    peak_tau_ext : ndarray, shape (n,)
        Largest ``|tau_ext|`` per joint over the contact, N m (model order).
    phase : str
        Motion phase at onset (:data:`arcollide.logs.phases.PHASES`).
    """

    kind: str
    shape: str
    start: float
    duration: float
    link: int
    point: np.ndarray
    direction: np.ndarray
    peak_force: float
    peak_tau_ext: np.ndarray
    phase: str

    @property
    def end(self) -> float:
        """End time in s."""
        return self.start + self.duration

    def magnitude(self, t) -> np.ndarray:
        """Force magnitude in N at times ``t`` (s); zero outside the contact."""
        return self.peak_force * force_profile(self.shape, (np.asarray(t, dtype=float) - self.start) / self.duration)


@dataclass(frozen=True)
class TrialSpec:
    """What a trial is before it has a place in a log: kind, shape, link, point, force, duration.

    Attributes
    ----------
    kind, shape : str
        See :class:`VirtualCollision`.
    link : int
        0-based link index.
    point : ndarray, shape (3,)
        Contact point in the link frame, m.
    peak_force : float
        N.
    duration : float
        s.
    direction : ndarray, shape (3,)
        Unit direction drawn for it (world frame), turned against the
        point's motion at the onset when it moves.
    """

    kind: str
    shape: str
    link: int
    point: np.ndarray
    peak_force: float
    duration: float
    direction: np.ndarray


@dataclass(frozen=True)
class VirtualGrid:
    """The trials to draw: every link x kind x force, ``trials`` times each.

    Attributes
    ----------
    forces : tuple of float
        Peak contact forces in N, each > 0 and finite.
    links : tuple of int or None
        0-based links to touch; None: every link.
    kinds : tuple of str
        Subset of :data:`KINDS`.
    trials : int
        Trials per link, kind and force (>= 1).
    hard_duration_s, soft_duration_s : (float, float)
        Duration ranges in s, drawn uniformly.
    soft_shapes : tuple of str
        The soft contacts' shapes, taken in turn (subset of ``SHAPES["soft"]``).
    """

    forces: tuple[float, ...]
    links: tuple[int, ...] | None = None
    kinds: tuple[str, ...] = KINDS
    trials: int = 20
    hard_duration_s: tuple[float, float] = HARD_DURATION_S
    soft_duration_s: tuple[float, float] = SOFT_DURATION_S
    soft_shapes: tuple[str, ...] = SHAPES["soft"]

    def __post_init__(self) -> None:
        forces = tuple(float(f) for f in np.atleast_1d(np.asarray(self.forces, dtype=float)))
        check_forces(forces)
        object.__setattr__(self, "forces", forces)
        bad = [k for k in self.kinds if k not in KINDS]
        if bad or not self.kinds:
            raise SimError(f"contact kinds must be among {', '.join(KINDS)}, got {list(self.kinds)}")
        if int(self.trials) < 1:
            raise SimError(f"trials per force must be at least 1, got {self.trials}")
        for name, (lo, hi) in (("hard", self.hard_duration_s), ("soft", self.soft_duration_s)):
            if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
                raise SimError(f"{name} contact durations must satisfy 0 < low <= high, got ({lo}, {hi}) s")
        bad = [s for s in self.soft_shapes if s not in SHAPES["soft"]]
        if bad or not self.soft_shapes:
            raise SimError(f"soft contact shapes must be among {', '.join(SHAPES['soft'])}, "
                           f"got {list(self.soft_shapes)}")


def check_forces(forces: Sequence[float], where: str = "force grid") -> None:
    """SimError unless ``forces`` is a non-empty list of finite positive numbers (N)."""
    values = np.asarray(list(forces), dtype=float)
    if values.size == 0:
        raise SimError(f"{where} is empty: give at least one contact force in N")
    bad = values[~(np.isfinite(values) & (values > 0))]
    if bad.size:
        raise SimError(f"{where}: contact forces must be finite and > 0 N, got {bad[0]:g}")


def force_profile(shape: str, s) -> np.ndarray:
    """Normalized force (0..1) of a shape at normalized time ``s`` (0 = onset, 1 = end).

    Parameters
    ----------
    shape : str
        ``half_sine``, ``push`` or ``clamp``.
    s : array_like
        Time since onset over duration, dimensionless; 0 outside [0, 1].

    Returns
    -------
    ndarray
        Dimensionless, same shape as ``s``.
    """
    s = np.asarray(s, dtype=float)
    inside = (s >= 0.0) & (s <= 1.0)
    c = np.clip(s, 0.0, 1.0)
    if shape == "half_sine":
        out = np.sin(np.pi * c)
    elif shape == "push":
        edge = np.minimum(c, 1.0 - c) / PUSH_EDGE
        out = np.where(edge >= 1.0, 1.0, 0.5 * (1.0 - np.cos(np.pi * np.clip(edge, 0.0, 1.0))))
    elif shape == "clamp":
        rise = c / CLAMP_RISE
        release = (1.0 - c) / CLAMP_RELEASE
        out = np.clip(np.minimum(rise, release), 0.0, 1.0)
    else:
        raise SimError(f"unknown contact shape {shape!r} (expected half_sine, push or clamp)")
    return np.where(inside, out, 0.0)


def link_segments(model: RobotModel) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per link, the segment contact points are drawn along, as two points in the link frame (m).

    From the link's joint origin to the next distinct joint origin along the
    chain (the flange's tool point, :data:`TOOL_OFFSET_M` out, for the last
    link); where none is farther than 1 mm, 10 cm along the link's z axis
    (as :func:`arcollide.sim.collisions.contact_sites`). Positions are taken
    at the zero pose; a point fixed on a link does not depend on it.
    """
    from arcollide.robot.dynamics import flange_pose, link_poses

    q0 = np.zeros(model.n)
    poses = link_poses(model, q0)
    flange = flange_pose(model, q0)
    tool = (flange @ np.array([0.0, 0.0, TOOL_OFFSET_M, 1.0]))[:3]
    origins = [poses[i, :3, 3] for i in range(model.n)] + [tool]
    out = []
    for i in range(model.n):
        a = origins[i]
        b = next((o for o in origins[i + 1:] if np.linalg.norm(o - a) > 1e-3), a + poses[i, :3, 2] * 0.1)
        inv = np.linalg.inv(poses[i])
        out.append(((inv @ np.append(a, 1.0))[:3], (inv @ np.append(b, 1.0))[:3]))
    return out


def contact_point(segment: tuple[np.ndarray, np.ndarray], rng: np.random.Generator,
                  radius: float = SURFACE_RADIUS_M, fraction: tuple[float, float] = SEGMENT_RANGE) -> np.ndarray:
    """A random point (link frame, m) ``radius`` m off a segment, between ``fraction`` of its length."""
    a, b = segment
    axis = b - a
    axis = axis / np.linalg.norm(axis)
    perp = rng.normal(size=3)
    perp -= perp @ axis * axis
    perp /= np.linalg.norm(perp)
    return a + rng.uniform(*fraction) * (b - a) + radius * perp


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def trial_specs(grid: VirtualGrid, model: RobotModel, seed: int) -> list[TrialSpec]:
    """Every trial of a grid, with its point, duration and direction drawn, in a shuffled order.

    Parameters
    ----------
    grid : VirtualGrid
    model : RobotModel
    seed : int
        Seed of every draw.

    Returns
    -------
    list of TrialSpec
        ``len(links) x len(kinds) x len(forces) x trials`` specs; kinds,
        links and forces interleave (shuffled), so any prefix is a balanced
        sample. Soft trials take the grid's soft shapes in turn (``push`` and
        ``clamp`` by default).
    """
    links = tuple(range(model.n)) if grid.links is None else tuple(grid.links)
    for link in links:
        if not 0 <= int(link) < model.n:
            raise SimError(f"link {link} out of range for the {model.n} links of {model.where}")
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 1]))
    segments = link_segments(model)
    specs = []
    for link in links:
        for kind in grid.kinds:
            shapes = grid.soft_shapes if kind == "soft" else SHAPES[kind]
            lo, hi = grid.hard_duration_s if kind == "hard" else grid.soft_duration_s
            for force in grid.forces:
                for k in range(int(grid.trials)):
                    specs.append(TrialSpec(kind, shapes[k % len(shapes)], int(link),
                                           contact_point(segments[int(link)], rng), float(force),
                                           float(rng.uniform(lo, hi)), _unit(rng)))
    order = rng.permutation(len(specs))
    return [specs[i] for i in order]


def log_phases(log: JointLog) -> np.ndarray:
    """Motion phase code per sample of a log (index into :data:`PHASES`).

    From the target velocity when the log has one (as the simulator's truth
    files); otherwise from the measured velocity low-passed by
    :data:`PHASE_FILTER_S` (encoder noise would otherwise read as motion).
    """
    from arcollide.detect.filters import derivative, first_order_lowpass

    if log.dq_ref is not None:
        dq = log.dq_ref
    else:
        dq = first_order_lowpass(log.t, log.dq, PHASE_FILTER_S)
    return motion_phases(log.t, dq, derivative(log.t, dq))


def _model_columns(log: JointLog, model: RobotModel) -> np.ndarray:
    index = {n: i for i, n in enumerate(log.joint_names)}
    missing = [n for n in model.joint_names if n not in index]
    if missing:
        from arcollide.errors import LogError

        raise LogError(f"{log.source or '<in-memory log>'}: joints {missing} of the robot model are not in the log "
                       f"(log has {list(log.joint_names)})")
    return np.array([index[n] for n in model.joint_names])


def external_torque(model: RobotModel, q: np.ndarray, t: np.ndarray, collision: VirtualCollision) -> np.ndarray:
    """``tau_ext = J_p(q)^T F(t)`` of one contact at the samples ``t``, N m.

    Parameters
    ----------
    model : RobotModel
    q : ndarray, shape (N, n)
        Joint positions in rad (model order).
    t : ndarray, shape (N,)
        Sample times in s.
    collision : VirtualCollision

    Returns
    -------
    ndarray, shape (N, n)
        External joint torque in N m (zero outside the contact).
    """
    from arcollide.robot.dynamics import point_jacobian

    out = np.zeros((t.size, model.n))
    inside = np.flatnonzero((t >= collision.start) & (t <= collision.end))
    if inside.size == 0:
        return out
    jac = point_jacobian(model, q[inside], collision.link, collision.point)
    force = collision.magnitude(t[inside])[:, None] * np.asarray(collision.direction, dtype=float)
    out[inside] = np.einsum("krn,kr->kn", jac, force)
    return out


def _blocked_counts(t: np.ndarray, exclude) -> np.ndarray:
    """Cumulative count of samples inside the excluded intervals, for O(1) range queries."""
    blocked = np.zeros(t.size, dtype=bool)
    for a, b in exclude:
        blocked[(t >= a) & (t <= b)] = True
    return np.concatenate(([0], np.cumsum(blocked)))


def plan_virtual_collisions(
    log: JointLog,
    model: RobotModel,
    grid: VirtualGrid | None = None,
    seed: int = 0,
    *,
    specs: Sequence[TrialSpec] | None = None,
    phases: Sequence[str] | None = None,
    exclude: Sequence[tuple[float, float]] = (),
    margin_s: float = 0.5,
    lead_s: float = 0.1,
    settle_s: float = 0.5,
    lookahead_s: float = 1.0,
    horizon_s: float = 10.0,
    phase_codes: np.ndarray | None = None,
) -> list[VirtualCollision]:
    """Place trials on one log, one after the other, never overlapping: one injection's worth.

    Walking through the log, each trial (in the order of ``specs``, or of
    :func:`trial_specs` of ``grid``) takes, among the allowed motion phases
    where it fits in the next ``horizon_s`` seconds, the one with the fewest
    onsets so far (ties drawn at random), then an onset uniformly within
    ``lookahead_s`` of that phase's first fitting sample: reversals and
    accelerations get as many trials as standstill and constant velocity
    wherever the log has room for them. The next trial starts looking
    ``margin_s + lead_s`` after the end of this one.

    Parameters
    ----------
    log : JointLog
        A collision-free log.
    model : RobotModel
    grid : VirtualGrid, optional
        Trials to draw (with ``seed``) when ``specs`` is not given.
    seed : int
        Seed of the draws (specs and placement).
    specs : sequence of TrialSpec, optional
        The trials to place, in order; those that do not fit are left out
        (place them on another copy of the log: :func:`plan_passes`).
    phases : sequence of str, optional
        Motion phases allowed at onset (default: all of :data:`PHASES`).
    exclude : sequence of (float, float)
        Time intervals (s) no contact, nor its lead and margin, may touch
        (the detector's own alarms on the untouched log, labeled windows).
    margin_s : float
        Quiet time in s after each contact before the next one's lead: the
        observer settles and an alarm cannot be credited to the next one.
    lead_s : float
        Quiet time in s before each onset.
    settle_s : float
        No onset within this many s of the log's start (the observer starts at rest).
    lookahead_s : float
        Window in s in which an onset is drawn once its phase is chosen.
    horizon_s : float
        How far ahead, s, phases are looked for (>= ``lookahead_s``).
    phase_codes : ndarray of int, shape (N,), optional
        The log's motion phases (:func:`log_phases`), when the caller has them.

    Returns
    -------
    list of VirtualCollision
        Sorted by onset; each ends at least ``margin_s + lead_s`` before the next starts.

    Raises
    ------
    SimError
        An unknown phase name, or negative times.
    """
    if specs is None and grid is None:
        raise SimError("plan_virtual_collisions needs a grid or specs")
    placed, _ = _place(log, model, list(specs) if specs is not None else trial_specs(grid, model, seed),
                       np.random.default_rng(np.random.SeedSequence([int(seed), 2])), phases=phases,
                       exclude=exclude, margin_s=margin_s, lead_s=lead_s, settle_s=settle_s,
                       lookahead_s=lookahead_s, horizon_s=horizon_s, phase_codes=phase_codes)
    return placed


def plan_passes(
    log: JointLog,
    model: RobotModel,
    specs: Sequence[TrialSpec],
    seed: int = 0,
    **options,
) -> list[list[VirtualCollision]]:
    """Place every spec on as many copies of the log as it takes (one list per copy).

    Keyword options are those of :func:`plan_virtual_collisions`. Stops
    with SimError when a pass places nothing (no room for any remaining
    trial in the allowed phases).
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 3]))
    rest = list(specs)
    passes = []
    options = dict(options)
    if options.get("phase_codes") is None:
        options["phase_codes"] = log_phases(log)
    counts = np.zeros(len(PHASES), dtype=int)
    while rest:
        placed, rest = _place(log, model, rest, rng, phase_counts=counts, **options)
        if not placed:
            raise SimError(f"{log.source or '<in-memory log>'}: no room for a {rest[0].kind} contact of "
                           f"{rest[0].duration:.2f} s in the allowed motion phases, away from the excluded "
                           f"intervals (the detector's alarms on the untouched log)")
        passes.append(placed)
    return passes


def _place(log, model, specs, rng, phases=None, exclude=(), margin_s=0.5, lead_s=0.1, settle_s=0.5,
           lookahead_s=1.0, horizon_s=10.0, phase_codes=None, phase_counts=None):
    from arcollide.robot.dynamics import point_jacobian

    if min(margin_s, lead_s, settle_s) < 0 or not lookahead_s > 0 or not horizon_s >= lookahead_s:
        raise SimError("margin, lead and settle times must be >= 0 s, the lookahead > 0 s and the horizon "
                       ">= the lookahead")
    allowed = list(PHASES) if phases is None else list(phases)
    unknown = [p for p in allowed if p not in PHASES]
    if unknown:
        raise SimError(f"unknown motion phase {unknown[0]!r} (expected one of {', '.join(PHASES)})")
    allowed_codes = np.array([PHASES.index(p) for p in allowed])
    counts = np.zeros(len(PHASES), dtype=int) if phase_counts is None else phase_counts
    t = log.t
    codes = log_phases(log) if phase_codes is None else np.asarray(phase_codes)
    cols = _model_columns(log, model)
    q = log.q[:, cols]
    dq = log.dq[:, cols]
    blocked = _blocked_counts(t, exclude)
    t_end = float(t[-1])
    cursor = float(t[0]) + max(settle_s, lead_s)
    placed: list[VirtualCollision] = []
    rest: list[TrialSpec] = []
    queue = list(specs)
    while queue:
        spec = queue[0]
        latest = t_end - spec.duration - margin_s
        if cursor > latest:
            # the log is full for this one; a shorter one may still fit
            rest.append(queue.pop(0))
            continue
        lo = np.searchsorted(t, cursor, side="left")
        hi = np.searchsorted(t, min(cursor + horizon_s, latest), side="right")
        cand = np.arange(lo, hi)
        if cand.size:
            first = np.searchsorted(t, t[cand] - lead_s, side="left")
            last = np.searchsorted(t, t[cand] + spec.duration + margin_s, side="right")
            cand = cand[blocked[last] - blocked[first] == 0]
            cand = cand[np.isin(codes[cand], allowed_codes)]
        if cand.size == 0:
            if cursor + horizon_s >= latest:
                rest.append(queue.pop(0))  # no room left for this one on this copy; shorter ones may fit
            else:
                cursor += horizon_s
            continue
        # the phase with the fewest onsets so far among those ahead: phases share the trials
        # as evenly as the log allows, however little time it spends in some of them
        present = np.unique(codes[cand])
        fewest = present[counts[present] == counts[present].min()]
        code = int(fewest[int(rng.integers(fewest.size))])
        in_phase = cand[codes[cand] == code]
        pick = in_phase[t[in_phase] <= t[in_phase[0]] + lookahead_s]
        k = int(pick[int(rng.integers(pick.size))])
        start = float(t[k])
        jac = point_jacobian(model, q[k], spec.link, spec.point)
        direction = np.asarray(spec.direction, dtype=float)
        velocity = jac @ dq[k]
        if np.linalg.norm(velocity) > MOVING_POINT_SPEED and direction @ velocity > 0:
            direction = -direction
        draft = VirtualCollision(spec.kind, spec.shape, start, spec.duration, spec.link,
                                 np.asarray(spec.point, dtype=float), direction, spec.peak_force,
                                 np.zeros(model.n), PHASES[code])
        window = (t >= start) & (t <= draft.end)
        tau = external_torque(model, q[window], t[window], draft)
        placed.append(replace(draft, peak_tau_ext=np.abs(tau).max(axis=0) if tau.size else np.zeros(model.n)))
        counts[code] += 1
        queue.pop(0)
        cursor = draft.end + margin_s + lead_s
    return placed, rest


def inject(log: JointLog, model: RobotModel, collisions: Sequence[VirtualCollision]):
    """Add virtual collisions to a log: ``tau_m -> tau_m - tau_ext``, ``q`` and ``q'`` unchanged.

    Parameters
    ----------
    log : JointLog
        A collision-free log; its joints are matched to the model by name
        (columns the model does not name are left as they are).
    model : RobotModel
    collisions : sequence of VirtualCollision
        Non-overlapping contacts (as :func:`plan_virtual_collisions` makes).

    Returns
    -------
    log : JointLog
        The log with the external torque taken off its measured torque
        (``metadata["virtual_collisions"]`` counts them).
    labels : arcollide.logs.Labels
        One window per contact, ``[start, end]`` s, with ``kind``
        (:data:`LABEL_KINDS`: ``impact`` or ``push``), ``shape``, ``link``, ``peak_force`` (N), ``peak_tau_ext`` (N m, the largest
        injected ``|tau_ext|`` over joints and samples), ``phase``: the
        columns tune and evaluate read.

    Raises
    ------
    SimError
        Overlapping contacts.
    """
    import pandas as pd

    from arcollide.logs.labels import Labels

    ordered = sorted(collisions, key=lambda c: c.start)
    for a, b in zip(ordered[:-1], ordered[1:]):
        if b.start <= a.end:
            raise SimError(f"virtual collisions overlap: one at {a.start:.3f}-{a.end:.3f} s, "
                           f"one at {b.start:.3f} s")
    cols = _model_columns(log, model)
    q = log.q[:, cols]
    tau = np.array(log.tau, dtype=float)
    peaks = []
    for c in ordered:
        window = np.flatnonzero((log.t >= c.start) & (log.t <= c.end))
        if window.size == 0:
            peaks.append(0.0)
            continue
        ext = external_torque(model, q[window], log.t[window], c)
        tau[window[:, None], cols[None, :]] -= ext
        peaks.append(float(np.abs(ext).max()))
    meta = dict(log.metadata)
    meta["virtual_collisions"] = len(ordered)
    out = replace(log, tau=tau, metadata=meta)
    extras = pd.DataFrame({
        "kind": pd.array([LABEL_KINDS[c.kind] for c in ordered], dtype="string"),
        "shape": [c.shape for c in ordered],
        "link": pd.array([c.link for c in ordered], dtype="Int64"),
        "peak_force": [float(c.peak_force) for c in ordered],
        "peak_tau_ext": peaks,
        "phase": [c.phase for c in ordered],
    })
    labels = Labels(np.array([c.start for c in ordered]), np.array([c.end for c in ordered]), extras)
    return out, labels
