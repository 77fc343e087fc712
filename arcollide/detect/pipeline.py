"""From a log to signals and events: model terms once, cheap filters per setting.

Two steps, so tuning can rerun only the second:

1. :func:`prepare_log` computes what depends only on the log and the models:
   momentum p, gravity g, ``C^T dq`` (robot layer), target acceleration, and
   (lazily, cached per setting) friction torque per standstill mode and the
   rigid-body inverse dynamics for the torque detector. The result,
   :class:`LogTerms`, holds arrays only and pickles (worker processes).
2. :func:`compute_signals` and :func:`detect_events` run the observer, rate
   residual, gate, thresholds and event rules of one :class:`DetectorConfig`
   on those arrays.

:func:`detect_log` does both for one log.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from arcollide._columns import abs_max_columns
from arcollide.detect import filters, gates, inputs
from arcollide.detect.config import PRESLIDING_MODES, DetectorConfig, SaturationSettings
from arcollide.detect.events import (
    Criterion,
    EventSpans,
    ThresholdSeries,
    alarm_mask,
    alarm_of,
    describe_events,
    find_events,
    isolate_links,
    over_masks,
)
from arcollide.detect.isolation import isolate_events
from arcollide.detect.saturation import Saturation, saturation, saturation_events
from arcollide.errors import DetectError
from arcollide.friction import standstill
from arcollide.logs.readwrite import Reading
from arcollide.logs.resolution import velocity_resolution


def _target_looked_for(metadata: dict[str, Any], source: Path | None) -> str:
    topic = metadata.get("target_topic")
    if topic:
        return f"topic {topic}, which carries no target velocity"
    if source is not None and source.suffix.lower() in (".csv", ".parquet"):
        return "columns dq_ref_<joint>"
    return ("topic /joint_commands or a single control_msgs/JointTrajectoryControllerState topic; "
            "none in the bag")


STICK_BALANCE_FILTER_S = 0.02
"""Time constant in s of the low-pass on the torque a stuck joint's friction takes up (``stiction``)."""


@dataclass(frozen=True)
class FrictionSetting:
    """What a friction-torque array depends on besides the log: the cache key of :class:`LogTerms`.

    Build it with :meth:`of`, the one place keys are made: it keeps only what
    the mode uses (a presliding distance does not change the ``velocity``
    array) and rounds per-joint values to 15 digits, so a value and its TOML
    round trip share an entry.

    Attributes
    ----------
    mode : str
        Standstill mode (:data:`arcollide.detect.config.STANDSTILL_MODES`).
    deadband : tuple of float or None
        rad/s per joint (``deadband`` and ``target`` modes).
    presliding : tuple of float or None
        Presliding distance in rad per joint (``presliding``, ``stiction``).
    stick_s : float or None
        Stick window in s (``stiction``).
    """

    mode: str
    deadband: tuple[float, ...] | None = None
    presliding: tuple[float, ...] | None = None
    stick_s: float | None = None

    @classmethod
    def of(cls, mode: str, deadband: np.ndarray | None = None, presliding: np.ndarray | None = None,
           stick_s: float = 0.03) -> FrictionSetting:
        """The key of ``mode`` with the parameters it uses; ValueError when one it needs is missing."""
        def per_joint(values, name):
            if values is None:
                raise ValueError(f"{name} needed for standstill mode {mode}")
            return tuple(np.round(np.asarray(values, dtype=np.float64), 15).tolist())

        if mode == "velocity":
            return cls(mode)
        if mode in ("deadband", "target"):
            return cls(mode, deadband=per_joint(deadband, "deadband"))
        if mode == "presliding":
            return cls(mode, presliding=per_joint(presliding, "presliding distance"))
        if mode == "stiction":
            return cls(mode, presliding=per_joint(presliding, "presliding distance"), stick_s=float(stick_s))
        raise ValueError(f"unknown standstill mode {mode!r}")


@dataclass(eq=False)
class TermCache:
    """Arrays :class:`LogTerms` derives on demand, one table per kind of array.

    Attributes
    ----------
    friction : dict
        :class:`FrictionSetting` -> friction torque (N, n), N m.
    observer_input : dict
        :class:`FrictionSetting` -> ``tau_m - tau_F + C^T dq - g`` (N, n), N m.
    rigid_torque : dict
        Acceleration filter time constant in s -> inverse dynamics (N, n), N m.
    signals : dict
        Name (``target_acceleration``, ``target_acceleration_peak``, ``presliding_travel``,
        ``velocity_resolution``) -> array.
    saturation : dict
        (margin, hold in s) -> :class:`arcollide.detect.saturation.Saturation`.
    """

    friction: dict = field(default_factory=dict)
    observer_input: dict = field(default_factory=dict)
    rigid_torque: dict = field(default_factory=dict)
    signals: dict = field(default_factory=dict)
    saturation: dict = field(default_factory=dict)

    def clear(self) -> None:
        """Forget everything (memory)."""
        for table in (self.friction, self.observer_input, self.rigid_torque, self.signals, self.saturation):
            table.clear()


