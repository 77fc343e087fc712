"""The search space of ``arcollide tune`` and the candidates drawn from it.

A :class:`Candidate` fixes everything of a detector except its thresholds,
which :mod:`arcollide.tune.thresholds` derives from the quiet time of the
training logs. Candidates are grouped by *family* (``torque``,
``residual``, ``rate`` without gate, ``rate`` with a gate,
``rate+residual``) so the ablation can restrict the search to one family.

Units: gains 1/s, time constants and hold times s, velocity-error
thresholds rad/s, target-acceleration thresholds rad/s^2, threshold rise
``c`` in 1/(rad/s^2): ``threshold_j(t) = base_j (1 + c a(t))`` with ``a`` the
largest target acceleration over all joints, held over the last 0.1 s
(:data:`arcollide.tune.detector.RISE_SOURCE`, :data:`~arcollide.tune.detector.RISE_HOLD_S`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from arcollide.detect.config import DETECTOR_KINDS, PRESLIDING_MODES, RATE_ESTIMATES, STANDSTILL_MODES
from arcollide.detect.gates import GATE_KINDS
from arcollide.errors import TuneError

FAMILIES = ("torque", "residual", "rate-ungated", "rate-gated", "rate+residual")
"""Candidate families, in the order the ablation reports them."""


GATE_MODES = ("hard", "soft")
"""``hard``: a closed gate suppresses its criteria; ``soft``: while closed their thresholds are
raised to cover the closed quiet time instead (a collision far above any start or stop still fires)."""


GATE_SCOPES = ("arm", "joint")
"""``arm``: any joint's condition suppresses every joint; ``joint``: each joint's own condition
suppresses that joint only (a start of the wrist leaves the shoulder watched)."""


@dataclass(frozen=True)
class GateChoice:
    """One gate setting: kind, its threshold (rad/s or rad/s^2), hold time (s), scope, and
    whether it is soft (while closed, thresholds rise to what the closed quiet time
    needs, instead of the criteria being suppressed)."""

    kind: str = "none"
    threshold: float = 0.0
    hold_s: float = 0.0
    per_joint: bool = False
    soft: bool = False

    @property
    def mask(self) -> GateChoice:
        """What the gate's mask depends on: this setting as a hard gate (hard and soft share the mask)."""
        return replace(self, threshold=float(self.threshold), hold_s=float(self.hold_s),
                       per_joint=bool(self.per_joint), soft=False)


@dataclass(frozen=True, kw_only=True)
class SignalSetting:
    """What a candidate's signals depend on: the observer (gain, rate filter, friction) or the torque model.

    Candidates that share one are computed together, so each filter setting runs once per log.

    Attributes
    ----------
    kind : str
        ``observer`` (residual and rate) or ``torque``.
    gain : float or tuple of float
        Observer gain in 1/s (0 for ``torque``), one for every joint or one
        per joint (model order).
    rate_filter_s : float or tuple of float
        T of the rate low-pass in s (0 for ``torque``), one for every joint
        or one per joint (model order).
    rate_estimate : str
        ``first_order`` or ``second_order`` (:data:`arcollide.detect.config.RATE_ESTIMATES`).
    standstill : str
        Standstill friction setting.
    deadband : float
        Friction deadband in rad/s (0: detect's ``"auto"``).
    presliding : tuple of (str, float)
        ``(joint, distance in rad)``.
    residual_filter_s : float
        T_r of the residual criterion's low-pass in s (0: none).
    """

    kind: str
    gain: float | tuple[float, ...] = 0.0
    rate_filter_s: float | tuple[float, ...] = 0.0
    rate_estimate: str = "first_order"
    standstill: str
    deadband: float
    presliding: tuple[tuple[str, float], ...]
    residual_filter_s: float = 0.0

    @property
    def observer(self) -> SignalSetting:
        """What the residual depends on: this setting without its rate filter (settings that share it
        share one observer run, every rate filter computed from its raw rate)."""
        return replace(self, rate_filter_s=0.0, rate_estimate="first_order", residual_filter_s=0.0)

    @property
    def rate_filter(self) -> tuple[float | tuple[float, ...], str]:
        """The low-pass of its rate, ``(T in s, estimate)``: settings that differ only in their residual
        filter share it."""
        return (self.rate_filter_s, self.rate_estimate)

    @property
    def order(self) -> str:
        """Sort key: the text of the fields that matter for the kind, so the search meets each setting
        once and the settings of one observer one after the other."""
        if self.kind == "torque":
            return str((self.kind, self.standstill, self.deadband, self.presliding))
        return str((self.kind, self.gain, self.standstill, self.deadband, self.presliding, self.rate_estimate,
                    self.rate_filter_s, self.residual_filter_s))


