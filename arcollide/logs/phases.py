"""Motion phases of a target motion: standstill, accelerating, decelerating, constant, reversal.

Used to say where a collision fell (simulator truth files, tune's recall by
phase) and to find starts, stops and reversals in a log (report).
"""

from __future__ import annotations

import numpy as np

PHASES = ("standstill", "accelerating", "decelerating", "constant", "reversal")
"""Motion phase names, as written in truth files (index = phase code)."""


def motion_phases(
    t: np.ndarray, dq: np.ndarray, ddq: np.ndarray, still_speed: float = 1e-3, accel_threshold: float = 0.05,
    reversal_window: float = 0.1,
) -> np.ndarray:
    """Motion phase code per sample (index into :data:`PHASES`) of a target motion.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    dq, ddq : ndarray, shape (N, n)
        Target joint velocity (rad/s) and acceleration (rad/s^2).
    still_speed : float
        rad/s.
    accel_threshold : float
        rad/s^2.
    reversal_window : float
        s.

    Returns
    -------
    ndarray of int, shape (N,)

    Notes
    -----
    * standstill: every joint's target speed below ``still_speed`` rad/s;
    * reversal: within ``reversal_window`` s of a moving joint's target
      velocity changing sign (it exceeds 10 ``still_speed`` on both sides);
    * accelerating / decelerating: the target joint speed vector's norm
      changes faster than ``accel_threshold`` rad/s^2 up or down;
    * constant: moving otherwise.
    """
    # Median step: a recorded log's first step may be a gap (the report applies this to real logs).
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-3
    speed = np.linalg.norm(dq, axis=1)
    rate = np.einsum("ij,ij->i", dq, ddq) / np.maximum(speed, 1e-12)
    phase = np.full(speed.size, PHASES.index("constant"))
    phase[rate > accel_threshold] = PHASES.index("accelerating")
    phase[rate < -accel_threshold] = PHASES.index("decelerating")
    reversal = np.zeros(speed.size, dtype=bool)
    half = max(1, int(round(reversal_window / dt)))
    moving = 10 * still_speed
    for j in range(dq.shape[1]):
        sign = np.sign(np.where(np.abs(dq[:, j]) > moving, dq[:, j], 0.0))
        idx = np.flatnonzero(sign != 0)
        if idx.size < 2:
            continue
        flips = idx[1:][(sign[idx[1:]] != sign[idx[:-1]]) & (idx[1:] - idx[:-1] < 2 * half)]
        for k in flips:
            reversal[max(0, k - half) : k + half] = True
    phase[reversal] = PHASES.index("reversal")
    phase[np.all(np.abs(dq) < still_speed, axis=1) & ~reversal] = PHASES.index("standstill")
    return phase
