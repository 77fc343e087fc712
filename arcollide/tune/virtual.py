"""Tuning on virtual collisions: collision-free logs made into labeled training logs.

When the training logs hold no labeled collision (header-only sidecars:
labeled collision-free logs), ``arcollide tune`` injects virtual collisions
into them (:mod:`arcollide.sim.virtual`: the contact's joint torque taken
off the measured torque, ``q`` and ``q'`` as recorded) and tunes on those;
``--virtual N`` asks for ``N`` of them in any case, and lets logs without a
sidecar count as collision-free. Each injected log is then an ordinary
labeled log: the virtual windows are label windows, so they are left out of
the quiet time the thresholds are set on, and candidates are ranked by what
they detect of them.

The mix (why each choice, :data:`TORQUE_RANGE_N_M` and the rest):

* **how many**: ``N`` in all, shared over the training logs in proportion to
  their collision-free time; by default :data:`DEFAULT_PER_MINUTE` per minute
  of it, at least :data:`DEFAULT_MIN_COUNT` (as far as the logs have room,
  one per :data:`MIN_SLOT_S`);
* **where in time**: each log is cut into one slot per collision; in its
  slot a collision takes a motion phase uniformly among those the slot has,
  then an onset uniformly in that phase (the simulator's rule for its own
  collisions), so starts, stops and reversals, where the quiet-time signals
  are largest, get their share;
* **kinds**: hard impacts and soft contacts (pushes and clamps) in equal
  numbers, on every link in equal numbers (a user does not know where the
  arm will be hit);
* **how hard**: a peak joint torque (the largest ``|tau_ext|`` over joints
  and samples, what the detector sees and what tune's figures bin) drawn
  log-uniformly over :data:`TORQUE_RANGE_N_M`; the contact force is scaled to
  give it, up to :data:`FORCE_CAP_N`.

What virtual collisions leave out is the controller's reaction to a contact,
so a velocity-error gate, which a real contact closes by its own tracking
error, is not searched on them (:data:`GATES_NOT_SEARCHED`; README, Tuning on
collision-free logs, gives the measurement).

Every draw comes from ``numpy.random.SeedSequence`` of tune's ``--seed``:
the plan is made once in the calling process and handed to workers as
:class:`InjectedLog` (a path and its collisions), which inject it the same
way, so ``--jobs 1`` and ``--jobs 2`` tune on the same logs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from arcollide._storage import as_path
from arcollide.errors import SimError, TuneError
from arcollide.tune.data import TuneLog, make_tune_log, read_tune_log

DEFAULT_PER_MINUTE = 2.0
"""Virtual collisions per minute of collision-free log when tune adds them by default: 120 in an hour,
enough that recall separates candidates by less than 1 %, while their windows (a contact, the matching
tolerance and the refractory time: 0.9 s on average) keep out of the quiet time only 3 % of it."""
DEFAULT_MIN_COUNT = 30
"""Fewest virtual collisions tune adds by default, however short the logs (as room allows, one per
:data:`MIN_SLOT_S`): with a handful, every candidate that watches one or two joints detects them all, and
the ranking's next key (fewer watched joints) picks a detector blind to contacts on the other links."""
TORQUE_RANGE_N_M = (5.0, 50.0)
"""Peak joint torques drawn (log-uniform), N m: from half of the smallest the detection figures ask for (10 N m)
to where every detector of the search detects everything; each bin of the figures below 50 N m gets its
share (30 % under 10, 30 % in 10-20, 40 % in 20-50)."""
FORCE_CAP_N = 300.0
"""Largest contact force, N (the largest of ``arcollide sensitivity``'s grid): where a point's lever arm is so
short that the drawn torque needs more, the contact gets this force and the torque it gives."""
GATES_NOT_SEARCHED = ("velocity_error",)
"""Gate kinds left out of the search when it tunes on virtual collisions: a real contact raises the tracking
error and closes a velocity-error gate on itself, a virtual one does not, so its recall there is overstated."""
MIN_SLOT_S = 4.0
"""Shortest time, s, a log gives one collision: the longest soft contact (2 s) with its lead and settling
margin, and room to choose the onset."""
LEAD_S = 0.1
"""Quiet time, s, before each onset."""
STREAM = 7
"""SeedSequence stream of the virtual collisions (apart from the candidate draw, which uses the seed itself)."""


