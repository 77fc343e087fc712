"""The rate filter chosen per joint: for each joint, the filter that detects the most training collisions.

The velocity noise a real arm's drives report reaches the rate residual as
momentum noise, ``p = M(q) q'``, so the heavy joints need a longer rate
filter than the light ones, and one T for every joint is a compromise
between them. Thresholds and quiet maxima are per joint already
(:mod:`arcollide.tune.statistics`), so once the statistics of every filter
of a candidate are known the choice costs no filter run:

* candidates that differ only in their rate filter (same estimate, gain,
  friction, gate, debounce, rise and margin; the search draws them together,
  :func:`arcollide.tune.space.enumerate_candidates`) form a group;
* with each filter's own thresholds (margin x quiet maximum, so no training
  false alarm on any joint), each joint counts the training collisions its
  rate criterion detects on its own (a debounce run in the label's window
  over its threshold) and the delay of each;
* each joint takes the filter that detects the most, ties broken by the
  shorter median delay, then by the shorter filter;
* the composite candidate (``rate_filter_s`` a tuple, one T per joint)
  gets its statistics assembled joint by joint from the chosen filters
  (quiet maxima, a soft gate's closed maxima, label-window samples) and is
  scored and ranked like every other candidate.

Its leave-one-log-out figures keep the choice made on all training logs (the
choice is not repeated per fold, as a soft gate's factor is not).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from arcollide.tune.detector import closed_factor
from arcollide.tune.levels import CriterionLevels
from arcollide.tune.space import Candidate
from arcollide.tune.statistics import LogStatistics
from arcollide.tune.thresholds import candidate_thresholds, window_runs


def joint_detections(stats: LogStatistics, cand: Candidate, thresholds: CriterionLevels,
                     crit: str = "rate") -> np.ndarray:
    """Per label and joint, when the joint's ``crit`` criterion alone first fires in the label's window.

    Parameters
    ----------
    stats : LogStatistics
        One log's statistics, holding the candidate's label-window samples.
    cand : Candidate
    thresholds : CriterionLevels
        The candidate's thresholds (a soft gate's closed ones give its factor).
    crit : str
        Criterion.

    Returns
    -------
    ndarray, shape (L, n)
        Delay from the label's start to the first window sample at which a
        debounce run of that joint is over its threshold, s; NaN where it
        never is.
    """
    thr = np.asarray(thresholds.open[crit], dtype=np.float64)
    L = stats.n_labels
    run = window_runs(stats, cand, crit, closed_factor(cand, thresholds))
    if run is None or L == 0:
        return np.full((L, thr.size), np.nan)
    m = run.shape[0]
    fires = (run > thr[None, :]) & stats.in_window[:, None]
    first = np.where(fires, np.arange(m)[:, None], m)
    label = stats.window_label
    starts = np.searchsorted(label, np.arange(L), side="left")
    present = starts < np.searchsorted(label, np.arange(L), side="right")
    out = np.full((L, thr.size), np.nan)
    if present.any():
        idx = np.minimum.reduceat(first, starts[present], axis=0)
        hit = idx < m
        t = np.where(hit, stats.window_t[np.minimum(idx, m - 1)], np.nan)
        out[present] = t - stats.starts[present][:, None]
    return out


def choose_filters(stats: Sequence[LogStatistics], members: Sequence[tuple[int, Candidate]]
                   ) -> tuple[np.ndarray, list[dict]] | None:
    """Each joint's filter among candidates that differ only in T (module docstring).

    Parameters
    ----------
    stats : sequence of LogStatistics
        The training logs' statistics.
    members : sequence of (index, Candidate)
        The candidates (their positions in the search), one rate filter each.

    Returns
    -------
    choice : ndarray of int, shape (n,)
        Per joint, the position in ``members`` of its filter.
    per_filter : list of dict
        Per member: ``detected`` (n,) training collisions each joint detects
        alone and ``delay_s`` (n,) their median delay (inf where none).
    None when no member has thresholds (no quiet time).
    """
    rows = []
    for k, cand in members:
        thr = candidate_thresholds(stats, k, cand, prune=False)
        if thr is None:
            rows.append(None)
            continue
        delays = [joint_detections(s, cand, thr) for s in stats if s.n_labels]
        d = np.concatenate(delays) if delays else np.zeros((0, len(thr.open["rate"])))
        hit = np.isfinite(d)
        with np.errstate(all="ignore"):
            med = np.array([np.median(d[hit[:, j], j]) if hit[:, j].any() else np.inf for j in range(d.shape[1])])
        rows.append({"detected": hit.sum(axis=0), "delay_s": med})
    live = [i for i, r in enumerate(rows) if r is not None]
    if not live:
        return None
    n = rows[live[0]]["detected"].size
    choice = np.empty(n, dtype=int)
    for j in range(n):
        choice[j] = min(live, key=lambda i: (-int(rows[i]["detected"][j]), float(rows[i]["delay_s"][j]),
                                             float(members[i][1].rate_filter_s)))
    return choice, rows


def _assembled(levels: Sequence[CriterionLevels], choice: np.ndarray) -> CriterionLevels:
    """Quiet maxima joint by joint from the chosen members (the residual is the same in all)."""
    first = levels[choice[0]]
    cols = np.arange(choice.size)
    open_ = {c: (np.stack([lv.open[c] for lv in levels])[choice, cols] if c == "rate" else first.open[c])
             for c in first.open}
    closed = {c: (np.stack([lv.closed[c] for lv in levels])[choice, cols] if c == "rate" else first.closed[c])
              for c in first.closed}
    return CriterionLevels(open_, closed)


def filter_variants(candidates: Sequence[Candidate], filters: Sequence[float]) -> list[Candidate]:
    """Each rate candidate with every other T of ``filters`` (same estimate), those not among ``candidates``.

    Their statistics are what the per-joint choice chooses among
    (:func:`compose_per_joint`); the search does not score them on their own,
    so the candidate budget keeps its meaning for the single-T candidates.
    """
    have = set(candidates)
    out = []
    for cand in candidates:
        if not cand.uses_rate or cand.per_joint_filters:
            continue
        for tf in filters:
            variant = replace(cand, rate_filter_s=float(tf))
            if variant not in have:
                have.add(variant)
                out.append(variant)
    return out


def compose_per_joint(stats: Sequence[LogStatistics], candidates: Sequence[Candidate]) -> list[Candidate]:
    """One per-joint-filter composite per group of candidates (module docstring).

    Groups are the rate candidates (``rate``, ``rate+residual``) that share
    everything but their single rate filter and that hold at least two
    filters. A composite whose joints all chose the same filter is that
    member and is not added. ``stats`` (computed for ``candidates``) are
    extended in place: each log's quiet maxima get each composite's entry,
    at ``len(candidates)`` and on, and its label-window samples.

    Returns
    -------
    list of Candidate
        The composites, in the order of their statistics.
    """
    out: list[Candidate] = []
    groups: dict[Candidate, list[tuple[int, Candidate]]] = {}
    for k, cand in enumerate(candidates):
        if cand.uses_rate and not cand.per_joint_filters:
            groups.setdefault(cand.filter_base, []).append((k, cand))
    for base, members in groups.items():
        members = sorted(members, key=lambda m: float(m[1].rate_filter_s))
        if len({float(c.rate_filter_s) for _, c in members}) < 2:
            continue
        chosen = choose_filters(stats, members)
        if chosen is None:
            continue
        choice, _ = chosen
        if np.all(choice == choice[0]):
            continue
        filters = tuple(float(members[i][1].rate_filter_s) for i in choice)
        composite = replace(base, rate_filter_s=filters)
        setting = composite.signals
        for s in stats:
            s.quiet_max.append(_assembled([s.quiet_max[k] for k, _ in members], choice))
            if setting in s.window_signals:
                continue
            parts = [s.window_signals[c.signals] for _, c in members]
            window = {c: v for c, v in parts[0].items() if c != "rate"}
            rate = [p["rate"] for p in parts]
            window["rate"] = np.column_stack([rate[i][:, j] for j, i in enumerate(choice)])
            s.window_signals[setting] = window
        out.append(composite)
    return out
