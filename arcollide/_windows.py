"""Running maxima and minima over windows of samples, in numpy alone.

Why hand-written: ``scipy.ndimage.maximum_filter1d`` and ``minimum_filter1d``
do this in C, but importing ``scipy.ndimage`` takes 0.15-0.35 s, more than
the filters themselves on a ten-minute log, and ``detect``, ``info`` and
``report`` would pay it on every run (a CI job over many short logs pays it
per log). Here the van Herk / Gil-Werman scheme: in blocks of ``size``
samples, a window of ``size`` samples is the suffix of one block and the
prefix of the next, so two running extrema per block (one
``ufunc.accumulate`` forwards, one backwards) give every window with one
more comparison. Maxima and minima are exact selections, so the results
equal scipy's to the bit; ``tests/test_windows.py`` checks them against
scipy on random arrays, windows and edges.

Edges: a window that reaches past the log is shortened to the samples
inside it (the same as scipy's ``mode="nearest"``, which repeats the edge
sample, because the edge sample is in every such window). For finite
values (a JointLog holds no other): a NaN spreads to every window that
holds it here, while scipy's result depends on where it falls.
"""

from __future__ import annotations

import numpy as np


def _extreme(column: np.ndarray, size: int, op: np.ufunc, trailing: bool) -> np.ndarray:
    """``op`` over every window of ``size`` (1 < size <= N) samples of one column (N,), windows shortened at an edge."""
    n = column.shape[0]
    blocks = -(-(n + size - 1) // size)
    padded = np.empty(blocks * size, dtype=column.dtype)
    # a trailing window [k - size + 1, k] is the window ahead [k, k + size - 1] of the column after size - 1
    # copies of its first value; an edge value repeated adds nothing to the windows it enters
    lead = size - 1 if trailing else 0
    padded[:lead] = column[0]
    padded[lead:lead + n] = column
    padded[lead + n:] = column[-1]
    rows = padded.reshape(blocks, size)
    prefix = op.accumulate(rows, axis=1).ravel()
    suffix = np.empty_like(rows)
    op.accumulate(rows[:, ::-1], axis=1, out=suffix[:, ::-1])  # each block's suffixes, in sample order
    # window [k, k + size - 1]: the suffix of k's block from k, the prefix of the next block up to k + size - 1
    return op(suffix.ravel()[:n], prefix[size - 1:size - 1 + n])


def _columns(x: np.ndarray, size: int, op: np.ufunc, trailing: bool) -> np.ndarray:
    x = np.asarray(x)
    if x.ndim not in (1, 2):
        raise ValueError(f"expected a 1-d or 2-d array, got shape {x.shape}")
    size = int(size)
    if size < 1:
        raise ValueError(f"window of {size} samples; it must be at least 1")
    size = min(size, x.shape[0])  # a longer window, shortened, is the whole log before (after) each sample
    if size <= 1:
        return x.copy()
    if x.ndim == 1:
        return _extreme(x, size, op, trailing)
    out = np.empty_like(x)
    # a column at a time: temporaries of one column (an hour's six at once were 170 MB each)
    for j in range(x.shape[1]):
        out[:, j] = _extreme(x[:, j], size, op, trailing)
    return out


def trailing_max(x: np.ndarray, size: int) -> np.ndarray:
    """Maximum over the trailing window ``x[k - size + 1 : k + 1]`` at every k, along axis 0.

    Parameters
    ----------
    x : ndarray, shape (N,) or (N, n)
    size : int
        Window length in samples, >= 1; shortened at the start of ``x``.

    Returns
    -------
    ndarray, the shape and dtype of ``x``
        Equal to ``scipy.ndimage.maximum_filter1d(x, size, axis=0,
        origin=(size - 1) // 2, mode="nearest")``.
    """
    return _columns(x, size, np.maximum, trailing=True)


def trailing_min(x: np.ndarray, size: int) -> np.ndarray:
    """Minimum over the trailing window ``x[k - size + 1 : k + 1]`` at every k, along axis 0.

    Parameters and result as :func:`trailing_max` (``minimum_filter1d``).
    """
    return _columns(x, size, np.minimum, trailing=True)


def ahead_min(x: np.ndarray, size: int) -> np.ndarray:
    """Minimum over the window ahead, ``x[k : k + size]``, at every k, along axis 0.

    Parameters
    ----------
    x : ndarray, shape (N,) or (N, n)
    size : int
        Window length in samples, >= 1; shortened at the end of ``x``.

    Returns
    -------
    ndarray, the shape and dtype of ``x``
    """
    return _columns(x, size, np.minimum, trailing=False)