@dataclass(frozen=True)
class InjectedLog:
    """A training log and the virtual collisions to inject into it: what a worker reloads.

    Attributes
    ----------
    path : Path or RemotePath
        The log file (a URL's :func:`arcollide._storage.as_path`).
    collisions : tuple of VirtualCollision
        Planned contacts (:func:`plan_log`), sorted by onset.
    labeled : bool
        Whether the log has a labels sidecar (its windows are kept); without
        one it counts as collision-free.
    """

    path: Any
    collisions: tuple
    labeled: bool = True


def parse_count(value, option: str = "--virtual") -> int:
    """A virtual collision count: an integer >= 1; TuneError naming the option otherwise."""
    text = str(value).strip()
    try:
        number = float(text)
    except ValueError:
        number = math.nan
    if not (math.isfinite(number) and number == int(number) and number >= 1):
        raise TuneError(f"{option}: {text!r} is not a positive integer (the number of virtual collisions to "
                        "inject into the collision-free training time)")
    return int(number)


def default_count(free_s: float, per_minute: float = DEFAULT_PER_MINUTE, least: int = DEFAULT_MIN_COUNT) -> int:
    """Virtual collisions for ``free_s`` seconds of collision-free log by default: ``per_minute`` per
    minute, at least ``least``."""
    return max(int(least), int(round(per_minute * free_s / 60.0)))


def share(count: int, weights: Sequence[float]) -> list[int]:
    """``count`` split over logs in proportion to ``weights`` (cumulative rounding: the parts sum to ``count``)."""
    w = np.asarray(weights, dtype=float)
    if w.size == 0 or w.sum() <= 0:
        return [0] * w.size
    bounds = np.round(np.cumsum(w) / w.sum() * count).astype(int)
    return np.diff(np.concatenate(([0], bounds))).tolist()


def label_exclusions(table, tolerance: float, refractory_s: float) -> list[tuple[float, float]]:
    """Label windows widened to what tune keeps out of the quiet time, s: no virtual contact goes there."""
    return [(float(a), float(b) + tolerance + refractory_s) for a, b in zip(table.start, table.end)]


def collision_free_s(t: np.ndarray, exclude: Sequence[tuple[float, float]]) -> float:
    """Seconds of a log (sample times ``t``) outside the ``exclude`` intervals."""
    if t.size < 2:
        return 0.0
    keep = np.ones(t.size, dtype=bool)
    for a, b in exclude:
        keep[(t >= a) & (t <= b)] = False
    return float(np.sum(np.diff(t)[keep[1:]]))


def draw_collisions(model, count: int, seed: int):
    """Trials (point, kind, shape, duration, direction) and peak joint torques of ``count`` virtual collisions.

    Kinds and links alternate over a shuffled order (:func:`arcollide.sim.virtual.trial_specs`
    of every link x kind, force 1 N), soft contacts alternate between push
    and clamp, torques are drawn log-uniformly over :data:`TORQUE_RANGE_N_M`.

    Returns
    -------
    specs : list of TrialSpec
        ``count`` of them, each of 1 N (scaled when placed, :func:`plan_log`).
    torques : ndarray, shape (count,)
        Peak joint torque each is scaled to, N m.
    """
    from arcollide.sim.virtual import KINDS, SHAPES, VirtualGrid, trial_specs

    per_cell = max(1, math.ceil(count / (model.n * len(KINDS))))
    specs = trial_specs(VirtualGrid((1.0,), kinds=KINDS, trials=per_cell), model,
                        int(np.random.SeedSequence([int(seed), STREAM, 0]).generate_state(1)[0]))[:count]
    # soft shapes alternate over the whole draw (trial_specs alternates them within a cell, which may hold one)
    soft = [i for i, s in enumerate(specs) if s.kind == "soft"]
    for k, i in enumerate(soft):
        specs[i] = replace(specs[i], shape=SHAPES["soft"][k % len(SHAPES["soft"])])
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), STREAM, 1]))
    lo, hi = TORQUE_RANGE_N_M
    return specs, np.exp(rng.uniform(np.log(lo), np.log(hi), size=count))


