"""Gates: masks of samples where a detection criterion is suppressed.

A gate output is a boolean mask, ``True`` = suppressed (the arm is in a phase
where the model error is known to be large: start, stop, reversal). Masks are
(N,) for the whole arm or (N, n) per joint. All functions are pure array
functions; thresholds and hold times are arguments.

Gate kinds
----------
``none``
    Nothing is suppressed.
``velocity_error``
    The paper's gate (section 5.3): ``|dq_ref - dq| > threshold`` on any joint
    (or per joint), and for ``hold_s`` after it drops below. A collision under
    position control also raises the tracking error, so this gate can hide a
    real collision.
``target``
    Built from the target alone, which a collision cannot trigger: target
    acceleration ``|d(dq_ref)/dt| > accel_threshold`` or a sign change of the
    target velocity (start, stop and reversal included, since 0 is its own
    sign), and for ``hold_s`` after.
"""

from __future__ import annotations

import numpy as np

from arcollide._columns import abs_max_columns, any_columns, row_block
from arcollide.detect.filters import derivative

GATE_KINDS = ("none", "velocity_error", "target")
# Rows per chunk: keeps the (rows, n) temporaries in cache.
_CHUNK = 1 << 16


def hold(t: np.ndarray, trigger: np.ndarray, hold_s: float) -> np.ndarray:
    """Extend a trigger mask by a hold time.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s.
    trigger : ndarray of bool, shape (N,) or (N, n)
        Samples where the gate condition holds.
    hold_s : float
        Hold time in s, >= 0: a sample is suppressed when a trigger sample lies
        in ``[t - hold_s, t]`` (with 1 ns of slack for rounding of stamps).

    Returns
    -------
    ndarray of bool, same shape as ``trigger``
        Suppression mask.
    """
    t = np.asarray(t, dtype=np.float64)
    trigger = np.asarray(trigger, dtype=bool)
    if hold_s <= 0.0:
        return trigger.copy()
    if not trigger.any() and np.isfinite(hold_s):  # the usual drive-saturation mask: nothing to hold (0.19 s an hour)
        return np.zeros(trigger.shape, dtype=bool)
    tt = t if trigger.ndim == 1 else t[:, None]
    last = np.where(trigger, tt, -np.inf)
    np.maximum.accumulate(last, axis=0, out=last)
    # 1 ns slack: stamps are floats, a hold of exactly k steps must not lose one
    return (tt - last) <= hold_s + 1e-9


def _combine(exceed: np.ndarray, per_joint: bool) -> np.ndarray:
    return exceed if per_joint else any_columns(exceed)


def _threshold_block(threshold, n_rows: int, n: int) -> np.ndarray:
    thr = np.broadcast_to(np.asarray(threshold, dtype=np.float64), (n,))
    return row_block(thr, min(n_rows, _CHUNK))


