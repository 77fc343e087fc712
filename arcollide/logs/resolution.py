"""What a log shows of its sensors' resolution."""

from __future__ import annotations

import numpy as np

QUANTUM_PERCENTILE = 0.1
"""Percentile of the nonzero position steps taken for the encoder count, %."""
QUANTUM_MULTIPLES = 0.9
"""Share of the nonzero steps that must be whole multiples of that value (within 0.1) for it to be a count."""
_CHUNK = 1 << 16


def _lower_percentile(x: np.ndarray, percent: float) -> float:
    """``np.percentile(x, percent, method="lower")`` of a 1-d array without NaN, by one partition.

    The same index rule as numpy's (``floor(percent / 100 * (n - 1))``);
    numpy's own path checks for NaN and sorts out its methods around the
    same partition, 7x slower on the 600 000 steps of a 10-minute log
    (4.9 against 0.7 ms a joint).
    """
    k = int(np.floor(percent / 100.0 * (x.size - 1)))
    return float(np.partition(x, k)[k])


def position_resolution(q: np.ndarray) -> np.ndarray:
    """Encoder step per joint in rad, as seen in the log; 0 where the log shows none.

    At standstill and creep a quantized position moves by single counts (1-20
    % of the nonzero steps on the simulated arm's logs), so the count is
    taken as the 0.1th percentile of the nonzero sample-to-sample changes,
    and kept only if 90 % of all changes are whole multiples of it. A log
    that only ever moves fast has no single-count steps: its smallest steps
    are many counts, the other steps are no whole multiples of those, and 0
    is returned rather than a multiple of the count (a play that wide would
    swallow real motion). Unquantized (noisy) positions give 0 the same way.
    Changes below 1e-12 rad (float rounding) are not steps.

    Parameters
    ----------
    q : ndarray, shape (N, n) or (N,)
        Joint position in rad.

    Returns
    -------
    ndarray, shape (n,)
        rad; 0 for a joint that never moves, a log of fewer than 2 samples, or
        steps that are no whole multiples of the smallest.
    """
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 1:
        q = q[:, None]
    out = np.zeros(q.shape[1])
    if q.shape[0] < 2:
        return out
    for j in range(q.shape[1]):
        # a joint at a time, and the multiples counted in row chunks: an
        # hour of six joints at once made (N, 6) temporaries of 170 MB
        steps = np.abs(np.diff(q[:, j]))
        moved = steps[steps > 1e-12]
        if not moved.size:
            continue
        quantum = _lower_percentile(moved, QUANTUM_PERCENTILE)
        whole = 0
        for s in range(0, moved.size, _CHUNK):
            ratio = moved[s : s + _CHUNK] / quantum
            whole += int(np.count_nonzero(np.abs(ratio - np.round(ratio)) <= 0.1))
        if whole / moved.size >= QUANTUM_MULTIPLES:
            out[j] = quantum
    return out


def velocity_resolution(dq: np.ndarray, max_samples: int = 200_000) -> np.ndarray:
    """Velocity resolution per joint in rad/s: quantization step or noise level.

    Parameters
    ----------
    dq : ndarray, shape (N, n)
        Measured joint velocity in rad/s.
    max_samples : int
        Only the first samples are looked at (enough for both estimates).

    Returns
    -------
    ndarray, shape (n,)
        The larger of (a) the smallest positive step between distinct
        velocity values (the encoder/velocity quantum) and (b) the noise
        standard deviation from second differences,
        ``1.4826 * median(|d2 dq|) / sqrt(6)`` (white noise: var(d2) = 6 sigma^2;
        smooth motion contributes little at kHz rates). rad/s.
    """
    x = np.asarray(dq[:max_samples], dtype=np.float64)
    out = np.zeros(x.shape[1])
    for j in range(x.shape[1]):
        col = x[:, j]
        values = np.unique(col)
        steps = np.diff(values)
        steps = steps[steps > 0]
        quantum = float(steps.min()) if steps.size else 0.0
        noise = 0.0
        if col.size > 2:
            noise = 1.4826 * float(np.median(np.abs(np.diff(col, n=2)))) / np.sqrt(6.0)
        out[j] = max(quantum, noise)
    return out