def plan_log(log, model, specs, torques, seed: int, *, exclude: Sequence[tuple[float, float]] = (),
             margin_s: float = 0.5, settle_s: float = 0.5, phase_codes: np.ndarray | None = None) -> list:
    """Place virtual collisions on one log, one per slot, scaled to their peak joint torques.

    The log (after ``settle_s``) is cut into ``len(specs)`` equal slots; the
    k-th spec goes into the k-th slot: a motion phase uniformly among those
    the slot has room in, an onset uniformly in it
    (:func:`arcollide.sim.virtual.plan_virtual_collisions` with the slot as
    its horizon), never within ``exclude`` nor its lead and margin. Its force
    is then ``torque / (peak joint torque per newton)``, at most
    :data:`FORCE_CAP_N`.

    Parameters
    ----------
    log : JointLog
    model : RobotModel
    specs : sequence of TrialSpec
        Of 1 N each (:func:`draw_collisions`).
    torques : sequence of float
        Peak joint torque per spec, N m.
    seed : int
        Seed of the placement.
    exclude : sequence of (float, float)
        Intervals (s) no contact may touch (labeled windows).
    margin_s : float
        Quiet time after each contact, s.
    settle_s : float
        No onset within this time of the log's start, s.
    phase_codes : ndarray, optional
        :func:`arcollide.sim.virtual.log_phases` of the log.

    Returns
    -------
    list of VirtualCollision
        Sorted by onset; a spec whose slot has no room is left out.
    """
    from arcollide.sim.virtual import log_phases, plan_virtual_collisions

    if not len(specs):
        return []
    codes = log_phases(log) if phase_codes is None else phase_codes
    t0, t1 = float(log.t[0]) + settle_s, float(log.t[-1])
    width = (t1 - t0) / len(specs)
    placed = []
    for k, (spec, torque) in enumerate(zip(specs, torques)):
        lo, hi = t0 + k * width, t0 + (k + 1) * width
        outside = [(float(log.t[0]) - 1.0, lo - LEAD_S), (hi, t1 + 1.0), *exclude]
        slot_seed = int(np.random.SeedSequence([int(seed), k]).generate_state(1)[0])
        # the search starts at the slot (its "settle" time) and looks one slot ahead: the whole slot
        got = plan_virtual_collisions(log, model, specs=[spec], seed=slot_seed, exclude=outside,
                                      margin_s=margin_s, lead_s=LEAD_S, settle_s=lo - float(log.t[0]),
                                      lookahead_s=width, horizon_s=width, phase_codes=codes)
        if not got:
            continue
        c = got[0]
        per_newton = float(np.max(c.peak_tau_ext)) / float(c.peak_force)
        force = FORCE_CAP_N if per_newton <= 0 else min(float(torque) / per_newton, FORCE_CAP_N)
        placed.append(replace(c, peak_force=force, peak_tau_ext=np.asarray(c.peak_tau_ext) * (force / c.peak_force)))
    return placed


def injected_labels(log, table, model, collisions):
    """Inject ``collisions`` into ``log`` and add their windows to its label table.

    Parameters
    ----------
    log : JointLog
    table : LabelTable
        The log's own labels (empty for a collision-free log).
    model : RobotModel
    collisions : sequence of VirtualCollision

    Returns
    -------
    log : JointLog
        The log with the contacts' joint torque taken off its measured torque.
    table : LabelTable
        The log's labels and one per contact (``kind`` impact/push, ``shape``,
        ``link``, ``peak_force``, ``peak_tau_ext``, ``phase``, ``virtual``
        true), sorted by start.
    """
    from arcollide.detect.metrics import LabelTable, label_table
    from arcollide.sim.virtual import inject

    out, labels = inject(log, model, collisions)
    added = label_table(labels)
    extra = [dict(e) for e in table.extra] + [{**e, "virtual": True} for e in added.extra]
    start = np.concatenate((table.start, added.start))
    end = np.concatenate((table.end, added.end))
    order = np.argsort(start, kind="stable")
    return out, LabelTable(start[order], end[order], [extra[i] for i in order], table.source)


