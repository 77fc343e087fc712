"""A candidate and its thresholds as a detector: the :class:`~arcollide.detect.config.DetectorConfig` tune writes.

The settings tune fixes rather than searches live here too: the threshold
rise follows the largest target acceleration over the joints, held
:data:`RISE_HOLD_S`, and the torque detector's acceleration filter.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from arcollide.detect.config import PRESLIDING_MODES, DetectorConfig, GateSettings, SaturationSettings
from arcollide.tune.levels import CriterionLevels
from arcollide.tune.space import Candidate

RISE_SOURCE = "all"
"""Threshold rise driven by the largest target acceleration over the joints
(model error on one joint comes from the accelerations of all of them)."""
RISE_HOLD_S = 0.1
"""Hold of the rise drive, s: the filtered signals lag the acceleration."""
TORQUE_ACCEL_FILTER_S = 0.01
"""Low-pass of the differentiated velocity for the torque detector, s."""
NOISE_FLOOR_N_M = 1e-6
"""Smallest isolation noise level written, N m: a residual that never moves in quiet time (a joint whose
model and friction are exact in simulation) still needs a positive level."""


def closed_factor(cand: Candidate, thresholds: CriterionLevels) -> np.ndarray | None:
    """A soft gate's threshold factor per joint, (n,) >= 1; None for a hard gate (or none).

    The largest ratio of closed to open threshold over the gated criteria
    (the detector file has one factor per joint for every gated criterion);
    1 where a joint is switched off or the gate never closed in quiet time.
    """
    if not cand.gate.soft:
        return None
    out = None
    for crit in cand.criteria:
        if not cand.gated(crit) or crit not in thresholds.closed:
            continue
        open_ = np.asarray(thresholds.open[crit], dtype=np.float64)
        with np.errstate(invalid="ignore"):
            ratio = np.where(np.isfinite(open_), np.asarray(thresholds.closed[crit]) / open_, 1.0)
        out = ratio if out is None else np.maximum(out, ratio)
    return None if out is None else np.maximum(out, 1.0)


def candidate_config(cand: Candidate, thresholds: CriterionLevels | None, joint_names: Sequence[str],
                     refractory_s: float = 0.2, settle_s: float = 0.0,
                     saturation: SaturationSettings | None = None,
                     isolation_noise: np.ndarray | None = None) -> DetectorConfig:
    """:class:`DetectorConfig` of a candidate with its per-joint thresholds.

    Parameters
    ----------
    cand : Candidate
    thresholds : CriterionLevels or None
        Base thresholds per criterion, (n,) (N m/s for ``rate``, N m
        otherwise), and a soft gate's closed ones; None gives thresholds of 1
        (a configuration for computing signals and gate masks only).
    joint_names : sequence of str
    refractory_s : float
        Crossings closer than this merge into one event, s.
    settle_s : float
        Start-up time without alarms, s.
    saturation : SaturationSettings, optional
        The drive saturation condition (default: its defaults).
    isolation_noise : ndarray, shape (n,), optional
        The residual's collision-free noise level per joint, N m
        (:func:`arcollide.tune.statistics.isolation_noise`): isolation by
        significance (:mod:`arcollide.detect.isolation`); None: by fraction
        of the thresholds.
    """
    names = list(joint_names)
    g = cand.gate
    applies = tuple(c for c in cand.criteria if cand.gated(c)) or ("rate",)
    gate = GateSettings(
        kind=g.kind,
        threshold=g.threshold if g.kind == "velocity_error" else 0.05,
        accel_threshold=g.threshold if g.kind == "target" else float("inf"),
        sign_change=True,
        hold_s=g.hold_s,
        per_joint=g.per_joint,
        applies_to=applies,
    )
    closed = closed_factor(cand, thresholds) if thresholds is not None else None
    if closed is not None:
        gate = dataclasses.replace(gate, closed_factor={j: float(v) for j, v in zip(names, closed)})
    thr = {c: {j: 1.0 for j in names} for c in cand.criteria}
    rise: dict[str, dict[str, float]] = {}
    if thresholds is not None:
        thr = {c: {j: float(v) for j, v in zip(names, thresholds.open[c])} for c in cand.criteria}
        # an unwatched joint (inf) has no rise: inf * 0 acceleration would be nan
        rise = {c: {j: float(v) * cand.rise_of(c) if np.isfinite(v) else 0.0
                    for j, v in zip(names, thresholds.open[c])}
                for c in cand.criteria if cand.rise_of(c) > 0}
    return DetectorConfig(
        kind=cand.kind,
        gain=_per_joint_value(cand.gain, names) if cand.kind != "torque" else 50.0,
        thresholds=thr,
        rate_filter_s=_rate_filter(cand, names),
        # as the candidate's signals were computed (one rule: Candidate.signals)
        rate_estimate=cand.signals.rate_estimate,
        residual_filter_s=cand.signals.residual_filter_s,
        standstill=cand.standstill,
        deadband=float(cand.deadband) if cand.deadband > 0 else "auto",
        presliding=dict(cand.presliding) if cand.standstill in PRESLIDING_MODES and cand.presliding else None,
        threshold_rise=rise,
        rise_source=RISE_SOURCE,
        rise_hold_s=RISE_HOLD_S,
        torque_accel_filter_s=TORQUE_ACCEL_FILTER_S,
        gate=gate,
        debounce=int(cand.debounce),
        refractory_s=float(refractory_s),
        settle_s=float(settle_s),
        saturation=saturation if saturation is not None else SaturationSettings(),
        isolation_noise=(None if isolation_noise is None or cand.kind == "torque"
                         else {j: max(float(v), NOISE_FLOOR_N_M) for j, v in zip(names, isolation_noise)}),
    )


def _per_joint_value(value, names: Sequence[str]) -> float | dict[str, float]:
    """One number, or a table by joint name where the candidate has one value per joint (a tuple)."""
    if isinstance(value, tuple):
        if len(value) != len(names):
            raise ValueError(f"{len(value)} per-joint values for {len(names)} joints")
        return {j: float(v) for j, v in zip(names, value)}
    return float(value)


def _rate_filter(cand: Candidate, names: Sequence[str]) -> float | dict[str, float]:
    """The detector file's ``rate_filter_s``: one number, or a table when the candidate has one per joint."""
    return _per_joint_value(cand.rate_filter_s, names) if cand.uses_rate else 0.01


def needs_target(cand: Candidate) -> bool:
    """Whether a candidate needs the logs' target velocity."""
    return cand.gate.kind != "none" or cand.rise > 0 or cand.standstill == "target"
