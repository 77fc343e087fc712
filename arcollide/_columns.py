"""Reductions over the joint axis of (rows, n) chunks, column by column.

numpy reduces a short last axis (n = 6 joints) with one inner-loop call per
row, which is several times slower than n whole-column operations on a
chunk; these helpers do the latter. Measured on a (60 000, 6) float64 array
with numpy 2.4: ``x.max(axis=1)`` 3.0 ms, :func:`max_columns` 0.24 ms.
Shared by detect (alarm masks, gates) and tune (window scoring, label
peaks), which reduce over the joints on every candidate.
"""

from __future__ import annotations

import numpy as np


def any_columns(x: np.ndarray) -> np.ndarray:
    """``x.any(axis=1)`` for a (rows, n) bool array, as (rows,)."""
    out = x[:, 0].copy()
    for j in range(1, x.shape[1]):
        out |= x[:, j]
    return out


def max_columns(x: np.ndarray) -> np.ndarray:
    """``x.max(axis=1)`` for a (rows, n) array, as (rows,)."""
    out = x[:, 0].copy()
    for j in range(1, x.shape[1]):
        np.maximum(out, x[:, j], out=out)
    return out


def abs_max_columns(x: np.ndarray, rows: int = 1 << 14) -> np.ndarray:
    """``np.abs(x).max(axis=1)`` for a (N, n) array, as (N,), in blocks of ``rows`` (no (N, n) temporary)."""
    out = np.empty(x.shape[0])
    for s in range(0, x.shape[0], rows):
        part = out[s : s + rows]
        np.abs(x[s : s + rows, 0], out=part)
        for j in range(1, x.shape[1]):
            np.maximum(part, np.abs(x[s : s + rows, j]), out=part)
    return out


def row_block(values: np.ndarray, rows: int) -> np.ndarray:
    """A (rows, n) copy of a per-joint (n,) vector, for same-shape operations."""
    return np.broadcast_to(np.asarray(values, dtype=np.float64), (rows, np.size(values))).copy()