def read_labels_or_empty(path: Path):
    """The label table of a log's sidecar, or an empty one (no sidecar: collision-free with ``--virtual``)."""
    from arcollide.detect.metrics import LabelTable, label_table
    from arcollide.logs import read_labels
    from arcollide.logs.labels import labels_path_for

    labels = read_labels(path)
    if labels is None:
        return LabelTable(np.zeros(0), np.zeros(0), [], f"{labels_path_for(path)} (none: collision-free)")
    return label_table(labels, source=str(labels.source or labels_path_for(path)))


def injected_tune_log(source: InjectedLog, log, model, friction) -> TuneLog:
    """The TuneLog of an injected log (``log``: the file's JointLog, read by the caller)."""
    table = read_labels_or_empty(source.path)
    out, table = injected_labels(log, table, model, source.collisions)
    # the drives gave the recorded torque: their saturation is the log's own, not the contacts'
    return make_tune_log(out, table, model, friction, source.path, drive_log=log)


def load_tune_log(source, model, friction, reading=None) -> TuneLog:
    """A training log from its file: a plain path (:func:`arcollide.tune.data.read_tune_log`) or an
    :class:`InjectedLog`, read and injected as planned (the same arithmetic in every process), on
    ``reading`` (the plan's :class:`~arcollide.logs.Reading`: time base and velocity)."""
    if not isinstance(source, InjectedLog):
        return read_tune_log(as_path(source), model, friction, reading)
    from arcollide.logs import read_log

    return injected_tune_log(source, read_log(source.path, robot=model, reading=reading), model, friction)


def settle_margin_s(space, tolerance: float, refractory_s: float) -> float:
    """Quiet time after each virtual collision, s: refractory merge, tolerance and the fading of the slowest
    signal searched (:meth:`SearchSpace.response_tail_s`) plus the rate filter (as ``arcollide sensitivity``),
    at least 0.5 s."""
    decay = space.response_tail_s() + max(space.rate_filters_s or [0.0])
    return max(0.5, refractory_s + tolerance + decay)


@dataclass
class VirtualPlan:
    """Virtual collisions planned for the training logs.

    Attributes
    ----------
    sources : list of InjectedLog
        One per training log, in input order.
    logs : list of JointLog or None
        The logs as read (for tuning in this process), or None.
    doc : dict
        The ``virtual`` entry of tune's summary.
    has_target : bool
        Every log has a target velocity.
    """

    sources: list
    logs: list | None
    doc: dict
    has_target: bool


@dataclass(frozen=True)
class LogSurvey:
    """What the plan needs of one training log before the collisions are shared out.

    Attributes
    ----------
    exclusions : tuple of (float, float)
        Its label windows widened by the tolerance and refractory time, s.
    free_s : float
        Collision-free time, s.
    has_target : bool
        The log has the target velocity.
    moves : bool
        Some sample is not at standstill.
    """

    exclusions: tuple
    free_s: float
    has_target: bool
    moves: bool


def survey_log(log, path, phase_codes: np.ndarray, tolerance: float, refractory_s: float) -> LogSurvey:
    """Check a training log's labels against it and measure what :func:`plan_training` shares out by.

    ``phase_codes``: :func:`arcollide.sim.virtual.log_phases` of the log.
    """
    from arcollide.logs.phases import PHASES
    from arcollide.tune.data import check_labels

    table = read_labels_or_empty(path)
    check_labels(table, log.t, str(path))
    excl = label_exclusions(table, tolerance, refractory_s)
    return LogSurvey(tuple(excl), collision_free_s(log.t, excl), log.dq_ref is not None,
                     bool(np.any(phase_codes != PHASES.index("standstill"))))