@dataclass(frozen=True, kw_only=True)
class Candidate:
    """Detector settings without thresholds.

    Attributes
    ----------
    kind : str
        ``torque``, ``residual``, ``rate`` or ``rate+residual``.
    gain : float or tuple of float
        Observer gain K_O in 1/s, one for every joint, or one per joint (model
        order: chosen per joint by :mod:`arcollide.tune.perjoint`); ignored by
        ``torque``.
    rate_filter_s : float or tuple of float
        T of the rate low-pass in s, one for every joint, or one per joint
        (chosen per joint as the gain).
    standstill : str
        Standstill friction setting (``velocity``, ``deadband``, ``target``,
        ``presliding``).
    gate : GateChoice
    debounce : int
        Samples over threshold before an event fires.
    rise : float
        Threshold rise c in 1/(rad/s^2); 0 = constant thresholds.
    margin : float
        Safety factor >= 1 on the largest quiet-time signal.
    deadband : float
        Friction deadband in rad/s for the ``deadband`` and ``target``
        standstill settings; 0 means detect's ``"auto"`` (a multiple of the
        log's velocity resolution). A wider band smooths the friction model's
        sign change at stops and reversals, where the true (presliding)
        friction changes over milliseconds rather than at once.
    presliding : tuple of (str, float)
        ``(joint, distance in rad)`` for the ``presliding`` setting, estimated
        once per tuning run from the training logs (not searched).
    rate_estimate : str
        The rate's low-pass: ``first_order`` ``1/(1 + sT)`` or ``second_order``
        ``1/(1 + sT)^2`` (:data:`arcollide.detect.config.RATE_ESTIMATES`).
    residual_filter_s : float
        T_r in s of the low-pass ``1/(1 + s T_r)`` the residual criterion
        watches r through (0: r itself; kinds without the residual: 0).
    """

    kind: str
    gain: float | tuple[float, ...]
    rate_filter_s: float | tuple[float, ...]
    standstill: str
    gate: GateChoice
    debounce: int
    rise: float
    margin: float
    deadband: float = 0.0
    presliding: tuple[tuple[str, float], ...] = ()
    rate_estimate: str = "first_order"
    residual_filter_s: float = 0.0

    @property
    def uses_rate(self) -> bool:
        """Whether the kind watches the rate residual (``rate``, ``rate+residual``)."""
        return self.kind in ("rate", "rate+residual")

    @property
    def uses_observer(self) -> bool:
        """Whether the kind watches the observer's signals (every kind but ``torque``)."""
        return self.kind != "torque"

    @property
    def per_joint_filters(self) -> bool:
        """Whether the observer gain or the rate filter is one per joint (a tuple) rather than one for every
        joint."""
        return isinstance(self.rate_filter_s, tuple) or isinstance(self.gain, tuple)

    @property
    def filter_base(self) -> Candidate:
        """This candidate without its gain and rate filter: candidates that differ only in K and T share it."""
        return replace(self, gain=0.0, rate_filter_s=0.0)

    @property
    def criteria(self) -> tuple[str, ...]:
        """Criteria the kind uses."""
        return {"torque": ("torque",), "residual": ("residual",), "rate": ("rate",),
                "rate+residual": ("rate", "residual")}[self.kind]

    @property
    def family(self) -> str:
        """Ablation family (see :data:`FAMILIES`)."""
        if self.kind == "rate":
            return "rate-gated" if self.gate.kind != "none" else "rate-ungated"
        return self.kind

    @property
    def signals(self) -> SignalSetting:
        """What the signals depend on: observer (gain, T, friction) or torque model (friction)."""
        if self.kind == "torque":
            return SignalSetting(kind="torque", standstill=self.standstill, deadband=float(self.deadband),
                                 presliding=self.presliding)
        tc = self.rate_filter_s
        tc = tuple(float(v) for v in tc) if isinstance(tc, tuple) else float(tc)
        gain = tuple(float(v) for v in self.gain) if isinstance(self.gain, tuple) else float(self.gain)
        return SignalSetting(kind="observer", gain=gain, rate_filter_s=tc,
                             rate_estimate=self.rate_estimate if self.uses_rate else "first_order",
                             standstill=self.standstill, deadband=float(self.deadband), presliding=self.presliding,
                             residual_filter_s=float(self.residual_filter_s) if "residual" in self.criteria else 0.0)

    def is_backstop(self, criterion: str) -> bool:
        """Whether ``criterion`` is ``rate+residual``'s residual: a backstop for slow pushes.

        The rate criterion carries the gate and the threshold rise; the
        residual's threshold is constant and never gated, so it is set on all
        quiet time and ends up larger (docs/method.md, Residual backstop: a slow
        push can pass under a rate threshold, so a larger threshold on r itself
        is kept). A push
        that the rate sees too weakly, under a threshold risen because another
        joint accelerates or raised by a gate, still crosses it.
        """
        return self.kind == "rate+residual" and criterion == "residual"

    def rise_of(self, criterion: str) -> float:
        """Threshold rise c of ``criterion``, 1/(rad/s^2)."""
        return 0.0 if self.is_backstop(criterion) else self.rise

    def gated(self, criterion: str) -> bool:
        """Whether the gate suppresses ``criterion``."""
        return self.gate.kind != "none" and not self.is_backstop(criterion)

    def describe(self) -> dict:
        """Plain dict (JSON/TOML)."""
        d = asdict(self)
        if not self.gate.soft:
            del d["gate"]["soft"]  # a hard gate: as before there were soft ones
        for key in ("gain", "rate_filter_s"):
            if isinstance(getattr(self, key), tuple):
                d[key] = list(getattr(self, key))
        d["presliding"] = {j: v for j, v in self.presliding}
        d["family"] = self.family
        return d


