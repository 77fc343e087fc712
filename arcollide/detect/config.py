"""The detector file (TOML) and its in-memory form, :class:`DetectorConfig`.

File layout (per-joint values are a table keyed by joint name, or one number
for every joint)::

    format = "arcollide-detector"
    format_version = 1

    [detector]
    kind = "rate+residual"       # torque | residual | rate | rate+residual
    debounce = 3                 # samples over threshold before an event fires
    refractory_s = 0.3           # crossings closer than this merge [s]
    isolation_fraction = 0.3     # joint counts for isolation above this x threshold
    isolation_window_s = 0.05    # residual looked at past the event end [s]
    settle_s = 0.0               # no alarm in the first settle_s of a log (start-up) [s]

    [observer]
    gain = { joint_1 = 50.0, joint_2 = 50.0 }   # K_O [1/s]
    rate_filter_s = 0.01         # T of the rate low-pass [s], 0 = none; number or per-joint table
    rate_estimate = "first_order"  # low-pass 1/(1+sT), or "second_order": 1/(1+sT)^2 (band-limited)
    residual_filter_s = 0.0      # T_r of the residual criterion's low-pass 1/(1+sT_r) [s], 0 = none
    time_base = "auto"           # times the filters step on: stamps (missing key) | nominal | auto
    velocity = "auto"            # the observer's velocity: log (missing key) | positions | auto
    standstill = "deadband"      # velocity | deadband | target | presliding | stiction
    deadband = "auto"            # [rad/s]: number, per-joint table or "auto"
    deadband_factor = 3.0        # "auto" = factor x estimated velocity resolution
    presliding = { joint_1 = 3e-4 }  # [rad] presliding distance; needed by "presliding", "stiction"
    stick_s = 0.03               # "stiction": < 0.02 presliding distance of travel this long = stuck [s]

    [thresholds]
    rate = { joint_1 = 400.0 }   # N m/s
    residual = { joint_1 = 8.0 } # N m
    torque = { joint_1 = 12.0 }  # N m; inf = the criterion does not watch that joint

    [threshold_rise]             # threshold_j(t) = base_j + slope_j |a(t)|
    source = "joint"             # a = the joint's own target accel, or "all": max over joints
    hold_s = 0.0                 # running max of |a| over this trailing window [s]
    rate = { joint_1 = 50.0 }    # (signal unit) per rad/s^2; missing = 0

    [torque]
    accel_filter_s = 0.01        # low-pass of the differentiated velocity [s]

    [gate]
    kind = "velocity_error"      # none | velocity_error | target
    threshold = 0.05             # velocity_error: |dq_ref - dq| [rad/s]
    accel_threshold = 2.0        # target: |target accel| [rad/s^2]
    sign_change = true           # target: also on target-velocity sign changes
    hold_s = 0.2                 # after the condition ends [s]
    per_joint = false            # gate each joint on its own condition
    applies_to = ["rate"]        # criteria the gate suppresses
    closed_factor = inf          # while closed, thresholds x this (inf: suppressed)

    [isolation]                  # the contact link from each joint's residual against its noise
    noise = { joint_1 = 0.3 }    # the residual's collision-free change over horizon_s, per joint [N m]
    horizon_s = 0.15             # residual looked at from the event start to this long after it fires [s]
    filter_s = 0.04              # low-pass of the residual for isolation [s]
    level = 0.95                 # share of the link probabilities the reported set covers

    [saturation]                 # drive at its torque limit (needs the robot's effort limits)
    enabled = true               # false: no saturation condition
    margin = 0.02                # at the limit: |tau_m| >= (1 - margin) tau_max
    hold_s = 0.3                 # criteria stay suppressed this long after [s]

    [provenance]                 # free-form: toolkit_version, created, inputs
    [training]                   # optional metrics recorded by tune

Only ``[detector] kind`` and the thresholds the kind uses are required. The
values above are examples; a missing key takes the default of its
:class:`DetectorConfig` field (``gain`` 50 1/s, ``rate_filter_s`` 0.01 s,
...). A file without
``[isolation] noise`` isolates by ``isolation_fraction`` of the residual
thresholds (:func:`arcollide.detect.events.isolate_links`), one with it by
each joint's significance (:mod:`arcollide.detect.isolation`). A file without
``[saturation]`` gets its defaults; with a robot model that has no effort
limits the table has no effect (see :mod:`arcollide.detect.saturation`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from arcollide import __version__
from arcollide._fileio import check_format, read_toml, write_toml
from arcollide._serialize import toml_ready
from arcollide._storage import as_path
from arcollide.detect.gates import GATE_KINDS
from arcollide.detect.isolation import ISOLATION_FILTER_S, ISOLATION_HORIZON_S, ISOLATION_LEVEL
from arcollide.errors import DetectError
from arcollide.logs.saturation import DEFAULT_MARGIN
from arcollide.logs.readwrite import Reading
from arcollide.logs.timebase import TIME_BASES
from arcollide.logs.velocity import VELOCITY_SOURCES

FORMAT = "arcollide-detector"
FORMAT_VERSION = 1
DETECTOR_KINDS = ("torque", "residual", "rate", "rate+residual")
CRITERIA = ("rate", "residual", "torque")
STANDSTILL_MODES = ("velocity", "deadband", "target", "presliding", "stiction")
RATE_ESTIMATES = ("first_order", "second_order")
"""Rate estimates: the rate residual through ``1/(1 + sT)`` or through the critically damped
``1/(1 + sT)^2`` (band-limited: the velocity noise the momentum carries is cut twice as steeply)."""
PRESLIDING_MODES = ("presliding", "stiction")
"""Standstill modes that need the presliding distance per joint."""
RISE_SOURCES = ("joint", "all")

_KIND_CRITERIA = {
    "torque": ("torque",),
    "residual": ("residual",),
    "rate": ("rate",),
    "rate+residual": ("rate", "residual"),
}


def kind_criteria(kind: str) -> tuple[str, ...]:
    """Criteria a detector kind uses, in the order they are reported."""
    return _KIND_CRITERIA[kind]


# A per-joint value in memory: either one number for every joint or a
# mapping joint name -> number.
PerJoint = float | dict[str, float]


@dataclass
class GateSettings:
    """Gate kind and settings (see :mod:`arcollide.detect.gates`).

    Attributes
    ----------
    kind : str
        ``none``, ``velocity_error`` or ``target``.
    threshold : float or dict
        Velocity-error threshold in rad/s (common or per joint).
    accel_threshold : float or dict
        Target-acceleration threshold in rad/s^2 (``inf``: sign changes only).
    sign_change : bool
        Target gate also triggers on target-velocity sign changes.
    hold_s : float
        Hold time in s.
    per_joint : bool
        Gate each joint separately instead of the whole arm.
    applies_to : tuple of str
        Criteria suppressed by the gate.
    closed_factor : float or dict
        While the gate is closed, the thresholds of the criteria it applies
        to are this many times higher, >= 1 (common or per joint); ``inf``
        (the default) suppresses them (a hard gate). A finite factor (a soft
        gate) keeps a collision far larger than anything a start or stop
        shows from hiding in the gate.
    """

    kind: str = "none"
    threshold: PerJoint = 0.05
    accel_threshold: PerJoint = float("inf")
    sign_change: bool = True
    hold_s: float = 0.0
    per_joint: bool = False
    applies_to: tuple[str, ...] = ("rate",)
    closed_factor: PerJoint = float("inf")

    @property
    def needs_target(self) -> bool:
        """Whether the gate needs the target velocity."""
        return self.kind in ("velocity_error", "target")


from arcollide._defaults import SATURATION_HOLD_S  # noqa: E402  (why 0.3 s: there)


@dataclass
class SaturationSettings:
    """The saturation condition (see :mod:`arcollide.detect.saturation`).

    Attributes
    ----------
    enabled : bool
        Whether the condition applies (it needs the robot model's effort limits).
    margin : float
        A joint is at its limit where ``|tau_m| >= (1 - margin) tau_max``, in [0, 1).
    hold_s : float
        Time after the last sample at a limit during which the criteria stay suppressed, s.
    """

    enabled: bool = True
    margin: float = DEFAULT_MARGIN
    hold_s: float = SATURATION_HOLD_S


@dataclass
class DetectorConfig:
    """A detector: kind, observer settings, thresholds, gate, event rules.

    Per-joint attributes are ``PerJoint`` values: one float for all joints
    or ``{joint name: float}``; :meth:`per_joint` resolves them to an array in
    a log's joint order. Units are listed in the module docstring.

    Construction validates everything that does not depend on a log and
    raises :class:`DetectError` naming ``source`` and the key.
    """

    kind: str
    gain: PerJoint = 50.0
    thresholds: dict[str, PerJoint] = field(default_factory=dict)
    rate_filter_s: PerJoint = 0.01
    rate_estimate: str = "first_order"
    residual_filter_s: float = 0.0
    time_base: str = "stamps"
    velocity: str = "log"
    standstill: str = "velocity"
    deadband: PerJoint | str = "auto"
    deadband_factor: float = 3.0
    presliding: PerJoint | None = None
    stick_s: float = 0.03
    threshold_rise: dict[str, PerJoint] = field(default_factory=dict)
    rise_source: str = "joint"
    rise_hold_s: float = 0.0
    torque_accel_filter_s: float = 0.01
    gate: GateSettings = field(default_factory=GateSettings)
    debounce: int = 1
    refractory_s: float = 0.2
    isolation_fraction: float = 0.3
    isolation_window_s: float = 0.05
    settle_s: float = 0.0
    isolation_noise: PerJoint | None = None
    isolation_horizon_s: float = ISOLATION_HORIZON_S
    isolation_filter_s: float = ISOLATION_FILTER_S
    isolation_level: float = ISOLATION_LEVEL
    saturation: SaturationSettings = field(default_factory=SaturationSettings)
    provenance: dict[str, Any] = field(default_factory=dict)
    training: dict[str, Any] = field(default_factory=dict)
    source: Path | None = None

    def __post_init__(self) -> None:
        self.validate()

    # -- validation -------------------------------------------------------
    @property
    def where(self) -> str:
        """File named in errors."""
        return str(self.source) if self.source is not None else "<detector config>"

    def _fail(self, key: str, what: str) -> DetectError:
        return DetectError(f"{self.where}: {key} {what}")

    def _check_per_joint(self, key: str, value: Any, positive: bool = True, allow_inf: bool = False) -> None:
        items = value.items() if isinstance(value, Mapping) else [(None, value)]
        for joint, v in items:
            name = key if joint is None else f"{key}.{joint}"
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise self._fail(name, f"must be a number, got {v!r}")
            v = float(v)
            if np.isnan(v) or (np.isinf(v) and not allow_inf):
                raise self._fail(name, f"must be finite, got {v}")
            if positive and not v > 0:
                raise self._fail(name, f"must be positive, got {v}")
            if not positive and v < 0:
                raise self._fail(name, f"must not be negative, got {v}")

    def _check_scalar(self, key: str, v: Any, positive: bool = False) -> None:
        if isinstance(v, Mapping):  # a per-joint table where one number is meant
            raise self._fail(key, f"must be a number, got {dict(v)!r}")
        self._check_per_joint(key, v, positive=positive)

    def validate(self) -> None:
        """Check every setting; raises :class:`DetectError` (file and key)."""
        if self.kind not in DETECTOR_KINDS:
            raise self._fail("[detector] kind", f"{self.kind!r} is unknown (expected one of {', '.join(DETECTOR_KINDS)})")
        for name in self.thresholds:
            if name not in CRITERIA:
                raise self._fail(f"[thresholds] {name}", f"is not a criterion (expected {', '.join(CRITERIA)})")
        for name in kind_criteria(self.kind):
            if name not in self.thresholds:
                raise self._fail(f"[thresholds] {name}", f"is missing; detector kind {self.kind!r} needs it")
        for name, value in self.thresholds.items():
            # inf: the criterion does not watch that joint (tune switches off joints no collision reached)
            self._check_per_joint(f"[thresholds] {name}", value, allow_inf=True)
        if self.uses_observer:
            self._check_per_joint("[observer] gain", self.gain)
        self._check_per_joint("[observer] rate_filter_s", self.rate_filter_s, positive=False)
        self._check_scalar("[observer] residual_filter_s", self.residual_filter_s, positive=False)
        if self.rate_estimate not in RATE_ESTIMATES:
            raise self._fail("[observer] rate_estimate", f"{self.rate_estimate!r} is unknown (expected one of "
                             f"{', '.join(RATE_ESTIMATES)})")
        self._check_scalar("[observer] stick_s", self.stick_s, positive=True)
        if self.time_base not in TIME_BASES:
            raise self._fail("[observer] time_base", f"{self.time_base!r} is unknown (expected one of "
                             f"{', '.join(TIME_BASES)})")
        if self.velocity not in VELOCITY_SOURCES:
            raise self._fail("[observer] velocity", f"{self.velocity!r} is unknown (expected one of "
                             f"{', '.join(VELOCITY_SOURCES)})")
        if self.standstill not in STANDSTILL_MODES:
            raise self._fail("[observer] standstill", f"{self.standstill!r} is unknown (expected one of {', '.join(STANDSTILL_MODES)})")
        if not (isinstance(self.deadband, str) and self.deadband == "auto"):
            if isinstance(self.deadband, str):
                raise self._fail("[observer] deadband", f"must be a number, a per-joint table or \"auto\", got {self.deadband!r}")
            self._check_per_joint("[observer] deadband", self.deadband)
        self._check_scalar("[observer] deadband_factor", self.deadband_factor, positive=True)
        if self.presliding is not None:
            self._check_per_joint("[observer] presliding", self.presliding)
        elif self.standstill in PRESLIDING_MODES:
            raise self._fail("[observer] presliding", f"is missing; standstill \"{self.standstill}\" needs the presliding "
                             "distance per joint [rad] (arcollide tune estimates it)")
        for name, value in self.threshold_rise.items():
            if name not in CRITERIA:
                raise self._fail(f"[threshold_rise] {name}", f"is not a criterion (expected {', '.join(CRITERIA)})")
            self._check_per_joint(f"[threshold_rise] {name}", value, positive=False)
        if self.rise_source not in RISE_SOURCES:
            raise self._fail("[threshold_rise] source", f"{self.rise_source!r} is unknown (expected joint or all)")
        self._check_scalar("[threshold_rise] hold_s", self.rise_hold_s)
        self._check_scalar("[torque] accel_filter_s", self.torque_accel_filter_s)
        g = self.gate
        if g.kind not in GATE_KINDS:
            raise self._fail("[gate] kind", f"{g.kind!r} is unknown (expected one of {', '.join(GATE_KINDS)})")
        if g.kind == "velocity_error":
            self._check_per_joint("[gate] threshold", g.threshold)
        if g.kind == "target":
            self._check_per_joint("[gate] accel_threshold", g.accel_threshold, allow_inf=True)
        self._check_scalar("[gate] hold_s", g.hold_s)
        for joint, cf in (g.closed_factor.items() if isinstance(g.closed_factor, Mapping) else [(None, g.closed_factor)]):
            if isinstance(cf, bool) or not isinstance(cf, (int, float, np.integer, np.floating)) or not cf >= 1:
                key = "[gate] closed_factor" + ("" if joint is None else f".{joint}")
                raise self._fail(key, f"must be a number >= 1 or inf, got {cf!r}")
        for name in g.applies_to:
            if name not in CRITERIA:
                raise self._fail("[gate] applies_to", f"names {name!r}, not a criterion (expected {', '.join(CRITERIA)})")
        if isinstance(self.debounce, bool) or not isinstance(self.debounce, (int, np.integer)) or self.debounce < 1:
            raise self._fail("[detector] debounce", f"must be an integer >= 1 (samples), got {self.debounce!r}")
        self._check_scalar("[detector] refractory_s", self.refractory_s)
        self._check_scalar("[detector] isolation_fraction", self.isolation_fraction, positive=True)
        self._check_scalar("[detector] isolation_window_s", self.isolation_window_s)
        self._check_scalar("[detector] settle_s", self.settle_s)
        if self.isolation_noise is not None:
            self._check_per_joint("[isolation] noise", self.isolation_noise)
        self._check_scalar("[isolation] horizon_s", self.isolation_horizon_s)
        self._check_scalar("[isolation] filter_s", self.isolation_filter_s)
        self._check_scalar("[isolation] level", self.isolation_level, positive=True)
        if not float(self.isolation_level) <= 1.0:
            raise self._fail("[isolation] level", f"must be at most 1 (a share of the probability), got "
                             f"{self.isolation_level}")
        sat = self.saturation
        if not isinstance(sat.enabled, bool):
            raise self._fail("[saturation] enabled", f"must be true or false, got {sat.enabled!r}")
        self._check_scalar("[saturation] margin", sat.margin)
        if not float(sat.margin) < 1.0:
            raise self._fail("[saturation] margin", f"must be below 1 (a fraction of the limit), got {sat.margin}")
        self._check_scalar("[saturation] hold_s", sat.hold_s)
        names = self.named_joints()
        for key, value in self._per_joint_items():
            if isinstance(value, Mapping) and names and set(value) != set(names):
                other = sorted(set(names) ^ set(value))
                raise self._fail(key, f"names joints {sorted(value)}, other tables name {names} (differ in {other})")

    def _per_joint_items(self) -> list[tuple[str, Any]]:
        items: list[tuple[str, Any]] = []
        if self.uses_observer:
            items.append(("[observer] gain", self.gain))
            items.append(("[observer] rate_filter_s", self.rate_filter_s))
        items += [(f"[thresholds] {k}", v) for k, v in self.thresholds.items()]
        items += [(f"[threshold_rise] {k}", v) for k, v in self.threshold_rise.items()]
        if not isinstance(self.deadband, str):
            items.append(("[observer] deadband", self.deadband))
        if self.presliding is not None:
            items.append(("[observer] presliding", self.presliding))
        if self.isolation_noise is not None:
            items.append(("[isolation] noise", self.isolation_noise))
        if self.gate.kind == "velocity_error":
            items.append(("[gate] threshold", self.gate.threshold))
        if self.gate.kind == "target":
            items.append(("[gate] accel_threshold", self.gate.accel_threshold))
        if self.gate.kind != "none" and isinstance(self.gate.closed_factor, Mapping):
            items.append(("[gate] closed_factor", self.gate.closed_factor))
        return items

    def named_joints(self) -> list[str]:
        """Joint names the per-joint tables use (file order), [] if all are common numbers."""
        for _, value in self._per_joint_items():
            if isinstance(value, Mapping):
                return [str(k) for k in value]
        return []

    # -- use --------------------------------------------------------------
    @property
    def reading(self) -> Reading:
        """The time base and velocity the detector takes a log on."""
        return Reading(self.time_base, self.velocity)

    @property
    def criteria(self) -> tuple[str, ...]:
        """Criteria of this detector kind."""
        return kind_criteria(self.kind)

    @property
    def gated_criteria(self) -> tuple[str, ...]:
        """Criteria of this kind that the gate suppresses (none for gate ``none``)."""
        if self.gate.kind == "none":
            return ()
        return tuple(c for c in self.criteria if c in self.gate.applies_to)

    @property
    def rate_order(self) -> int:
        """Order of the rate low-pass: 1 (``first_order``) or 2 (``second_order``)."""
        return RATE_ESTIMATES.index(self.rate_estimate) + 1

    def rate_filters(self, joint_names: Sequence[str], log_where: str = "the log") -> np.ndarray:
        """T of the rate low-pass per joint in s, (n,) in ``joint_names`` order."""
        return self.per_joint("[observer] rate_filter_s", self.rate_filter_s, joint_names, log_where)

    def rate_delay_s(self) -> float:
        """Longest low-pass lag of the rate over joints, s: ``order x T`` (the filter's delay at low frequency)."""
        tc = self.rate_filter_s.values() if isinstance(self.rate_filter_s, Mapping) else [self.rate_filter_s]
        return self.rate_order * max(float(v) for v in tc)

    def closed_factors(self, joint_names: Sequence[str], log_where: str = "the log") -> np.ndarray:
        """Threshold factor per joint of the gated criteria while the gate is closed, (n,).

        ``inf`` (suppressed) for a hard gate, and where nothing is gated.
        """
        if not self.gated_criteria:
            return np.full(len(joint_names), np.inf)
        return self.per_joint("[gate] closed_factor", self.gate.closed_factor, joint_names, log_where)

    @property
    def uses_observer(self) -> bool:
        """Whether the momentum observer runs (every kind but ``torque``)."""
        return self.kind != "torque"

    @property
    def needs_target(self) -> bool:
        """Whether the target velocity of the log is needed, and why (or '')."""
        return bool(self.target_reason())

    def target_reason(self) -> str:
        """What needs the target velocity: '' when nothing does."""
        if self.gate.needs_target and self.gated_criteria:
            return f"gate {self.gate.kind!r}"
        if self.standstill == "target":  # the torque detector's friction model uses it too
            return "standstill friction mode 'target'"
        for name in self.criteria:
            v = self.threshold_rise.get(name, 0.0)
            vals = v.values() if isinstance(v, Mapping) else [v]
            if any(float(x) > 0 for x in vals):
                return f"threshold_rise of {name!r}"
        return ""

    def per_joint(self, key: str, value: PerJoint, joint_names: Sequence[str], log_where: str = "the log") -> np.ndarray:
        """Resolve a per-joint value to an array (n,) in ``joint_names`` order.

        Raises
        ------
        DetectError
            A joint of the log has no entry (names the file, the key, the
            joint and the log).
        """
        if not isinstance(value, Mapping):
            return np.full(len(joint_names), float(value))
        missing = [j for j in joint_names if j not in value]
        if missing:
            raise DetectError(
                f"{self.where}: {key} has no entry for joint(s) {missing} of {log_where} "
                f"(file has {list(value)})"
            )
        return np.array([float(value[j]) for j in joint_names])

    def check_joints(self, joint_names: Sequence[str], log_where: str = "the log") -> None:
        """Raise :class:`DetectError` if a per-joint table lacks a joint of the log."""
        for key, value in self._per_joint_items():
            self.per_joint(key, value, joint_names, log_where)

    def with_changes(self, **changes: Any) -> DetectorConfig:
        """A validated copy with some attributes replaced (for tuning)."""
        return replace(self, **changes)


def _per_joint_from_doc(value: Any) -> PerJoint:
    if isinstance(value, Mapping):
        return {str(k): v for k, v in value.items()}
    return value


def detector_from_dict(doc: Mapping[str, Any], source: Path | None = None) -> DetectorConfig:
    """Build a :class:`DetectorConfig` from the parsed TOML document."""
    where = str(source) if source is not None else "<detector config>"

    def table(name: str) -> Mapping[str, Any]:
        value = doc.get(name, {})
        if not isinstance(value, Mapping):
            raise DetectError(f"{where}: [{name}] must be a table, got {value!r}")
        return value

    check_format(doc, FORMAT, FORMAT_VERSION, DetectError, where)
    det, obs, thr, rise, torque, gate, sat, iso = (
        table(k) for k in ("detector", "observer", "thresholds", "threshold_rise", "torque", "gate", "saturation",
                           "isolation")
    )
    if "kind" not in det:
        raise DetectError(f"{where}: [detector] kind is missing (one of {', '.join(DETECTOR_KINDS)})")
    applies = gate.get("applies_to", ["rate"])
    if isinstance(applies, str):
        applies = [applies]
    defaults = DetectorConfig.__dataclass_fields__
    gdefaults = GateSettings()

    def get(tbl: Mapping[str, Any], key: str, default: Any) -> Any:
        return tbl.get(key, default)

    try:
        gate_settings = GateSettings(
            kind=get(gate, "kind", "none"),
            threshold=_per_joint_from_doc(get(gate, "threshold", gdefaults.threshold)),
            accel_threshold=_per_joint_from_doc(get(gate, "accel_threshold", gdefaults.accel_threshold)),
            sign_change=bool(get(gate, "sign_change", True)),
            hold_s=get(gate, "hold_s", 0.0),
            per_joint=bool(get(gate, "per_joint", False)),
            applies_to=tuple(str(a) for a in applies),
            closed_factor=_per_joint_from_doc(get(gate, "closed_factor", float("inf"))),
        )
        return DetectorConfig(
            kind=det["kind"],
            gain=_per_joint_from_doc(get(obs, "gain", defaults["gain"].default)),
            thresholds={str(k): _per_joint_from_doc(v) for k, v in thr.items()},
            rate_filter_s=_per_joint_from_doc(get(obs, "rate_filter_s", defaults["rate_filter_s"].default)),
            rate_estimate=get(obs, "rate_estimate", "first_order"),
            residual_filter_s=get(obs, "residual_filter_s", 0.0),
            time_base=get(obs, "time_base", "stamps"),
            velocity=get(obs, "velocity", "log"),
            standstill=get(obs, "standstill", "velocity"),
            deadband=_per_joint_from_doc(get(obs, "deadband", "auto")),
            deadband_factor=get(obs, "deadband_factor", 3.0),
            presliding=_per_joint_from_doc(get(obs, "presliding", None)),
            stick_s=get(obs, "stick_s", 0.03),
            threshold_rise={str(k): _per_joint_from_doc(v) for k, v in rise.items() if k not in ("source", "hold_s")},
            rise_source=get(rise, "source", "joint"),
            rise_hold_s=get(rise, "hold_s", 0.0),
            torque_accel_filter_s=get(torque, "accel_filter_s", 0.01),
            gate=gate_settings,
            debounce=get(det, "debounce", 1),
            refractory_s=get(det, "refractory_s", 0.2),
            isolation_fraction=get(det, "isolation_fraction", 0.3),
            isolation_window_s=get(det, "isolation_window_s", 0.05),
            settle_s=get(det, "settle_s", 0.0),
            isolation_noise=_per_joint_from_doc(get(iso, "noise", None)),
            isolation_horizon_s=get(iso, "horizon_s", ISOLATION_HORIZON_S),
            isolation_filter_s=get(iso, "filter_s", ISOLATION_FILTER_S),
            isolation_level=get(iso, "level", ISOLATION_LEVEL),
            saturation=SaturationSettings(
                enabled=get(sat, "enabled", True),
                margin=get(sat, "margin", DEFAULT_MARGIN),
                hold_s=get(sat, "hold_s", SATURATION_HOLD_S),
            ),
            provenance=dict(table("provenance")),
            training=dict(table("training")),
            source=source,
        )
    except TypeError as exc:  # a wrongly typed value reaching a comparison
        raise DetectError(f"{where}: invalid value ({exc})") from None


def load_detector(path: str | os.PathLike) -> DetectorConfig:
    """Read and validate a detector TOML (layout: module docstring).

    Raises
    ------
    DetectError
        One line naming the file and the key: missing file, not TOML, unknown
        kind or gate, missing threshold table, a gain or threshold that is not
        positive, per-joint tables naming different joints.
    """
    path = as_path(path)
    doc = read_toml(path, DetectError, "detector file")
    return detector_from_dict(doc, source=path)



def detector_to_dict(config: DetectorConfig) -> dict[str, Any]:
    """The TOML document of ``config`` (module docstring layout)."""
    g = config.gate
    gate: dict[str, Any] = {"kind": g.kind, "hold_s": g.hold_s, "per_joint": g.per_joint, "applies_to": list(g.applies_to)}
    cf = g.closed_factor
    if g.kind != "none" and np.any(np.isfinite(list(cf.values()) if isinstance(cf, Mapping) else cf)):
        gate["closed_factor"] = dict(cf) if isinstance(cf, Mapping) else float(cf)
    if g.kind == "velocity_error":
        gate["threshold"] = g.threshold
    if g.kind == "target":
        gate["accel_threshold"] = g.accel_threshold
        gate["sign_change"] = g.sign_change
    rise: dict[str, Any] = {"source": config.rise_source, "hold_s": config.rise_hold_s}
    rise.update(config.threshold_rise)
    provenance = {"toolkit_version": __version__}
    provenance.update(config.provenance)
    doc = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "detector": {
            "kind": config.kind,
            "debounce": int(config.debounce),
            "refractory_s": config.refractory_s,
            "isolation_fraction": config.isolation_fraction,
            "isolation_window_s": config.isolation_window_s,
            "settle_s": config.settle_s,
        },
        "observer": {
            "gain": config.gain,
            "rate_filter_s": config.rate_filter_s,
            # written only when it is not the default, so files from before it are written as they were
            **({"rate_estimate": config.rate_estimate} if config.rate_estimate != "first_order" else {}),
            **({"residual_filter_s": config.residual_filter_s} if config.residual_filter_s else {}),
            **({"time_base": config.time_base} if config.time_base != "stamps" else {}),
            **({"velocity": config.velocity} if config.velocity != "log" else {}),
            "standstill": config.standstill,
            "deadband": config.deadband,
            "deadband_factor": config.deadband_factor,
            **({"presliding": config.presliding} if config.presliding is not None else {}),
            **({"stick_s": config.stick_s} if config.standstill == "stiction" else {}),
        },
        "thresholds": dict(config.thresholds),
        "threshold_rise": rise,
        "torque": {"accel_filter_s": config.torque_accel_filter_s},
        "gate": gate,
        "saturation": {"enabled": config.saturation.enabled, "margin": config.saturation.margin,
                       "hold_s": config.saturation.hold_s},
        "provenance": provenance,
    }
    if config.isolation_noise is not None:  # without noise levels, the file is as before the table
        iso = {"noise": config.isolation_noise, "horizon_s": config.isolation_horizon_s,
               "filter_s": config.isolation_filter_s, "level": config.isolation_level}
        doc = {**{k: v for k, v in doc.items() if k not in ("saturation", "provenance")}, "isolation": iso,
               "saturation": doc["saturation"], "provenance": doc["provenance"]}
    if config.training:
        doc["training"] = config.training
    return toml_ready(doc)


def write_detector(path: str | os.PathLike, config: DetectorConfig) -> Path:
    """Write ``config`` as a detector TOML, atomically (no partial file on failure).

    Returns
    -------
    Path
        ``path``.
    """
    return write_toml(path, detector_to_dict(config))