def read_for_plan(path, model, reading=None):
    """A training log as the plan reads it, on ``reading``, and its motion phases
    (:func:`arcollide.sim.virtual.log_phases`): ``(JointLog, codes)``."""
    from arcollide.logs import read_log
    from arcollide.sim.virtual import log_phases

    log = read_log(path, robot=model, reading=reading)
    return log, log_phases(log)


class PlannedLogs:
    """The training logs as the plan reads them: read here, one after the other (``keep`` them or not).

    :func:`plan_training` asks it for each log's survey and for the placement of its contacts; a
    tuning run with worker processes gives it a version whose logs stay in the workers
    (:class:`arcollide.tune.run.ResidentTraining`).
    """

    def __init__(self, paths: Sequence[Path], model, reading=None, keep: bool = False) -> None:
        self.paths, self.model, self.reading, self.keep = list(paths), model, reading, keep
        self.logs: list = [None] * len(self.paths)
        self._codes: list = [None] * len(self.paths)

    def _log(self, i: int):
        if self.logs[i] is None:
            self.logs[i], self._codes[i] = read_for_plan(self.paths[i], self.model, self.reading)
        return self.logs[i], self._codes[i]

    def surveys(self, tolerance: float, refractory_s: float) -> list[LogSurvey]:
        out = []
        for i, p in enumerate(self.paths):
            log, codes = self._log(i)
            out.append(survey_log(log, p, codes, tolerance, refractory_s))
        return out

    def placements(self, tasks: Sequence[tuple]) -> list[list]:
        """Per log, :func:`plan_log` of ``(specs, torques, seed, exclude, margin_s, settle_s)``."""
        out = []
        for i, (specs, torques, seed, exclude, margin_s, settle_s) in enumerate(tasks):
            log, codes = self._log(i)
            out.append(place_log(log, self.paths[i], self.model, specs, torques, seed, exclude, margin_s, settle_s,
                                 codes))
            if not self.keep:
                self.logs[i] = self._codes[i] = None
        return out


def place_log(log, path, model, specs, torques, seed: int, exclude, margin_s: float, settle_s: float,
              phase_codes: np.ndarray) -> list:
    """:func:`plan_log` of one training log, its failure a TuneError naming the log."""
    try:
        return plan_log(log, model, specs, torques, seed, exclude=exclude, margin_s=margin_s, settle_s=settle_s,
                        phase_codes=phase_codes)
    except SimError as exc:
        raise TuneError(f"{path}: virtual collisions: {exc}") from None