@dataclass
class SearchSpace:
    """Lists of values searched (the cartesian product, sampled to a budget).

    The defaults are shaped for speed: the filters run once per (gain, T,
    standstill) and every (rise, debounce) pair costs a pass over the data,
    while gates, hold times and margins are nearly free; ``velocity``
    standstill friction (sign of the measured velocity, which chatters at
    rest) is searched only when asked for.

    Attributes are lists; see the module docstring for units. ``gates`` names
    the gate kinds; their thresholds come from ``velocity_error_thresholds``
    and ``target_accel_thresholds``, hold times from ``hold_s``, scopes
    (:data:`GATE_SCOPES`) from ``gate_scopes``. ``rate_estimates`` names the
    rate's low-passes searched (:data:`arcollide.detect.config.RATE_ESTIMATES`);
    with ``per_joint_rate_filters`` the best drawn observer candidates of
    each family are also scored with the gain (and rate filter) chosen per
    joint among ``gains`` (and ``rate_filters_s``) (:mod:`arcollide.tune.perjoint`).
    ``residual_filters_s`` are the residual criterion's low-passes T_r
    searched (``residual`` and ``rate+residual``; 0 = r itself): at a real
    arm's velocity noise r carries about K M times it, which T_r removes
    (0.1 s for pushes; 20 ms keeps most of a short impact's peak, docs/method.md).
    """

    detectors: list[str] = field(default_factory=lambda: list(DETECTOR_KINDS))
    gains: list[float] = field(default_factory=lambda: [25.0, 50.0, 100.0])
    rate_filters_s: list[float] = field(default_factory=lambda: [0.01, 0.02, 0.05, 0.1])
    rate_estimates: list[str] = field(default_factory=lambda: list(RATE_ESTIMATES))
    residual_filters_s: list[float] = field(default_factory=lambda: [0.0, 0.02, 0.1])
    per_joint_rate_filters: bool = True
    standstill: list[str] = field(default_factory=lambda: ["presliding", "deadband"])
    deadbands: list[float] = field(default_factory=lambda: [0.0, 0.03])
    gates: list[str] = field(default_factory=lambda: list(GATE_KINDS))
    velocity_error_thresholds: list[float] = field(default_factory=lambda: [0.01, 0.02, 0.05])
    target_accel_thresholds: list[float] = field(default_factory=lambda: [0.05, 0.5])
    hold_s: list[float] = field(default_factory=lambda: [0.05, 0.15, 0.3])
    gate_scopes: list[str] = field(default_factory=lambda: list(GATE_SCOPES))
    debounce: list[int] = field(default_factory=lambda: [1, 3])
    rise: list[float] = field(default_factory=lambda: [0.0, 1.0])
    margins: list[float] = field(default_factory=lambda: [1.2, 1.5, 2.0])
    gate_modes: list[str] = field(default_factory=lambda: ["hard", "soft"])

    def validate(self) -> None:
        """Raise :class:`TuneError` (one line naming the option) for a bad value."""
        for name in self.detectors:
            if name not in DETECTOR_KINDS:
                raise TuneError(f"--detectors: unknown detector {name!r} (expected {', '.join(DETECTOR_KINDS)})")
        for name in self.gates:
            if name not in GATE_KINDS:
                raise TuneError(f"--gates: unknown gate {name!r} (expected {', '.join(GATE_KINDS)})")
        for name in self.gate_scopes:
            if name not in GATE_SCOPES:
                raise TuneError(f"--gate-scopes: unknown scope {name!r} (expected {', '.join(GATE_SCOPES)})")
        for name in self.rate_estimates:
            if name not in RATE_ESTIMATES:
                raise TuneError(f"--rate-estimates: unknown estimate {name!r} (expected {', '.join(RATE_ESTIMATES)})")
        for name in self.standstill:
            if name not in STANDSTILL_MODES:
                raise TuneError(f"--standstill: unknown setting {name!r} (expected {', '.join(STANDSTILL_MODES)})")
        positive = {"--gains": self.gains, "--velocity-error-thresholds": self.velocity_error_thresholds,
                    "--target-accel-thresholds": self.target_accel_thresholds}
        for opt, values in positive.items():
            for v in values:
                if not (np.isfinite(v) and v > 0):
                    raise TuneError(f"{opt}: values must be positive, got {v}")
        for opt, values in {"--rate-filters": self.rate_filters_s, "--residual-filters": self.residual_filters_s,
                            "--holds": self.hold_s, "--rises": self.rise}.items():
            for v in values:
                if not (np.isfinite(v) and v >= 0):
                    raise TuneError(f"{opt}: values must be finite and >= 0, got {v}")
        for v in self.deadbands:
            if not (np.isfinite(v) and v >= 0):
                raise TuneError(f"--deadbands: values must be 'auto' or >= 0 rad/s, got {v}")
        for v in self.debounce:
            if int(v) != v or v < 1:
                raise TuneError(f"--debounce: values must be integers >= 1 (samples), got {v}")
        for v in self.margins:
            if not (np.isfinite(v) and v >= 1.0):
                raise TuneError(f"--margin: the safety margin must be >= 1, got {v}")
        for name in self.gate_modes:
            if name not in GATE_MODES:
                raise TuneError(f"--gate-modes: unknown mode {name!r} (expected {', '.join(GATE_MODES)})")
        for opt, values in {"--detectors": self.detectors, "--gates": self.gates, "--gains": self.gains,
                            "--rate-filters": self.rate_filters_s, "--rate-estimates": self.rate_estimates,
                            "--residual-filters": self.residual_filters_s,
                            "--standstill": self.standstill,
                            "--debounce": self.debounce, "--rises": self.rise, "--margin": self.margins,
                            "--deadbands": self.deadbands}.items():
            if len(values) == 0:
                raise TuneError(f"{opt}: empty list")
        if any(g != "none" for g in self.gates) and not self.hold_s:
            raise TuneError("--holds: empty list")
        if any(g != "none" for g in self.gates) and not self.gate_scopes:
            raise TuneError("--gate-scopes: empty list")
        if any(g != "none" for g in self.gates) and not self.gate_modes:
            raise TuneError("--gate-modes: empty list")

    def response_tail_s(self) -> float:
        """How long a collision's signals take to fade after it ends, s: five time constants of the slowest
        observer searched and of the longest residual low-pass (the quiet time the thresholds are set on
        starts after it: a tail is not collision-free signal)."""
        return 5.0 / min(self.gains) + 5.0 * max(self.residual_filters_s or [0.0])

    def as_dict(self) -> dict:
        """Plain dict for provenance."""
        return {k: list(v) if isinstance(v, list) else v for k, v in asdict(self).items()}

    def gate_choices(self) -> list[GateChoice]:
        """Every gate setting of the space."""
        out = []
        scopes = [scope == "joint" for scope in self.gate_scopes]
        for kind in self.gates:
            if kind == "none":
                out.append(GateChoice())
                continue
            thresholds = self.velocity_error_thresholds if kind == "velocity_error" else self.target_accel_thresholds
            out += [GateChoice(kind, thr, h, pj, mode == "soft") for thr in thresholds for h in self.hold_s
                    for pj in scopes for mode in self.gate_modes]
        return out


