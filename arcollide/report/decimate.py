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

DEFAULT_BUCKETS = 1500
"""Buckets per axis: at least one per pixel column of the widest report axis
(about 1300 px at 100 dpi), two to three per column of a three-column page."""


def bucket_edges(n_samples: int, n_buckets: int) -> np.ndarray:
    """Sample-index edges of about ``n_buckets`` equal buckets over ``n_samples``.

    Every bucket holds ``L = ceil(n_samples / n_buckets)`` consecutive
    samples except the last, which holds the rest (at least one).

    Returns
    -------
    ndarray of int, shape (B + 1,)
        ``edges[k]:edges[k+1]`` is bucket k; ``B = ceil(n_samples / L) <= n_buckets``.
    """
    n_samples = int(n_samples)
    length = max(1, -(-n_samples // max(1, int(n_buckets))))
    return np.append(np.arange(0, n_samples, length), n_samples).astype(np.int64)


def minmax_decimate(t: np.ndarray, y: np.ndarray, n_buckets: int = DEFAULT_BUCKETS) -> tuple[np.ndarray, np.ndarray]:
    """Per-bucket minimum and maximum of a signal, in time order.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s (increasing).
    y : ndarray, shape (N,) or (N, k)
        Signal(s), any unit; columns are decimated independently but share
        the bucket layout (:func:`bucket_edges`), so the output times are per
        column.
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
    The minimum and maximum of every bucket, hence of the whole signal, are
    in the output: no peak narrower than a pixel column is lost. Cost: O(N),
    one ``argmin`` and one ``argmax`` pass over a (B, L, k) view.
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
    length = int(edges[1] - edges[0])
    b = edges.size - 1
    k = y2.shape[1]
    pad = b * length - n
    nan = np.isnan(y2)
    # +inf / -inf stand for NaN and for the padding of the last bucket, so
    # argmin / argmax never pick them unless a whole bucket is NaN
    low = np.where(nan, np.inf, y2)
    if pad:
        low = np.concatenate([low, np.full((pad, k), np.inf)])
    i_min = np.argmin(low.reshape(b, length, k), axis=1)
    empty = ~np.isfinite(np.take_along_axis(low.reshape(b, length, k), i_min[:, None, :], axis=1)[:, 0, :])
    del low
    high = np.where(nan, -np.inf, y2)
    if pad:
        high = np.concatenate([high, np.full((pad, k), -np.inf)])
    i_max = np.argmax(high.reshape(b, length, k), axis=1)
    del high
    base = (np.arange(b) * length)[:, None]
    i_min = np.minimum(base + i_min, n - 1)
    i_max = np.minimum(base + i_max, n - 1)
    first = np.minimum(i_min, i_max)
    second = np.maximum(i_min, i_max)
    pair = np.stack((first, second), axis=1).reshape(2 * b, k)
    out_t = t[pair]
    out_y = np.take_along_axis(y2, pair, axis=0)
    out_y[np.repeat(empty, 2, axis=0)] = np.nan
    return (out_t[:, 0], out_y[:, 0]) if one else (out_t, out_y)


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
        ts = ts[new]
        te = np.maximum.reduceat(te, np.flatnonzero(new))
    return [(float(a), float(b)) for a, b in zip(ts, te)]