def plan_training(paths: Sequence[Path], labeled: Sequence[bool], model, count: int | None, seed: int,
                  margin_s: float, settle_s: float, tolerance: float, refractory_s: float,
                  keep_logs: bool, reason: str, reading=None, logs: PlannedLogs | None = None) -> VirtualPlan:
    """Read the training logs, share the virtual collisions over their collision-free time and place them.

    Parameters
    ----------
    paths : sequence of Path
        Training logs.
    labeled : sequence of bool
        Whether each has a labels sidecar (without one: collision-free).
    model : RobotModel
    count : int or None
        Virtual collisions in all; None: :func:`default_count` of the collision-free time.
    seed : int
        tune's ``--seed``.
    margin_s, settle_s : float
        Quiet time after each contact, and no onset in the first ``settle_s``, s.
    tolerance, refractory_s : float
        tune's matching tolerance and refractory time, s (label windows are
        widened by them).
    keep_logs : bool
        Keep the logs read (tuning in this process).
    reason : str
        Why there are virtual collisions (the summary says it).
    reading : Reading, optional
        The logs' time base and velocity as the observer takes them
        (``read_log(..., reading=)``): contacts are placed and labelled on
        that time base.
    logs : PlannedLogs, optional
        Where the logs are read and the contacts placed (default: here, one
        after the other); the plan is the same wherever.

    Raises
    ------
    TuneError
        Every log at standstill; no room for any virtual collision; a label
        window outside its log.
    """
    logs = logs if logs is not None else PlannedLogs(paths, model, reading, keep_logs)
    surveys = logs.surveys(tolerance, refractory_s)
    if not any(s.moves for s in surveys):
        shown = ", ".join(str(p) for p in list(paths)[:3]) + (", ..." if len(paths) > 3 else "")
        raise TuneError(f"{shown}: every training log is at standstill: thresholds set there would not hold once "
                        "the arm moves, and virtual collisions would be tried at standstill only; record the arm "
                        "moving")
    free = [s.free_s for s in surveys]
    total_free = float(sum(free))
    requested = count
    count = default_count(total_free) if count is None else int(count)
    capacity = [max(0, int((f - settle_s) // MIN_SLOT_S)) for f in free]
    counts = [min(c, cap) for c, cap in zip(share(count, free), capacity)]
    specs, torques = draw_collisions(model, count, seed)
    tasks, start = [], 0
    for i, (sv, n) in enumerate(zip(surveys, counts)):
        part = slice(start, start + n)
        start += n
        log_seed = int(np.random.SeedSequence([int(seed), STREAM, 2, i]).generate_state(1)[0])
        tasks.append((specs[part], torques[part], log_seed, sv.exclusions, margin_s, settle_s))
    sources = [InjectedLog(as_path(p), tuple(placed), bool(labeled[i]))
               for i, (p, placed) in enumerate(zip(paths, logs.placements(tasks)))]
    placed = [c for s in sources for c in s.collisions]
    if not placed:
        raise TuneError(f"no room for a virtual collision in the training logs ({total_free:.1f} s of collision-free "
                        f"time; each needs {MIN_SLOT_S:g} s of a log past its first {settle_s:g} s): nothing to "
                        "detect; record longer collision-free logs")
    doc = virtual_doc(sources, requested, count, total_free, seed, reason)
    return VirtualPlan(sources, logs.logs if keep_logs else None, doc, all(s.has_target for s in surveys))


def virtual_doc(sources: Sequence[InjectedLog], requested: int | None, count: int, free_s: float, seed: int,
                reason: str) -> dict:
    """The ``virtual`` entry of tune's summary: what was injected, where, and the mix it was drawn from."""
    from arcollide.sim.virtual import LABEL_KINDS

    placed = [c for s in sources for c in s.collisions]
    peaks = np.array([float(np.max(c.peak_tau_ext)) for c in placed])

    def counts(values) -> dict:
        out: dict = {}
        for v in values:
            out[str(v)] = out.get(str(v), 0) + 1
        return dict(sorted(out.items()))

    return {
        "reason": reason,
        "requested": requested,
        "planned": int(count),
        "injected": len(placed),
        "logs": sum(1 for s in sources if s.collisions),
        "unlabeled_logs_used": [str(s.path) for s in sources if not s.labeled],
        "collision_free_s": float(free_s),
        "per_minute": len(placed) / (free_s / 60.0) if free_s > 0 else None,
        "seed": int(seed),
        "mix": {"kinds": {k: LABEL_KINDS[k] for k in LABEL_KINDS}, "links": "all, in equal numbers",
                "peak_tau_ext_n_m": list(TORQUE_RANGE_N_M), "distribution": "log-uniform",
                "force_cap_n": FORCE_CAP_N, "phases": "uniform among those of each slot"},
        "by_kind": counts(c.kind for c in placed),
        "by_shape": counts(c.shape for c in placed),
        "by_link": counts(c.link for c in placed),
        "by_phase": counts(c.phase for c in placed),
        "peak_tau_ext_n_m": ({"min": float(peaks.min()), "median": float(np.median(peaks)),
                              "max": float(peaks.max())} if peaks.size else None),
        "force_capped": int(sum(1 for c in placed if c.peak_force >= FORCE_CAP_N)),
        "gates_not_searched": [],
    }


def without_virtual_gates(space):
    """The search space without the gate kinds virtual collisions cannot stand in for; TuneError when none is left."""
    kept = [g for g in space.gates if g not in GATES_NOT_SEARCHED]
    if not kept:
        raise TuneError(f"--gates {','.join(space.gates)}: a velocity-error gate is not searched on virtual "
                        "collisions (a real contact closes it by its own tracking error, a virtual one does not); "
                        "search none or target")
    return replace(space, gates=kept)