def velocity_error(dq_ref: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """Tracking error ``e = dq_ref - dq`` in rad/s, (N, n)."""
    return np.asarray(dq_ref, dtype=np.float64) - np.asarray(dq, dtype=np.float64)


def velocity_error_gate(
    t: np.ndarray,
    dq_ref: np.ndarray,
    dq: np.ndarray,
    threshold: np.ndarray | float,
    hold_s: float,
    per_joint: bool = False,
) -> np.ndarray:
    """The paper's velocity-error gate.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s.
    dq_ref, dq : ndarray, shape (N, n)
        Target and measured joint velocity in rad/s.
    threshold : float or ndarray, shape (n,)
        ``|e|`` above which detection is suppressed, rad/s (common or per joint).
    hold_s : float
        Hold time after ``|e|`` drops below the threshold, s.
    per_joint : bool
        Return a per-joint mask (N, n) instead of one for the arm (N,).

    Returns
    -------
    ndarray of bool
        ``True`` where suppressed.
    """
    n_rows = dq.shape[0]
    thr = _threshold_block(threshold, n_rows, dq.shape[1])
    exceed = np.empty((n_rows, dq.shape[1]) if per_joint else n_rows, dtype=bool)
    # row chunks keep the temporaries in cache
    for s in range(0, n_rows, _CHUNK):
        sl = slice(s, min(n_rows, s + _CHUNK))
        e = np.subtract(dq_ref[sl], dq[sl])
        np.abs(e, out=e)
        exceed[sl] = _combine(e > thr[: e.shape[0]], per_joint)
    return hold(t, exceed, hold_s)


def target_acceleration(t: np.ndarray, dq_ref: np.ndarray) -> np.ndarray:
    """Target joint acceleration in rad/s^2 from the target velocity, (N, n).

    Backward difference on the actual time steps (the target is noise-free
    in a controller log, so no filter is applied).
    """
    return derivative(t, dq_ref)


def target_acceleration_peak(t: np.ndarray, dq_ref: np.ndarray, rows: int = _CHUNK) -> np.ndarray:
    """``max_j |target acceleration_j|`` in rad/s^2, (N,): :func:`target_acceleration` reduced over the joints.

    Made ``rows`` rows at a time, without the (N, n) acceleration (an hour of
    six joints is 173 MB): each block's backward differences are those of the
    whole log, the step into its first row included.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    dq_ref : ndarray, shape (N, n)
        Target velocity, rad/s.
    rows : int
        Rows per block.
    """
    t = np.asarray(t, dtype=np.float64)
    dq_ref = np.asarray(dq_ref, dtype=np.float64)
    if t.size < 2:
        return abs_max_columns(target_acceleration(t, dq_ref))
    out = np.empty(t.size)
    for s in range(0, t.size, rows):
        start = max(s - 1, 0)  # the sample before the block: the step into its first row
        part = abs_max_columns(target_acceleration(t[start : s + rows], dq_ref[start : s + rows]))
        out[s : s + rows] = part if s == 0 else part[1:]
    return out


def target_gate(
    t: np.ndarray,
    dq_ref: np.ndarray,
    accel_threshold: np.ndarray | float,
    hold_s: float,
    sign_change: bool = True,
    per_joint: bool = False,
    accel: np.ndarray | None = None,
) -> np.ndarray:
    """Gate from the target velocity alone.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s.
    dq_ref : ndarray, shape (N, n)
        Target joint velocity in rad/s.
    accel_threshold : float or ndarray, shape (n,)
        Target acceleration above which detection is suppressed, rad/s^2;
        ``inf`` to use only sign changes.
    hold_s : float
        Hold time after the condition ends, s.
    sign_change : bool
        Also trigger on a sign change of the target velocity (a sample whose
        sign, with 0 as its own sign, differs from the previous one).
    per_joint : bool
        Per-joint mask (N, n) instead of one for the arm (N,).
    accel : ndarray, shape (N, n), optional
        Precomputed :func:`target_acceleration` (rad/s^2), to save work.

    Returns
    -------
    ndarray of bool
        ``True`` where suppressed.
    """
    dq_ref = np.asarray(dq_ref, dtype=np.float64)
    acc = target_acceleration(t, dq_ref) if accel is None else accel
    n_rows = dq_ref.shape[0]
    thr = _threshold_block(accel_threshold, n_rows, dq_ref.shape[1])
    exceed = np.empty((n_rows, dq_ref.shape[1]) if per_joint else n_rows, dtype=bool)
    for s in range(0, n_rows, _CHUNK):
        sl = slice(s, min(n_rows, s + _CHUNK))
        cond = np.abs(acc[sl])
        cond = cond > thr[: cond.shape[0]]
        if sign_change:
            prev = slice(max(s - 1, 0), sl.stop - 1)
            sign_now = np.sign(dq_ref[sl])
            sign_prev = np.sign(dq_ref[prev])
            if s == 0:
                sign_prev = np.concatenate([sign_now[:1], sign_prev])
            cond |= sign_now != sign_prev
        exceed[sl] = _combine(cond, per_joint)
    return hold(t, exceed, hold_s)


def no_gate(n_samples: int) -> np.ndarray:
    """Mask of the ``none`` gate: nothing suppressed, shape (N,)."""
    return np.zeros(int(n_samples), dtype=bool)
