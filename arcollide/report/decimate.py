"""Min/max decimation: draw long signals with a few thousand points and lose no peak.

A 1-hour log at 1 kHz has 3.6 million samples per joint; a figure is about a
thousand pixels wide. Plotting every sample is slow and changes nothing on
screen except hiding that a renderer may skip points. Instead, the time axis
is cut into buckets (about one per pixel column) and each bucket contributes
its minimum and its maximum, in the order they occur, so the drawn envelope
touches every peak and every trough of the original signal.
"""

from __future__ import annotations

import numpy as np

DEFAULT_BUCKETS = 2000
"""Buckets per axis: about two per pixel column of a 1000-pixel-wide axis."""


def bucket_edges(n_samples: int, n_buckets: int) -> np.ndarray:
    """Sample-index edges of ``n_buckets`` near-equal buckets over ``n_samples``.

    Returns
    -------
    ndarray of int, shape (B + 1,)
        ``edges[k]:edges[k+1]`` is bucket k; B = min(n_buckets, n_samples),
        every bucket holds at least one sample.
    """
    n_buckets = max(1, min(int(n_buckets), int(n_samples)))
    return np.linspace(0, n_samples, n_buckets + 1).round().astype(np.int64)


def minmax_decimate(t: np.ndarray, y: np.ndarray, n_buckets: int = DEFAULT_BUCKETS) -> tuple[np.ndarray, np.ndarray]:
    """Per-bucket minimum and maximum of a signal, in time order.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s (increasing).
    y : ndarray, shape (N,) or (N, k)
        Signal(s), any unit; columns are decimated independently but share
        the bucket layout, so the output times are per column.
    n_buckets : int
        Number of buckets; a signal with no more than ``2 * n_buckets``
        samples is returned unchanged.

    Returns
    -------
    t_out : ndarray, shape (M,) or (M, k)
        Times of the kept samples, s (each is a real sample time).
    y_out : ndarray, same shape as ``t_out``
        Kept values: for each bucket its min and its max sample, the earlier
        one first (NaNs are ignored; an all-NaN bucket keeps NaN so lines
        break there).

    Notes
    -----
    Every local extreme of ``y`` that is a bucket extreme is kept; in
    particular the global maximum and minimum of every bucket, hence of the
    whole signal, are in the output. Cost: O(N) with ``np.fmin.reduceat``.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    one = y.ndim == 1
    y2 = y[:, None] if one else y
    n = t.size
    if y2.shape[0] != n:
        raise ValueError(f"t has {n} samples, y has {y2.shape[0]}")
    if n <= 2 * n_buckets:
        tt = np.broadcast_to(t[:, None], y2.shape).copy()
        return (tt[:, 0], y2[:, 0].copy()) if one else (tt, y2.copy())
    edges = bucket_edges(n, n_buckets)
    starts = edges[:-1]
    lengths = np.diff(edges)
    # positions of the min and max inside each bucket, via argmin over a
    # padded (B, L) view would need copies; instead find values with
    # reduceat, then the first index reaching them with a masked search.
    nan_safe = np.where(np.isnan(y2), np.inf, y2)
    mins = np.minimum.reduceat(nan_safe, starts, axis=0)
    nan_safe = np.where(np.isnan(y2), -np.inf, y2)
    maxs = np.maximum.reduceat(nan_safe, starts, axis=0)
    bucket_of = np.repeat(np.arange(starts.size), lengths)
    idx = np.arange(n)
    out_t = np.empty((2 * starts.size, y2.shape[1]))
    out_y = np.empty_like(out_t)
    for c in range(y2.shape[1]):
        col = y2[:, c]
        i_min = _first_index(col == mins[bucket_of, c], bucket_of, starts, idx)
        i_max = _first_index(col == maxs[bucket_of, c], bucket_of, starts, idx)
        empty = ~np.isfinite(mins[:, c])  # all-NaN bucket
        i_min = np.where(empty, starts, i_min)
        i_max = np.where(empty, starts, i_max)
        first = np.minimum(i_min, i_max)
        second = np.maximum(i_min, i_max)
        pair = np.column_stack((first, second)).reshape(-1)
        out_t[:, c] = t[pair]
        vals = col[pair]
        vals[np.repeat(empty, 2)] = np.nan
        out_y[:, c] = vals
    return (out_t[:, 0], out_y[:, 0]) if one else (out_t, out_y)


def _first_index(hit: np.ndarray, bucket_of: np.ndarray, starts: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Index of the first True of ``hit`` inside each bucket (the bucket start if none)."""
    out = starts.copy()
    where = np.flatnonzero(hit)
    if where.size:
        b = bucket_of[where]
        # first hit per bucket: where the bucket number changes along the hits
        first = np.concatenate(([True], b[1:] != b[:-1]))
        out[b[first]] = idx[where[first]]
    return out


def mask_spans(t: np.ndarray, mask: np.ndarray, min_gap_s: float = 0.0) -> list[tuple[float, float]]:
    """Spans ``(t_start, t_end)`` in s where a boolean mask is True, for shading.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    mask : ndarray of bool, shape (N,)
        True where the span should be shaded.
    min_gap_s : float
        Spans separated by less than this (s) are merged: on a 1-hour axis a
        gap shorter than a pixel column cannot be seen, and merging keeps the
        number of drawn patches bounded without hiding any True sample.

    Returns
    -------
    list of (float, float)
        Start and end times, s; every True sample lies inside one span.
    """
    m = np.asarray(mask, dtype=np.int8).reshape(-1)
    if m.size == 0:
        return []
    d = np.diff(m, prepend=0, append=0)
    s = np.flatnonzero(d == 1)
    e = np.flatnonzero(d == -1) - 1
    if s.size == 0:
        return []
    t = np.asarray(t, dtype=np.float64)
    ts, te = t[s], t[e]
    if min_gap_s > 0 and ts.size > 1:
        new = np.concatenate(([True], ts[1:] - te[:-1] >= min_gap_s))
        group = np.cumsum(new) - 1
        ts = ts[new]
        te = np.maximum.reduceat(te, np.flatnonzero(new))
        del group
    return [(float(a), float(b)) for a, b in zip(ts, te)]