def _friction_settings(space: SearchSpace) -> list[tuple[str, float]]:
    """(standstill, deadband) pairs: the deadband matters only where it is used.

    ``presliding`` and ``stiction`` use no deadband (``stiction`` tells a
    stuck joint from its travel).
    """
    out = []
    for ss in space.standstill:
        out += [(ss, 0.0)] if ss in ("velocity", *PRESLIDING_MODES) else [(ss, float(db)) for db in space.deadbands]
    return out


def _grid(space: SearchSpace, kind: str, presliding: tuple[tuple[str, float], ...] = ()) -> list[Candidate]:
    gates = space.gate_choices()
    friction = _friction_settings(space)

    def distances(ss: str) -> tuple[tuple[str, float], ...]:
        return presliding if ss in PRESLIDING_MODES else ()

    if kind == "torque":
        return [Candidate(kind=kind, gain=0.0, rate_filter_s=0.0, standstill=ss, gate=g, debounce=d, rise=c,
                          margin=m, deadband=db, presliding=distances(ss))
                for (ss, db), g, d, c, m in itertools.product(friction, gates, space.debounce, space.rise,
                                                              space.margins)]
    rate = kind in ("rate", "rate+residual")
    filters = space.rate_filters_s if rate else [0.0]
    estimates = space.rate_estimates if rate else ["first_order"]
    residual_filters = space.residual_filters_s if kind != "rate" else [0.0]
    out = []
    for gain, tf, est, tr, (ss, db), g, d, c, m in itertools.product(
            space.gains, filters, estimates, residual_filters, friction, gates, space.debounce, space.rise,
            space.margins):
        out.append(Candidate(kind=kind, gain=gain, rate_filter_s=tf, standstill=ss, gate=g, debounce=d, rise=c,
                             margin=m, deadband=db, presliding=distances(ss), rate_estimate=est,
                             residual_filter_s=tr))
    return out


