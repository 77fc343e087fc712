"""Array kernels of the search: trailing-window minima, block maxima, segment maxima.

The quiet maximum of a candidate is a maximum over most of a log's samples,
taken for a thousand candidates; what makes it affordable is that the
samples a candidate may not count (label windows, a closed gate, start-up,
a drive at its limit) are few and clustered. Samples are grouped in blocks
of :data:`BLOCK` rows: the maximum of a block that is entirely countable is
precomputed once per signal, and only the blocks cut by an edge are looked
at row by row. Exact either way.

Signals are laid out with joints as rows (``(n, N)``) so every pass over a
joint's samples is contiguous.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d

BLOCK = 64
"""Rows per block of the quiet-maximum shortcut: small enough that a gate or label
edge spoils few rows, large enough that the block maxima are a small array."""


def trailing_any(mask: np.ndarray, d: int) -> np.ndarray:
    """Whether any of the trailing ``d`` samples ``[k - d + 1, k]`` is True, along axis 0 (bool)."""
    if d <= 1:
        return mask
    # origin (d - 1) // 2 puts the window [k - d + 1, k]; 'nearest' repeats sample 0, which the window holds anyway
    return maximum_filter1d(mask.view(np.uint8), d, axis=0, origin=(d - 1) // 2, mode="nearest").view(bool)


def trailing_min_rows(x: np.ndarray, d: int, overwrite: bool = False) -> np.ndarray:
    """Minimum over the trailing ``d`` samples ``[k - d + 1, k]`` along axis 1 (joints as rows);
    the first samples take the minimum of what exists. ``overwrite``: into ``x`` itself (a
    caller's own scratch array), else into a copy.

    By doubling: after the pass with shift ``s`` each sample holds the
    minimum of its trailing ``2 s``; a last pass with shift ``d - s`` joins
    two windows of ``s`` into one of ``d``. For the debounce lengths searched
    (a few samples) that is two or three elementwise minima, 5x faster than
    ``scipy.ndimage.minimum_filter1d`` on a log's (6, N) float32 signal
    (its per-sample window loop is the cost at small ``d``); the tests check
    it against a plain loop.
    """
    if d <= 1:
        return x
    out = x if overwrite else x.copy()
    span = 1
    while 2 * span <= d:
        # numpy buffers the overlapping operands, so each sample sees the previous pass's values
        np.minimum(out[:, span:], out[:, :-span], out=out[:, span:])
        span *= 2
    if span < d:
        rest = d - span
        np.minimum(out[:, rest:], out[:, :-rest], out=out[:, rest:])
    return out


def block_max_rows(x: np.ndarray) -> np.ndarray:
    """Maximum of each block of :data:`BLOCK` samples along axis 1, shape (n, ceil(N / BLOCK))."""
    n, m = x.shape
    nb = -(-m // BLOCK)
    full = m // BLOCK
    out = np.empty((n, nb), dtype=x.dtype)
    out[:, :full] = x[:, : full * BLOCK].reshape(n, full, BLOCK).max(axis=2)
    if nb > full:
        out[:, full] = x[:, full * BLOCK:].max(axis=1)
    return out


def block_split(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Blocks that are entirely valid, and the valid rows of the partly valid blocks.

    Parameters
    ----------
    valid : ndarray of bool, shape (N,)

    Returns
    -------
    full_blocks : ndarray of int
        Indices of the blocks whose every sample is valid.
    rows : ndarray of int
        The valid samples of the other blocks.
    """
    nb = -(-valid.size // BLOCK)
    v = np.zeros(nb * BLOCK, dtype=bool)
    v[: valid.size] = valid
    v = v.reshape(nb, BLOCK)
    full = v.all(axis=1)
    part = np.flatnonzero(v.any(axis=1) & ~full)
    rows = (part[:, None] * BLOCK + np.arange(BLOCK)).ravel()
    rows = rows[v.ravel()[rows]]
    return np.flatnonzero(full), rows


def masked_split(valid: np.ndarray, mask: np.ndarray):
    """:func:`block_split` of ``valid & mask``; a list of them, one per joint, for a per-joint (N, n) mask."""
    if mask.ndim == 1:
        return block_split(valid & mask)
    return [block_split(valid & mask[:, j]) for j in range(mask.shape[1])]


def split_max(x: np.ndarray, block_max: np.ndarray, full: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Per row (joint) maximum of ``x`` over the valid samples of a :func:`block_split`; -inf when none."""
    parts = []
    if full.size:
        parts.append(block_max[:, full].max(axis=1))
    if rows.size:
        parts.append(x[:, rows].max(axis=1))
    return np.max(parts, axis=0).astype(np.float64) if parts else np.full(x.shape[0], -np.inf)


def max_over(x: np.ndarray, block_max: np.ndarray, split) -> np.ndarray:
    """:func:`split_max` over a :func:`block_split`, or per joint over a list of them (a per-joint gate)."""
    if isinstance(split, list):
        return np.array([split_max(x[j:j + 1], block_max[j:j + 1], *sp)[0] for j, sp in enumerate(split)])
    return split_max(x, block_max, *split)


def segment_max(values: np.ndarray, segment: np.ndarray, n_segments: int) -> np.ndarray:
    """Maximum of ``values`` per segment (``segment`` sorted, as the label windows are); 0 for an empty one.

    ``np.maximum.reduceat`` over the segment starts: ``np.maximum.at`` does the
    same an order of magnitude slower.
    """
    out = np.zeros((n_segments,) + values.shape[1:])
    if values.shape[0] == 0:
        return out
    starts = np.searchsorted(segment, np.arange(n_segments), side="left")
    present = np.flatnonzero(starts < np.searchsorted(segment, np.arange(n_segments), side="right"))
    if present.size:
        out[present] = np.maximum(np.maximum.reduceat(values, starts[present], axis=0), 0.0)
    return out


def joint_mask(mask: np.ndarray) -> np.ndarray:
    """A gate mask as (M, n) or (M, 1): per joint, or one column for the whole arm."""
    return mask if mask.ndim == 2 else mask[:, None]
