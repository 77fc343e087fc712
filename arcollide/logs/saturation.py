"""Which samples of a log have a drive at its torque limit.

A drive at its limit does not give the torque its controller asks for: the
arm stops tracking, and the measured torque says how hard the drive pushes,
not whether something pushes back. ``arcollide info`` counts these samples
per joint; the detectors (:mod:`arcollide.detect.saturation`) suppress their
criteria there.
"""

from __future__ import annotations

import numpy as np

from arcollide._defaults import SATURATION_MARGIN as DEFAULT_MARGIN  # why 2 %: there

_ROWS = 1 << 14
"""Rows per block of :func:`at_limit` (6 joints: 768 kB of float64, in cache)."""


def has_limits(tau_max: np.ndarray | None) -> bool:
    """Whether some joint has an effort limit (finite, positive, N m)."""
    if tau_max is None:
        return False
    lim = np.asarray(tau_max, dtype=np.float64)
    return bool(np.any(np.isfinite(lim) & (lim > 0)))


def at_limit(tau: np.ndarray, tau_max: np.ndarray, margin: float = DEFAULT_MARGIN) -> np.ndarray:
    """Samples where a joint's torque is at its limit: ``|tau| >= (1 - margin) tau_max``.

    Parameters
    ----------
    tau : ndarray, shape (N, n)
        Measured joint torque, N m.
    tau_max : ndarray, shape (n,)
        Effort limit per joint, N m; ``inf`` (or not positive) = no limit, never at it.
    margin : float
        Fraction of the limit below it that still counts, in [0, 1).

    Returns
    -------
    ndarray of bool, shape (N, n)
    """
    lim = np.asarray(tau_max, dtype=np.float64)
    level = np.where(np.isfinite(lim) & (lim > 0), (1.0 - float(margin)) * lim, np.inf)
    tau = np.asarray(tau)
    if tau.ndim == 1:
        return np.abs(tau.astype(np.float64, copy=False)) >= level
    # in row blocks: |tau| of an hour at once is a 170 MB temporary, its first touch
    # most of the cost (0.16 s against 0.03 s on (3.6 million, 6))
    out = np.empty(tau.shape, dtype=bool)
    buf = np.empty((min(_ROWS, tau.shape[0]), tau.shape[1]))
    for s in range(0, tau.shape[0], _ROWS):
        part = buf[: min(_ROWS, tau.shape[0] - s)]
        np.abs(tau[s : s + _ROWS], out=part)
        np.greater_equal(part, level, out=out[s : s + _ROWS])
    return out


def mask_time(t: np.ndarray, mask: np.ndarray) -> float:
    """Time a mask covers, s: its share of the samples times the log's duration.

    The same rule as the gate's closed time (:attr:`arcollide.detect.metrics.LogMetrics.gated_s`),
    so a log's figures add up; for a (N, n) mask, the share is averaged over joints.
    """
    t = np.asarray(t, dtype=np.float64)
    if t.size < 2 or np.size(mask) == 0:
        return 0.0
    return float(np.mean(mask)) * float(t[-1] - t[0])


def episodes(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First and last (inclusive) sample index of each run of ``True`` in a (N,) mask."""
    m = np.asarray(mask, dtype=bool).reshape(-1)
    if m.size == 0:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    # where the value changes, by one comparison of neighbours: the difference of the padded
    # mask as int8 was 6 passes over it (0.23 s of an hour's detect)
    change = np.flatnonzero(m[1:] != m[:-1]) + 1
    rises = m[change]
    starts, ends = change[rises], change[~rises] - 1
    if m[0]:
        starts = np.concatenate(([0], starts))
    if m[-1]:
        ends = np.concatenate((ends, [m.size - 1]))
    return starts, ends
