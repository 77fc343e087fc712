"""The velocity an observer takes: the log's, or the backward difference of its positions.

The momentum observer puts the velocity into the momentum ``p = M(q) dq``
and the rate residual differentiates that, so velocity noise reaches the
rate residual amplified by the inertia and the gain. Many drives report a
velocity much noisier than their encoders: on the realistic sensor model (a
real arm's measured levels, :mod:`arcollide.sim.sensors`) the reported
velocity carries 7.5 mrad/s of noise while the encoder's step over one
period is a few tenths of a mrad/s, and on the nominal time base the
positions' backward difference is exact to that step. It also lags less
(half a period, against a drive filter's few).

Which one is better is a property of the sensors, measured on the log
itself (:func:`velocity_noise`, the project's "SG measure": the standard
deviation of the signal minus a 31-sample cubic Savitzky-Golay fit), per
joint: ``auto`` takes the positions' difference for a joint whose noise by
that measure is below :data:`POSITIONS_PREFERRED` times the log's velocity's.

The difference is taken on the log's times as they stand, so it belongs
after the time base (:mod:`arcollide.logs.timebase`): on late stamps it is
noisy, the measure sees that, and ``auto`` keeps the log's velocity.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from arcollide.errors import LogError
from arcollide.logs.derivative import backward_difference

VELOCITY_SOURCES = ("log", "positions", "auto")
"""``log``: the log's velocity (recorded, or differentiated by the reader); ``positions``: the
backward difference of the positions; ``auto``: per joint, whichever :func:`velocity_noise` finds quieter."""

POSITIONS_PREFERRED = 0.5
"""``auto`` takes the positions' difference where its noise is below this share of the log's velocity's:
on clean encoders both are a few tenths of a mrad/s (mostly motion and quantization) and the log's,
already filtered by the drive, stays; on the realistic sensors the share is about 0.02."""

NOISE_WINDOW = 31
"""Samples of the Savitzky-Golay fit of the noise measure (31 ms at 1 kHz: motion of an arm is smooth over it)."""

NOISE_ORDER = 3
"""Polynomial order of that fit."""

MAX_NOISE_SAMPLES = 300_000
"""Samples the noise measure looks at (5 min at 1 kHz; the sensors do not change within a log)."""


def velocity_noise(v: np.ndarray) -> np.ndarray:
    """Noise of a velocity per joint: std of ``v`` minus its Savitzky-Golay fit, rad/s, shape (n,).

    The fit (:data:`NOISE_WINDOW` samples, order :data:`NOISE_ORDER`) follows
    an arm's motion, so what is left is noise and what changes faster than
    motion can. NaN where there are fewer samples than the window.
    """
    from scipy.signal import savgol_filter

    v = np.asarray(v, dtype=np.float64)
    if v.shape[0] < NOISE_WINDOW:
        return np.full(v.shape[1], np.nan)
    return np.std(v - savgol_filter(v, NOISE_WINDOW, NOISE_ORDER, axis=0), axis=0)


def on_velocity(log, source: str):
    """The log with the velocity ``source`` names (``log``, ``positions`` or ``auto``).

    The result's ``metadata["observer_velocity"]`` names, per joint name,
    what it carries (``log`` or ``positions``); with ``auto`` also
    ``metadata["velocity_noise"]``: joint name -> both measures, rad/s, on
    the first :data:`MAX_NOISE_SAMPLES` samples (but the very first, which
    has no step before it). Target velocity and everything else are kept.

    Parameters
    ----------
    log : JointLog
        On the time base the difference is to be taken on.
    source : str
        One of :data:`VELOCITY_SOURCES`.

    Returns
    -------
    JointLog
        ``log`` itself for ``log``; else a copy with the chosen velocity in ``dq`` (rad/s).

    Raises
    ------
    LogError
        Unknown source.
    """
    if source not in VELOCITY_SOURCES:
        raise LogError(f"unknown velocity source '{source}' (choose {', '.join(VELOCITY_SOURCES)})")
    if source == "log":
        return log
    n = log.dq.shape[1]
    differenced = backward_difference(log.t, log.q, log.dq[0])
    meta = dict(log.metadata)
    if source == "positions":
        take = np.ones(n, dtype=bool)
    else:
        head = slice(1, MAX_NOISE_SAMPLES)  # the first sample is the log's own in both
        logged, positional = velocity_noise(log.dq[head]), velocity_noise(differenced[head])
        take = positional < POSITIONS_PREFERRED * logged  # False where undefined (a short log)
        meta["velocity_noise"] = {j: {"log": float(a), "positions": float(b)}
                                  for j, a, b in zip(log.joint_names, logged, positional)}
    meta["observer_velocity"] = {j: "positions" if x else "log" for j, x in zip(log.joint_names, take)}
    if not take.any():
        return replace(log, metadata=meta)
    dq = np.where(take, differenced, log.dq)
    return replace(log, dq=dq, metadata=meta)