def enumerate_candidates(space: SearchSpace, max_candidates: int | None = None, seed: int = 0,
                         presliding: Sequence[tuple[str, float]] = ()) -> list[Candidate]:
    """Candidates of the space, at most ``max_candidates``, every family represented.

    ``presliding`` gives the ``(joint, distance in rad)`` pairs of the
    ``presliding`` standstill setting (estimated by the caller from the
    training logs); without them those candidates cannot become detectors.

    When the grid is larger than the budget, each family gets an equal share
    (a family smaller than its share is taken whole and the rest is shared
    out among the others), drawn at random with ``seed`` (deterministic).
    When ``rate`` and ``rate+residual`` are both searched, the
    ``rate+residual`` candidates are the drawn ``rate`` candidates with the
    residual backstop added (:meth:`Candidate.is_backstop`), once per
    ``residual_filters_s``, so each drawn ``rate`` setting is scored without
    it and with it at each residual filter (each rate family's share counts
    that many times). The per-joint rate filter choice adds the best drawn
    candidates' other gains and filters beyond the budget
    (:func:`arcollide.tune.perjoint.filter_variants`). Candidates sharing
    signals are kept together in the returned order.
    """
    space.validate()
    with_backstop = "rate" in space.detectors and "rate+residual" in space.detectors
    by_family: dict[str, list[Candidate]] = {f: [] for f in FAMILIES}
    for kind in space.detectors:
        if with_backstop and kind == "rate+residual":
            continue  # made from the drawn rate candidates below
        for c in _grid(space, kind, tuple((str(j), float(d)) for j, d in presliding)):
            by_family[c.family].append(c)
    families = [f for f in FAMILIES if by_family[f]]
    # a drawn rate candidate is scored alone and with the backstop at each residual filter
    backstops = 1 + len(space.residual_filters_s)
    weight = {f: backstops if with_backstop and f.startswith("rate-") else 1 for f in families}
    total = sum(weight[f] * len(by_family[f]) for f in families)
    if max_candidates is not None and max_candidates < 1:
        raise TuneError(f"--max-candidates must be at least 1, got {max_candidates}")
    chosen: list[Candidate] = []
    if max_candidates is None or total <= max_candidates:
        for f in families:
            chosen += by_family[f]
    else:
        rng = np.random.default_rng(seed)
        budget = max_candidates
        remaining = sorted(families, key=lambda f: len(by_family[f]) * weight[f])
        while remaining:
            share = budget // sum(weight[f] for f in remaining)
            f = remaining.pop(0)
            pool = by_family[f]
            take = min(len(pool), max(share, 1 if budget >= weight[f] else 0))
            idx = np.sort(rng.choice(len(pool), size=take, replace=False)) if take < len(pool) else np.arange(len(pool))
            chosen += [pool[i] for i in idx]
            budget -= take * weight[f]
    if with_backstop:
        chosen += [replace(c, kind="rate+residual", residual_filter_s=float(tr)) for c in chosen if c.kind == "rate"
                   for tr in space.residual_filters_s]
    chosen.sort(key=lambda c: (c.signals.order, c.kind))
    return chosen


def parse_list(text: str | Sequence, cast=float, option: str = "option") -> list:
    """``"a,b,c"`` -> list of ``cast`` values; TuneError naming the option on bad text."""
    if not isinstance(text, str):
        return [cast(v) for v in text]
    items = [s.strip() for s in text.split(",") if s.strip()]
    try:
        return [cast(s) for s in items]
    except ValueError:
        raise TuneError(f"{option}: cannot read {text!r} as a comma-separated list of numbers") from None
