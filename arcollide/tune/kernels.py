"""Array kernels of the search: trailing-window minima, maxima over runs of samples, label-window maxima.

The quiet maximum of a candidate is a maximum over most of a log's samples,
taken for a thousand candidates; what makes it affordable is that the
samples a candidate may not count (label windows, a closed gate, start-up,
a drive at its limit) are few and clustered. The countable samples are
described once per mask as their runs (:func:`valid_runs`), and a maximum
over them is one ``np.maximum.reduceat`` over the signal at the run edges
(:func:`max_over`): a single pass over the samples, about as fast as a
plain maximum. (Precomputing maxima of fixed blocks of 64 samples per
signal cost 12x a plain maximum, and most signals serve one or two masks.)
Exact either way.

Signals are laid out with joints as rows (``(n, N)``) so every pass over a
joint's samples is contiguous.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter1d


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


@dataclass(frozen=True)
class Runs:
    """The valid samples of a mask as runs, for :func:`max_over`.

    Attributes
    ----------
    edges : ndarray of intp
        Start of each valid run, then the first sample after it, in order,
        without a last edge at the end of the samples (``np.maximum.reduceat``
        takes a segment to the end); the valid runs are the segments at even
        positions.
    """

    edges: np.ndarray

    @property
    def empty(self) -> bool:
        """No valid sample."""
        return self.edges.size == 0


def valid_runs(valid: np.ndarray) -> Runs:
    """The runs of True samples of ``valid`` (N,) bool."""
    edges = np.flatnonzero(np.diff(valid.view(np.int8), prepend=0, append=0))
    if edges.size and edges[-1] == valid.size:
        edges = edges[:-1]  # the last run reaches the end: reduceat's last segment does
    return Runs(edges.astype(np.intp, copy=False))


def masked_runs(valid: np.ndarray, mask: np.ndarray):
    """:func:`valid_runs` of ``valid & mask``; a list of them, one per joint, for a per-joint (N, n) mask."""
    if mask.ndim == 1:
        return valid_runs(valid & mask)
    return [valid_runs(valid & mask[:, j]) for j in range(mask.shape[1])]


def runs_max(x: np.ndarray, runs: Runs) -> np.ndarray:
    """Per row (joint) maximum of ``x`` (n, N) over the samples of ``runs``, float64; -inf when none."""
    if runs.empty:
        return np.full(x.shape[0], -np.inf)
    return np.maximum.reduceat(x, runs.edges, axis=1)[:, 0::2].max(axis=1).astype(np.float64)


def max_over(x: np.ndarray, runs) -> np.ndarray:
    """:func:`runs_max` over one :class:`Runs`, or per joint over a list of them (a per-joint gate)."""
    if isinstance(runs, list):
        return np.array([runs_max(x[j:j + 1], r)[0] for j, r in enumerate(runs)])
    return runs_max(x, runs)


@dataclass(frozen=True)
class LabelSpans:
    """Where each label's window lies in a log's label-window arrays (window samples in label order).

    Each label's samples are one block: its debounce lead-in, then its
    window proper (``in_window``). Made once per log
    (:attr:`arcollide.tune.statistics.LogStatistics.label_spans`), with what
    every candidate's scoring asks of it (:meth:`lead_ins_cover`,
    :meth:`max_in`) worked out here, not per call.

    Attributes
    ----------
    start, stop : ndarray of int, (L,)
        The window proper of each label, samples ``[start, stop)``
        (``start == stop`` for a label with no sample in the log).
    block_start : ndarray of int, (L,)
        First sample of the label's block (its lead-in).
    shortest_lead_in : float
        Fewest lead-in samples of a block with samples after the first
        (``inf`` when there is none: the first block has nothing before it).
    present : ndarray of intp
        The labels with samples.
    edges : ndarray of intp
        Their (start, stop) pairs in one row for ``np.maximum.reduceat``,
        without a last stop at the end of the arrays (its last segment runs
        there).
    """

    start: np.ndarray
    stop: np.ndarray
    block_start: np.ndarray
    shortest_lead_in: float
    present: np.ndarray
    edges: np.ndarray

    @classmethod
    def of(cls, label: np.ndarray, in_window: np.ndarray, n_labels: int) -> "LabelSpans":
        """The spans of a log's window arrays.

        Parameters
        ----------
        label : ndarray of int, (M,)
            Label of each window sample, sorted.
        in_window : ndarray of bool, (M,)
            Whether the sample lies in its label's window proper (the last
            samples of each block).
        n_labels : int
            Labels of the log, L.

        Returns
        -------
        LabelSpans
        """
        ids = np.arange(n_labels)
        block_start = np.searchsorted(label, ids, side="left").astype(np.int64)
        stop = np.searchsorted(label, ids, side="right").astype(np.int64)
        # the window proper is the block's last (in-window count) samples
        count = np.concatenate(([0], np.cumsum(in_window, dtype=np.int64)))
        start = stop - (count[stop] - count[block_start])
        present = np.flatnonzero(stop > start)
        later = present[block_start[present] > 0]
        leads = start[later] - block_start[later]
        edges = np.column_stack((start[present], stop[present])).ravel()
        if edges.size and edges[-1] >= label.size:
            edges = edges[:-1]
        return cls(start=start, stop=stop, block_start=block_start,
                   shortest_lead_in=float(leads.min()) if leads.size else np.inf, present=present, edges=edges)

    def lead_ins_cover(self, debounce: int) -> bool:
        """Whether every block after the first has a lead-in of at least ``debounce - 1`` samples.

        Then a run of ``debounce`` samples ending in a window proper never
        reaches into the block before it, and the runs need no reset at the
        blocks' edges (the first block has nothing before it).

        Parameters
        ----------
        debounce : int
            Run length, samples (>= 1).

        Returns
        -------
        bool
        """
        return self.shortest_lead_in >= debounce - 1

    def max_in(self, values: np.ndarray) -> np.ndarray:
        """Per label, the largest of ``values`` in its window proper, at least 0; 0 for a label with none.

        One ``np.maximum.reduceat`` at the (start, stop) pairs, every other
        result kept: the window samples proper are not gathered first (a
        copy of most of the arrays for every candidate).

        Parameters
        ----------
        values : ndarray, (M,) or (M, n)
            A value per window sample (signal unit).

        Returns
        -------
        ndarray, (L,) or (L, n)
        """
        out = np.zeros((self.start.size,) + values.shape[1:])
        if self.present.size:
            out[self.present] = np.maximum(np.maximum.reduceat(values, self.edges, axis=0)[0::2], 0.0)
        return out


def joint_mask(mask: np.ndarray) -> np.ndarray:
    """A gate mask as (M, n) or (M, 1): per joint, or one column for the whole arm."""
    return mask if mask.ndim == 2 else mask[:, None]
