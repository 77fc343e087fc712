"""Velocity from position when a log does not record it."""

from __future__ import annotations

import numpy as np

# Joint motion of an arm has little content above ~10-20 Hz, while
# differentiating quantized encoder positions amplifies noise in proportion to
# frequency. 50 Hz keeps impact transients of a few tens of ms recognizable.
DEFAULT_CUTOFF_HZ = 50.0
_ORDER = 2


def backward_difference(t: np.ndarray, x: np.ndarray, first: np.ndarray | None = None) -> np.ndarray:
    """Backward difference ``(x_i - x_i-1) / h_i`` on the actual steps: causal, half a step behind.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s.
    x : ndarray, shape (N, n) or (N,)
        Signal, unit U.
    first : ndarray, optional
        Value at sample 0, which has no step before it (U/s); default: sample 1's.

    Returns
    -------
    ndarray, same shape as ``x``
        Derivative in U/s (0 for a single sample without ``first``).
    """
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if t.size < 2:
        return np.zeros_like(x) if first is None else np.broadcast_to(first, x.shape).astype(np.float64)
    h = np.diff(t)
    if x.ndim == 2:
        h = h[:, None]
    # into the output, no temporaries: an hour of 6 joints is 170 MB an array
    out = np.empty_like(x)
    np.subtract(x[1:], x[:-1], out=out[1:])
    out[1:] /= h
    out[0] = out[1] if first is None else first
    return out


def differentiate(t: np.ndarray, q: np.ndarray, cutoff_hz: float = DEFAULT_CUTOFF_HZ
                  ) -> tuple[np.ndarray, str]:
    """Joint velocity from joint position: central difference, then zero-phase low-pass.

    The derivative is taken on the actual, non-uniform time steps (second-order
    central difference of ``numpy.gradient``, one-sided at the ends). It is then
    filtered forward and backward (``scipy.signal.sosfiltfilt``, so no delay)
    with a 2nd-order Butterworth low-pass of cutoff ``cutoff_hz``, designed for
    the median sample rate. The filter is skipped when the cutoff is at or above
    0.45 times the sample rate (nothing to remove) or the log is too short to
    filter.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Strictly increasing sample times in s.
    q : ndarray, shape (N, n)
        Joint positions in rad.
    cutoff_hz : float
        Low-pass cutoff in Hz.

    Returns
    -------
    dq : ndarray, shape (N, n)
        Joint velocity in rad/s.
    description : str
        What was done, for ``metadata["velocity_filter"]``.
    """
    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if t.size < 2:
        return np.zeros_like(q), "single sample: velocity set to zero"
    # Relative time keeps the differences exact for large absolute stamps.
    dq = np.gradient(q, t - t[0], axis=0, edge_order=1)
    fs = 1.0 / float(np.median(np.diff(t)))
    desc = "central difference on actual time steps"
    if cutoff_hz >= 0.45 * fs:
        return dq, desc + f" (no low-pass: cutoff {cutoff_hz:g} Hz >= 0.45 x {fs:.4g} Hz)"
    from scipy.signal import butter, sosfiltfilt

    sos = butter(_ORDER, cutoff_hz, btype="low", fs=fs, output="sos")
    padlen = 3 * (2 * len(sos) + 1)
    if t.size <= padlen:
        return dq, desc + f" (no low-pass: only {t.size} samples)"
    dq = sosfiltfilt(sos, dq, axis=0)
    return np.ascontiguousarray(dq), (
        desc + f", then zero-phase 2nd-order Butterworth low-pass at {cutoff_hz:g} Hz "
        f"(designed for the median rate {fs:.4g} Hz)"
    )
