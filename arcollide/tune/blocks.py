"""The search of one log in candidate blocks: cut the candidate list, merge the blocks' statistics.

:func:`arcollide.tune.statistics.log_statistics` of a log over the whole
candidate list is what the search needs; on a cluster a log's candidates
are split into blocks, each block's statistics computed where the log's
model terms are, and the blocks merged here into the one
:class:`~arcollide.tune.statistics.LogStatistics` the whole list gives:

* ``quiet_max`` is a list in candidate order: the blocks' lists, one after
  the other;
* the label-window arrays (``window_t``, ``window_label``, ``in_window``,
  the window signals, gates, rise factors and drive saturation) start each window ``d - 1`` samples
  early, d the largest debounce of the candidates asked for, so a block
  without the largest debounce has shorter lead-ins. Its arrays are placed
  at the end of each window of the longest block's, and the earlier
  lead-in samples filled with a signal of 0 (an open gate, no rise, no saturation). No
  candidate of that block looks back further than its own lead-in (a run
  of d samples ending in the window), so its detection, delays and label
  peaks are those of the unsplit run;
* blocks are cut where the signal setting (detector kind, gain, rate filter,
  standstill friction: :class:`~arcollide.tune.space.SignalSetting`) changes,
  so each signal is computed once, from the same criteria, as the unsplit run
  computes it. Blocks of two passes (the per-joint choice's variants after the
  drawn candidates) may share a setting: its values are the same, and the
  copy with the longest lead-ins is kept.

Every other field (quiet time, label bounds, duration, start-up end, time at
the drives' limits) is the log's and the same in every block.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from arcollide.tune.statistics import LogStatistics
from arcollide.tune.space import Candidate

MAX_BLOCKS_PER_LOG = 16
"""Most blocks a log's candidates are cut into: each block recomputes the
log's gate masks and rise factors (a few percent of a block's work at 1000
candidates in 16 blocks)."""


def candidate_blocks(candidates: Sequence[Candidate], blocks: int) -> list[tuple[int, int]]:
    """Cut the candidate list into about ``blocks`` contiguous ranges of similar size.

    Cuts fall only where the signal setting changes (each signal is computed
    in one block). Fewer ranges come back when there are fewer settings.

    Returns
    -------
    list of (start, stop)
        Index ranges covering ``range(len(candidates))`` in order.
    """
    n = len(candidates)
    if n == 0:
        return []
    cuts = [i for i in range(1, n) if candidates[i].signals != candidates[i - 1].signals]
    blocks = max(1, min(int(blocks), len(cuts) + 1))
    out, start = [], 0
    for b in range(1, blocks):
        target = round(b * n / blocks)
        # the first cut at or after the target that leaves the current block non-empty
        cut = next((c for c in cuts if c >= target and c > start), None)
        if cut is None:
            break
        out.append((start, cut))
        start = cut
    out.append((start, n))
    return out


def _placement(ref: LogStatistics, part: LogStatistics) -> np.ndarray:
    """Row of ``ref``'s window arrays for each row of ``part``'s (each window's last rows)."""
    if part.window_t.size == ref.window_t.size:
        return np.arange(ref.window_t.size)
    labels = np.arange(ref.n_labels)
    ref_end = np.searchsorted(ref.window_label, labels, side="right")
    part_end = np.searchsorted(part.window_label, labels, side="right")
    rows = ref_end[part.window_label] - (part_end[part.window_label] - np.arange(part.window_label.size))
    if not (np.array_equal(ref.window_label[rows], part.window_label)
            and np.array_equal(ref.window_t[rows], part.window_t)):
        raise ValueError(f"{ref.name}: candidate blocks disagree on the label-window samples")
    return rows


def _place(values: np.ndarray, rows: np.ndarray, size: int, fill) -> np.ndarray:
    if values.shape[0] == size:
        return values
    out = np.full((size,) + values.shape[1:], fill, dtype=values.dtype)
    out[rows] = values
    return out


def merge_statistics(parts: Sequence[tuple[int, LogStatistics]]) -> LogStatistics:
    """The statistics of a log over the whole candidate list, from its blocks' statistics.

    Parameters
    ----------
    parts : sequence of (int, LogStatistics)
        Per block, in candidate order: the index of its first candidate in
        the whole list, and :func:`~arcollide.tune.statistics.log_statistics`
        of the block.

    Returns
    -------
    LogStatistics
        What ``log_statistics`` over the whole list returns (same quiet
        maxima, same window samples up to lead-in samples no candidate
        reads).
    """
    parts = sorted(parts, key=lambda part: part[0])
    if len(parts) == 1 and parts[0][0] == 0:
        return parts[0][1]
    ref = max((p for _, p in parts), key=lambda p: p.window_t.size)
    size = ref.window_t.size
    quiet_max: list = []
    signals: dict = {}
    lead_of: dict = {}
    gates: dict = {}
    rise: dict = {}
    noise: dict = {}
    for offset, part in parts:
        rows = _placement(ref, part)
        if offset != len(quiet_max):
            raise ValueError(f"{ref.name}: candidate blocks do not follow each other (block at {offset} "
                             f"after {len(quiet_max)} candidates)")
        quiet_max += part.quiet_max
        # a signal key in two blocks (the per-joint choice's variants share settings with the drawn
        # candidates): the same values, kept from the block with the longest lead-ins (the largest
        # debounce reads furthest back)
        for key, per_crit in part.window_signals.items():
            if key not in signals or part.window_t.size > lead_of[key]:
                signals[key] = {c: _place(v, rows, size, 0.0) for c, v in per_crit.items()}
                lead_of[key] = part.window_t.size
        for key, mask in part.window_gates.items():
            if key not in gates or part is ref:
                gates[key] = _place(mask, rows, size, False)
        for c, factor in part.window_rise.items():
            if c not in rise or part is ref:
                rise[c] = _place(factor, rows, size, 1.0)
        # quiet-time sums over the whole log, whichever block measured them
        noise.update(part.residual_noise)
    return LogStatistics(
        name=ref.name, quiet_max=quiet_max, quiet_s=ref.quiet_s, n_labels=ref.n_labels, starts=ref.starts,
        ends=ref.ends, window_signals=signals, window_gates=gates, window_rise=rise, window_label=ref.window_label,
        in_window=ref.in_window, window_t=ref.window_t, duration_s=ref.duration_s, settle_until=ref.settle_until,
        window_saturated=ref.window_saturated, saturated_s=ref.saturated_s,
        saturation_episodes=ref.saturation_episodes, residual_noise=noise, velocity=ref.velocity,
    )


def select_statistics(stats: LogStatistics, indices: Sequence[int], candidates: Sequence[Candidate]) -> LogStatistics:
    """A log's statistics over some of its candidates: those at ``indices`` (ascending), which are ``candidates``.

    The window signals of settings none of them uses are let go; the label
    peaks memo (keyed by candidate position) starts empty.
    """
    used = {c.signals for c in candidates}
    return replace(stats, quiet_max=[stats.quiet_max[i] for i in indices],
                   window_signals={k: v for k, v in stats.window_signals.items() if k in used}, label_peaks={})