@dataclass(eq=False)
class LogTerms:
    """Everything a detector needs from one log, computed once.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    q, dq, tau_m : ndarray, shape (N, n)
        Joint position (rad), velocity (rad/s), motor torque (N m).
    dq_ref : ndarray, shape (N, n) or None
        Target velocity, rad/s.
    p, gravity, coriolis_t : ndarray, shape (N, n)
        Momentum (N m s), g(q) (N m), ``C^T dq`` (N m) from the robot model.
        ``gravity`` and ``coriolis_t`` are None in the terms of
        :func:`for_one_detector`, which let them go once the detector's
        observer input is formed.
    joint_names : tuple of str
        Column names (the robot model's order).
    source : Path or None
        Log file.
    metadata : dict
        The log's metadata (target topic, ...).
    model, friction
        The RobotModel and FrictionSet used (for lazily computed terms).
    drive_tau : ndarray, shape (N, n) or None
        The torque the drives gave (N m), where it is not ``tau_m``: a
        virtual collision changes the torque the observer sees
        (``tau_m - tau_ext``) and models a controller that absorbs the
        contact, so the drives stay as recorded and drive saturation is
        judged on this. None: on ``tau_m``.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau_m: np.ndarray
    dq_ref: np.ndarray | None
    p: np.ndarray
    gravity: np.ndarray | None
    coriolis_t: np.ndarray | None
    joint_names: tuple[str, ...]
    source: Path | None
    metadata: dict[str, Any]
    model: Any
    friction: Any
    cache: TermCache = field(default_factory=TermCache, repr=False)
    drive_tau: np.ndarray | None = None

    @property
    def where(self) -> str:
        """The log, for messages."""
        return str(self.source) if self.source is not None else "<in-memory log>"

    @property
    def n_samples(self) -> int:
        """N."""
        return int(self.t.size)

    def require_target(self, reason: str) -> np.ndarray:
        """The target velocity, or DetectError saying who needs it and what was looked for."""
        if self.dq_ref is None:
            raise DetectError(
                f"{self.where}: {reason} needs the target velocity, but the log has none "
                f"(looked for {_target_looked_for(self.metadata, self.source)})"
            )
        return self.dq_ref

    def target_acceleration(self) -> np.ndarray:
        """Target acceleration in rad/s^2 (N, n), cached."""
        return self._signal("target_acceleration",
                            lambda: gates.target_acceleration(self.t, self.require_target("target acceleration")))

    def target_acceleration_peak(self) -> np.ndarray:
        """``max_j |target acceleration_j|`` in rad/s^2 (N,), cached: what thresholds rising on every joint's
        acceleration (``[threshold_rise] source = "all"``) follow.

        Where the (N, n) acceleration is not cached, it is made a block of rows at a time and not kept
        (an hour's is 173 MB): the same values (:func:`arcollide.detect.gates.target_acceleration_peak`).
        """
        if "target_acceleration" in self.cache.signals:
            return self._signal("target_acceleration_peak",
                                lambda: abs_max_columns(self.cache.signals["target_acceleration"]))
        return self._signal("target_acceleration_peak", lambda: gates.target_acceleration_peak(
            self.t, self.require_target("target acceleration")))

    def presliding_travel(self) -> np.ndarray:
        """See :func:`arcollide.friction.standstill.presliding_travel`; cached, rad (N, n)."""
        return self._signal("presliding_travel", lambda: standstill.presliding_travel(self.q))

    def velocity_resolution(self) -> np.ndarray:
        """See :func:`velocity_resolution`; cached, rad/s (n,)."""
        return self._signal("velocity_resolution", lambda: velocity_resolution(self.dq))

    def _signal(self, name: str, make) -> np.ndarray:
        table = self.cache.signals
        if name not in table:
            table[name] = make()
        return table[name]

    def friction_torque(self, mode: str, deadband: np.ndarray | None = None,
                        presliding: np.ndarray | None = None, stick_s: float = 0.03) -> np.ndarray:
        """Friction torque (N, n) in N m for a standstill mode, cached.

        Parameters
        ----------
        mode : str
            ``velocity``: the friction model of the measured velocity.
            ``deadband``: below ``|dq| < deadband`` the model is replaced by
            the straight line through 0 and its value at the deadband edge
            (no chatter between +/- the static level from velocity noise).
            ``target``: below the deadband, friction is the edge value in the
            direction of the *target* velocity when the target moves
            (``|dq_ref| >= deadband``: the arm is breaking away), else the
            deadband line.
            ``presliding``: the friction model's level times a presliding
            state driven by the joint's displacement
            (:func:`arcollide.detect.filters.presliding_state` of
            :func:`presliding_travel`, encoder dither removed): smooth
            through reversals, holding the last direction's friction at
            standstill.
            ``stiction``: ``presliding``, except where the joint sticks
            (:func:`sticking`: hardly any travel over ``stick_s``): there
            friction takes up every change of ``tau_m + C^T dq - g - dp/dt``
            (what the model needs from friction with no external torque), up
            to the breakaway level, and the presliding state goes on from
            there once the joint moves. A stuck joint's friction is whatever
            holds it, so the controller winding up against it is not taken
            for an external torque, nor released as one at breakaway; the
            residual keeps the value it had when the joint stuck.
        deadband : ndarray, shape (n,)
            rad/s; needed by ``deadband`` and ``target``.
        presliding : ndarray, shape (n,)
            Presliding distance in rad; needed by ``presliding`` and ``stiction``.
        stick_s : float
            s; the window over which a stuck joint hardly travels
            (``stiction``), longer than a reversal takes to turn.
        """
        return self.friction_of(FrictionSetting.of(mode, deadband, presliding, stick_s))

    def friction_of(self, key: FrictionSetting) -> np.ndarray:
        """Friction torque (N, n) in N m of one setting, computed once per log."""
        if key not in self.cache.friction:
            self.cache.friction[key] = self._friction_torque(key)
        return self.cache.friction[key]

    def _friction_torque(self, key: FrictionSetting) -> np.ndarray:
        # the modes are friction's (arcollide.friction.standstill); what they need from the log and the
        # dynamics (travel, stuck samples, the torque a stuck joint's friction holds) is computed here
        names = list(self.joint_names)
        if key.mode == "velocity":
            return self.friction.torque(names, self.dq)
        if key.mode in ("deadband", "target"):
            plain = self.friction_of(FrictionSetting.of("velocity"))  # the plain friction, shared through the cache
            if key.mode == "deadband":
                return standstill.deadband_friction(self.friction, names, self.dq, np.array(key.deadband), plain)
            ref = self.require_target("standstill friction mode 'target'")
            return standstill.target_friction(self.friction, names, self.dq, ref, np.array(key.deadband), plain)
        distance = np.array(key.presliding)
        if key.mode == "presliding":
            state = filters.presliding_state(self.presliding_travel(), distance)
            return self.friction.presliding_torque(names, self.dq, state)
        # stiction: what friction must be for the model to hold with no external torque; dp/dt, not 0:
        # the arm's other joints accelerate through the stuck one's inertia coupling
        self._require_model_torques(key)
        balance = self.tau_m + self.coriolis_t - self.gravity - filters.derivative(self.t, self.p)
        # low-passed, or the residual would settle on one sample's differentiated-momentum noise
        balance = filters.first_order_lowpass(self.t, balance, STICK_BALANCE_FILTER_S)
        stuck = standstill.sticking(self.t, self.q, distance, key.stick_s)
        state = filters.presliding_state(self.presliding_travel(), distance, stuck=stuck,
                                         stuck_step=standstill.stuck_step(self.friction, names, balance))
        return self.friction.presliding_torque(names, self.dq, np.clip(state, -1.0, 1.0))

    def rigid_torque(self, accel_filter_s: float) -> np.ndarray:
        """Inverse dynamics without friction, with a filtered acceleration; N m (N, n), cached.

        The acceleration is the backward difference of dq on the actual steps,
        low-passed by ``1/(1 + s accel_filter_s)`` (exact first-order hold).
        """
        table = self.cache.rigid_torque
        key = float(accel_filter_s)
        if key not in table:
            from arcollide.robot.dynamics import inverse_dynamics

            ddq = filters.first_order_lowpass(self.t, filters.derivative(self.t, self.dq), accel_filter_s)
            table[key] = inverse_dynamics(self.model, self.q, self.dq, ddq)
        return table[key]

    def observer_input(self, key: FrictionSetting) -> np.ndarray:
        """``u = tau_m - tau_F + C^T dq - g`` with the friction of ``key``, N m (N, n), cached.

        Tune runs one observer per gain and rate filter on the same few
        friction settings. Where the friction of ``key`` is not cached, it is
        made a block of rows at a time and not kept
        (:mod:`arcollide.detect.inputs`, the same values), except for
        ``stiction``: a caller that needs the friction itself as well (the
        torque criterion, copies of the log sharing it) makes it first
        (:meth:`friction_of`), and ``u`` then reads it.
        """
        table = self.cache.observer_input
        if key not in table:
            self._require_model_torques(key)
            shape = np.shape(self.tau_m)
            whole = (key in self.cache.friction or key.mode not in inputs.BLOCKWISE_MODES or len(shape) != 2
                     or any(np.shape(a) != shape for a in (self.coriolis_t, self.gravity)))
            if whole:
                table[key] = filters.observer_input(self.tau_m, self.friction_of(key), self.coriolis_t, self.gravity)
            else:
                # the friction a block at a time, never kept whole: the same values (detect/inputs.py)
                if key.mode == "target":
                    self.require_target("standstill friction mode 'target'")
                blocks = inputs.friction_blocks(
                    self.friction, self.joint_names, key.mode, self.q, self.dq, self.dq_ref,
                    deadband=None if key.deadband is None else np.array(key.deadband),
                    presliding=None if key.presliding is None else np.array(key.presliding),
                    travel=self.cache.signals.get("presliding_travel"))
                table[key] = inputs.observer_input(self.tau_m, blocks, self.coriolis_t, self.gravity)
        return table[key]

    def _require_model_torques(self, key: FrictionSetting) -> None:
        if self.gravity is None or self.coriolis_t is None:
            raise ValueError(f"{self.where}: the terms of one detector (for_one_detector) have no g(q) and C^T dq "
                             f"left to form the observer input of another friction setting ({key.mode})")

    def clear_cache(self) -> None:
        """Drop cached friction/inverse-dynamics arrays (memory)."""
        self.cache.clear()


def prepare_log(log, model, friction, reading: Reading = Reading(), drive_log=None, workers: int = 1) -> LogTerms:
    """Model terms of one log, computed once (see module docstring).

    Parameters
    ----------
    log : JointLog
        The log; its joints are matched to the model by name.
    model : RobotModel
        Robot model (nominal or identified).
    friction : FrictionSet
        Friction per joint; must cover every model joint.
    reading : Reading
        The time base the filters step on (``stamps``, the log's own;
        ``nominal``, each sample on the nominal period, dropped samples
        counted; ``auto``, nominal where the samples are uniform and only the
        stamps jitter: :func:`arcollide.logs.timebase.on_time_base`) and the
        velocity the terms take on it (``log``, ``positions`` or ``auto``:
        :func:`arcollide.logs.velocity.on_velocity`). The result's ``t`` (and
        so every event time) is on that time base. Default: the log as it is.
    drive_log : JointLog, optional
        The same samples with the torque the drives gave, where ``log``'s is
        not it (``log`` carries virtual collisions, :func:`arcollide.sim.virtual.inject`):
        drive saturation is judged on its torque (``LogTerms.drive_tau``).
    workers : int
        Processes the model terms of a long log are shared between (this one
        included, :func:`arcollide.robot.dynamics.observer_terms`); the same terms.

    Returns
    -------
    LogTerms

    Raises
    ------
    LogError
        The log lacks a joint of the model; unknown time base.
    FrictionError
        The friction file has no entry for a joint (other joint names).
    """
    from arcollide.robot.dynamics import observer_terms

    names = tuple(model.joint_names)
    log = reading.apply(log.reorder(names))
    friction.static_levels(names)  # fails early, naming the friction file, on other joint names
    terms = observer_terms(model, log.q, log.dq, workers=workers)
    drive_tau = None
    if drive_log is not None:
        drive_tau = drive_log.reorder(names).tau
        if drive_tau.shape != log.tau.shape:
            raise ValueError(f"drive torque of shape {drive_tau.shape} for a log of {log.tau.shape}")
    return LogTerms(
        t=log.t, q=log.q, dq=log.dq, tau_m=log.tau, dq_ref=log.dq_ref,
        p=np.asarray(terms.p), gravity=np.asarray(terms.g), coriolis_t=np.asarray(terms.coriolis_t),
        joint_names=names, source=log.source, metadata=dict(log.metadata),
        model=model, friction=friction, drive_tau=drive_tau,
    )


@dataclass(eq=False)
class Signals:
    """Signals of one detector on one log.

    Attributes
    ----------
    t : ndarray, shape (N,)
        s.
    residual : ndarray (N, n) or None
        Observer residual r, N m.
    residual_criterion : ndarray (N, n) or None
        r as the residual criterion watches it: low-passed by the config's
        ``residual_filter_s``, N m; None where that is 0 (r itself).
    rate : ndarray (N, n) or None
        Filtered rate residual r', N m/s.
    torque_error : ndarray (N, n) or None
        ``tau_m - tau_model`` (inverse dynamics + friction), N m.
    suppressed : ndarray of bool, (N,) or (N, n)
        Gate mask (True = suppressed).
    thresholds : dict
        Criterion name -> threshold: (n,) array, or a
        :class:`~arcollide.detect.events.ThresholdSeries` when time-varying
        (see :meth:`threshold_values`).
    joint_names : tuple of str
    dq, dq_ref : ndarray (N, n) or None
        Measured and target velocity, rad/s; :attr:`velocity_error` is their
        difference (when the log has a target).
    saturation : Saturation or None
        Drive saturation (:mod:`arcollide.detect.saturation`): where every
        criterion is suppressed; None when the condition is off or the model
        has no effort limits.
    q : ndarray (N, n) or None
        Joint positions, rad (for isolation).
    model : RobotModel or None
        The robot model the signals were computed with (isolation's Jacobians).
    """

    t: np.ndarray
    residual: np.ndarray | None
    rate: np.ndarray | None
    torque_error: np.ndarray | None
    suppressed: np.ndarray
    thresholds: dict[str, np.ndarray]
    joint_names: tuple[str, ...]
    dq: np.ndarray | None = None
    dq_ref: np.ndarray | None = None
    saturation: Saturation | None = None
    q: np.ndarray | None = None
    model: Any = None
    residual_criterion: np.ndarray | None = None

    @property
    def saturated(self) -> np.ndarray | None:
        """(N,) bool, True where drive saturation suppresses every criterion; None without the condition."""
        return None if self.saturation is None else self.saturation.suppressed

    @property
    def velocity_error(self) -> np.ndarray | None:
        """``dq_ref - dq`` in rad/s (N, n), computed on use; None without a target."""
        if self.dq_ref is None or self.dq is None:
            return None
        return gates.velocity_error(self.dq_ref, self.dq)

    def threshold_values(self, name: str) -> np.ndarray:
        """Threshold of a criterion at every sample, (N, n), signal unit."""
        thr = self.thresholds[name]
        if isinstance(thr, ThresholdSeries):
            return thr.values()
        return np.broadcast_to(thr, (self.t.size, thr.size))

    def signal(self, name: str) -> np.ndarray:
        """The signal of a criterion (``rate``, ``residual``, ``torque``)."""
        residual = self.residual if self.residual_criterion is None else self.residual_criterion
        return {"rate": self.rate, "residual": residual, "torque": self.torque_error}[name]


def resolve_deadband(terms: LogTerms, config: DetectorConfig) -> np.ndarray:
    """Friction deadband per joint in rad/s: the configured values or factor x resolution."""
    if isinstance(config.deadband, str):
        res = terms.velocity_resolution()
        # a floor keeps the deadband meaningful on noise-free (simulated) data
        return np.maximum(config.deadband_factor * res, 1e-6)
    return config.per_joint("[observer] deadband", config.deadband, terms.joint_names, terms.where)


def friction_setting(terms: LogTerms, config: DetectorConfig) -> FrictionSetting:
    """The config's standstill friction on this log, as the key of the friction cache."""
    if config.standstill in PRESLIDING_MODES:
        distance = config.per_joint("[observer] presliding", config.presliding, terms.joint_names, terms.where)
        return FrictionSetting.of(config.standstill, presliding=distance, stick_s=config.stick_s)
    deadband = None if config.standstill == "velocity" else resolve_deadband(terms, config)
    return FrictionSetting.of(config.standstill, deadband)


def friction_for(terms: LogTerms, config: DetectorConfig) -> np.ndarray:
    """Friction torque (N, n) in N m with the config's standstill setting."""
    return terms.friction_of(friction_setting(terms, config))


def observer_input_for(terms: LogTerms, config: DetectorConfig) -> np.ndarray:
    """``u = tau_m - tau_F + C^T dq - g`` for the config's standstill mode, N m (N, n), cached."""
    return terms.observer_input(friction_setting(terms, config))


def gate_mask(terms: LogTerms, config: DetectorConfig) -> np.ndarray:
    """The config's gate on this log: bool (N,) or (N, n), True = suppressed."""
    g = config.gate
    if not config.gated_criteria:
        return gates.no_gate(terms.n_samples)
    ref = terms.require_target(f"gate {g.kind!r}")
    if g.kind == "velocity_error":
        thr = config.per_joint("[gate] threshold", g.threshold, terms.joint_names, terms.where)
        return gates.velocity_error_gate(terms.t, ref, terms.dq, thr, g.hold_s, g.per_joint)
    thr = config.per_joint("[gate] accel_threshold", g.accel_threshold, terms.joint_names, terms.where)
    return gates.target_gate(terms.t, ref, thr, g.hold_s, g.sign_change, g.per_joint, accel=terms.target_acceleration())


def saturation_for(terms: LogTerms, settings: SaturationSettings) -> Saturation | None:
    """A detector's saturation condition on this log; None when it is off or no joint has an effort limit.

    Judged on the drives' torque (``terms.drive_tau``, else ``tau_m``); the
    limits are the model's (``terms.model.tau_max``). Cached per (margin,
    hold): tune scores many candidates with one setting.
    """
    tau_max = getattr(terms.model, "tau_max", None)  # hand-made LogTerms may carry no model
    if not settings.enabled or tau_max is None:
        return None
    table = terms.cache.saturation
    key = (float(settings.margin), float(settings.hold_s))
    if key not in table:
        drive = terms.tau_m if terms.drive_tau is None else terms.drive_tau
        table[key] = saturation(terms.t, drive, tau_max, settings.margin, settings.hold_s)
    return table[key]


def threshold_spec(
    t: np.ndarray,
    base: np.ndarray,
    slope: np.ndarray,
    target_acc: np.ndarray | None,
    source: str = "joint",
    hold_s: float = 0.0,
) -> np.ndarray | ThresholdSeries:
    """Threshold ``base_j + slope_j * a_j(t)``, lazily: (n,) array or ThresholdSeries.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    base : ndarray, shape (n,)
        Constant part, signal unit.
    slope : ndarray, shape (n,)
        Rise per rad/s^2 of target acceleration, signal unit / (rad/s^2).
    target_acc : ndarray, shape (N, n) or None
        Target acceleration, rad/s^2 (None when every slope is 0). For
        ``source = "all"`` it may be (N, 1), ``max_i |acc_i|`` already
        (:meth:`LogTerms.target_acceleration_peak`): its own largest.
    source : str
        ``joint``: ``a_j = |acc_j|``; ``all``: ``a_j = max_i |acc_i|``.
    hold_s : float
        ``a`` is replaced by its running maximum over the trailing window
        ``[t - hold_s, t]`` (in samples of the median step) so the threshold
        stays up while the filters settle.

    Returns
    -------
    ndarray (n,) when every slope is 0, else a :class:`ThresholdSeries`.
    """
    base = np.asarray(base, dtype=np.float64)
    slope = np.asarray(slope, dtype=np.float64)
    if not np.any(slope > 0) or target_acc is None:
        return base
    if source == "all":
        a = abs_max_columns(target_acc)[:, None]
    else:
        a = np.abs(target_acc)
    if hold_s > 0 and a.shape[0] > 1:
        from arcollide._windows import trailing_max

        dt = float(np.median(np.diff(t[: min(t.size, 100_000)])))
        a = trailing_max(a, max(1, int(round(hold_s / dt)) + 1))
    return ThresholdSeries(base, slope, a)


def threshold_series(
    t: np.ndarray,
    base: np.ndarray,
    slope: np.ndarray,
    target_acc: np.ndarray | None,
    source: str = "joint",
    hold_s: float = 0.0,
) -> np.ndarray:
    """:func:`threshold_spec` as an array: (n,) if constant, else (N, n), signal unit."""
    spec = threshold_spec(t, base, slope, target_acc, source, hold_s)
    return spec.values() if isinstance(spec, ThresholdSeries) else spec


PARALLEL_SIGNALS_MIN_SAMPLES = 100_000
"""Samples from which ``workers`` > 1 make the gate and thresholds in a thread beside the observer (100 s at
1 kHz): there they take some 10 ms, against 0.15 ms to start and join the thread (measured); shorter logs,
the bundled ones and the tests', stay on one thread, where there is little to win."""


def compute_signals(terms: LogTerms, config: DetectorConfig, workers: int = 1) -> Signals:
    """Observer, rate residual, torque error, gate and thresholds of one config.

    Parameters
    ----------
    terms : LogTerms
    config : DetectorConfig
    workers : int
        Threads: with more than one (and a log of at least
        :data:`PARALLEL_SIGNALS_MIN_SAMPLES`), the gate, the thresholds and
        drive saturation are made in a second thread while this one runs
        the friction and the observer, which they do not depend on (numpy
        and the compiled kernels release the GIL). The same signals.

    Raises
    ------
    DetectError
        A per-joint table of the config lacks a joint of the log; the config
        needs the target velocity and the log has none.
    """
    names = terms.joint_names
    config.check_joints(names, terms.where)
    reason = config.target_reason()
    if reason:
        terms.require_target(reason)
    if workers > 1 and terms.n_samples >= PARALLEL_SIGNALS_MIN_SAMPLES:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(1, thread_name_prefix="gate-thresholds") as pool:
            beside = pool.submit(_gate_and_thresholds, terms, config)
            residual, residual_criterion, rate, torque_error = _observer_signals(terms, config)
            suppressed, thresholds, saturated = beside.result()
    else:
        residual, residual_criterion, rate, torque_error = _observer_signals(terms, config)
        suppressed, thresholds, saturated = _gate_and_thresholds(terms, config)
    return Signals(terms.t, residual, rate, torque_error, suppressed, thresholds, names,
                   dq=terms.dq, dq_ref=terms.dq_ref, saturation=saturated,
                   q=terms.q, model=terms.model, residual_criterion=residual_criterion)


def _observer_signals(terms: LogTerms, config: DetectorConfig):
    """(residual, residual criterion, rate, torque error) of one config, None where it has no such criterion."""
    names = terms.joint_names
    residual = rate = torque_error = None
    if config.uses_observer:
        gains = config.per_joint("[observer] gain", config.gain, names, terms.where)
        u = _formed_observer_input(terms, config)
        if "rate" in config.criteria:
            residual, rate = filters.observer_and_rate(terms.t, terms.p, u, gains,
                                                       config.rate_filters(names, terms.where),
                                                       order=config.rate_order)
        else:
            residual = filters.momentum_observer(terms.t, terms.p, u, gains)
    residual_criterion = None
    if "residual" in config.criteria and config.residual_filter_s > 0.0:
        residual_criterion = filters.first_order_lowpass(terms.t, residual, config.residual_filter_s)
    if "torque" in config.criteria:
        tau_model = terms.rigid_torque(config.torque_accel_filter_s) + friction_for(terms, config)
        torque_error = terms.tau_m - tau_model
    return residual, residual_criterion, rate, torque_error


def _formed_observer_input(terms: LogTerms, config: DetectorConfig) -> np.ndarray:
    """The config's ``u``; with a torque criterion, its friction made whole and kept first, which ``u`` then
    reads (made by blocks, it would be made again for the torque)."""
    if "torque" in config.criteria:
        friction_for(terms, config)
    return observer_input_for(terms, config)


def _gate_and_thresholds(terms: LogTerms, config: DetectorConfig):
    """(gate mask, thresholds per criterion, drive saturation) of one config: what does not need the observer."""
    names = terms.joint_names
    suppressed = gate_mask(terms, config)
    thresholds = {}
    for name in config.criteria:
        base = config.per_joint(f"[thresholds] {name}", config.thresholds[name], names, terms.where)
        slope = config.per_joint(f"[threshold_rise] {name}", config.threshold_rise.get(name, 0.0), names, terms.where)
        acc = None
        if np.any(slope > 0) and config.rise_source == "all":
            acc = terms.target_acceleration_peak()[:, None]  # all that source "all" reads of the acceleration
        elif np.any(slope > 0):
            acc = terms.target_acceleration()
        thresholds[name] = threshold_spec(terms.t, base, slope, acc, config.rise_source, config.rise_hold_s)
    return suppressed, thresholds, saturation_for(terms, config.saturation)


def criteria_of(signals: Signals, config: DetectorConfig) -> list[Criterion]:
    """The config's criteria on these signals (gate applied where configured, drive saturation everywhere)."""
    out = []
    closed = config.closed_factors(signals.joint_names)
    for name in config.criteria:
        sup = signals.suppressed if name in config.gated_criteria else None
        out.append(Criterion(name, signals.signal(name), signals.thresholds[name], sup, closed,
                             saturated=signals.saturated))
    return out


def event_spans(signals: Signals, config: DetectorConfig) -> tuple[EventSpans, list[Criterion]]:
    """Event sample spans and the criteria (fast path for tuning: no event details)."""
    criteria = criteria_of(signals, config)
    return _spans_of(signals, config, alarm_mask(criteria)), criteria


def _spans_of(signals: Signals, config: DetectorConfig, alarm: np.ndarray) -> EventSpans:
    if config.settle_s > 0 and signals.t.size:
        # start-up: the observer starts at rest and the arm may still settle
        alarm[: np.searchsorted(signals.t, signals.t[0] + config.settle_s, side="left")] = False
    return find_events(signals.t, alarm, config.debounce, config.refractory_s)


def detect_events(signals: Signals, config: DetectorConfig) -> list[dict]:
    """Events (one format, see :mod:`arcollide.detect.events`) of one config, in time order.

    Drive saturation adds one event per suppressed stretch, ``"signal": "saturation"``
    (:func:`arcollide.detect.saturation.saturation_events`).
    """
    events = _collision_events(signals, config)
    if signals.saturation is None:
        return events
    events += saturation_events(signals.t, signals.saturation, signals.joint_names)
    return sorted(events, key=lambda e: e["t"])


def _collision_events(signals: Signals, config: DetectorConfig) -> list[dict]:
    criteria = criteria_of(signals, config)
    # every criterion's mask kept: the events' description reads it instead of comparing again
    over = over_masks(criteria)
    spans = _spans_of(signals, config, alarm_of(over))
    if len(spans) == 0:
        return []
    t = signals.t
    if (config.isolation_noise is not None and signals.residual is not None and signals.q is not None
            and signals.model is not None):
        # each joint's residual against its own noise, the links the data allow (detect/isolation.py)
        noise = config.per_joint("[isolation] noise", config.isolation_noise, signals.joint_names)
        found = isolate_events(t, signals.residual, signals.q, spans.start, spans.fire, noise, signals.model,
                               config.isolation_horizon_s, config.isolation_filter_s, config.isolation_level)
        return describe_events(t, spans, criteria, signals.joint_names, [f["link"] for f in found], found, over)
    iso_signal = signals.signal("residual") if signals.residual is not None else signals.torque_error
    # isolation is relative to the residual (or torque) thresholds when they
    # are constant, else to the largest change within the event
    iso_name = "residual" if signals.residual is not None else "torque"
    thr = signals.thresholds.get(iso_name)
    if thr is None and iso_name in config.thresholds:
        thr = config.per_joint(f"[thresholds] {iso_name}", config.thresholds[iso_name], signals.joint_names)
    scale = thr if isinstance(thr, np.ndarray) and thr.ndim == 1 else None
    window_end = np.searchsorted(t, t[spans.end] + config.isolation_window_s, side="right") - 1
    links = isolate_links(iso_signal, spans, window_end, config.isolation_fraction, scale)
    return describe_events(t, spans, criteria, signals.joint_names, links, over=over)


@dataclass
class DetectionResult:
    """Signals and events of one log."""

    terms: LogTerms
    signals: Signals
    events: list[dict]


def for_one_detector(terms: LogTerms, config: DetectorConfig) -> LogTerms:
    """The terms as one detector needs them: its friction and observer input formed, g(q) and ``C^T dq`` let go.

    The observer needs ``p`` and ``u`` only, so the two arrays ``u`` was formed
    from are dropped before the observer's outputs are made (an hour of six
    joints: 173 MB each). A fresh process's detect of the hour with the
    bundled detector peaked at 1.77 GB against 2.11 GB with them kept (MCAP:
    1.68 against 2.02 GB). On the machine of the README's figures, where
    memory beyond what a process has touched before is slow, that took
    0-0.7 s off (alternately in fresh processes: Parquet 3.2-3.3 s either
    way in a quiet spell, 3.0-3.1 against 3.2-5.9 s in a busy one; MCAP
    4.3-4.9 against 5.0-5.3 s).

    Parameters
    ----------
    terms : LogTerms
        From :func:`prepare_log`; left as it is (its cache is shared).
    config : DetectorConfig
        The one detector the returned terms serve.

    Returns
    -------
    LogTerms
        ``gravity`` and ``coriolis_t`` None; the observer input of another
        friction setting is a ValueError.
    """
    if config.uses_observer:
        _formed_observer_input(terms, config)
    elif config.standstill == "stiction":
        friction_for(terms, config)  # stiction's friction reads g and C^T dq
    return replace(terms, gravity=None, coriolis_t=None)


def detect_log(log, model, friction, config: DetectorConfig, time_base: str | None = None,
               workers: int = 1, keep_model_torques: bool = True) -> DetectionResult:
    """Run one detector on one log: model terms (on the detector's time base, or ``time_base`` where given,
    with its velocity, and ``workers``, see :func:`prepare_log`), signals, events.

    ``keep_model_torques`` False: the result's terms are :func:`for_one_detector`'s, without g(q) and
    ``C^T dq`` (``arcollide detect`` and ``evaluate``, which need nothing more of them).
    """
    reading = config.reading if time_base is None else replace(config.reading, time_base=time_base)
    terms = prepare_log(log, model, friction, reading, workers=workers)
    if not keep_model_torques:
        terms = for_one_detector(terms, config)
    signals = compute_signals(terms, config, workers)
    return DetectionResult(terms, signals, detect_events(signals, config))
