"""Observer gain and rate filter chosen per joint: each joint the setting that detects the most training collisions.

The velocity noise a real arm's drives report reaches the residual and its
rate as momentum noise, ``p = M(q) q'``: the heavy joints need a low gain
and a long rate filter, the light ones can afford a fast observer, and one K
and T for every joint is a compromise between them. A joint's residual
depends on its own gain only (``r_j' = K_j (p_j' - u_j - r_j)``, with ``p``
and ``u`` from the model), its rate on its own gain and filter, and its
thresholds and quiet maxima on its own signals
(:mod:`arcollide.tune.statistics`). So once the statistics of a candidate at
every gain and filter are known, the choice costs no filter run:

* candidates that differ only in their gain and rate filter (same kind,
  estimate, friction, gate, debounce, rise and margin) form a group; the
  search adds each seed's other gains and filters (:func:`filter_variants`:
  statistics only, not scored on their own; the seeds are below);
* with each member's own thresholds (margin x quiet maximum, so no training
  false alarm on any joint), each joint counts the training collisions its
  criteria detect on their own (a debounce run in the label's window over
  its threshold) and the delay of each;
* each joint takes the member that detects the most, ties broken by the
  shorter median delay, then the shorter filter, then the higher gain;
* the composite candidate (``gain`` and ``rate_filter_s`` tuples, one per
  joint, where they differ between joints) gets its statistics assembled
  joint by joint from the chosen members (quiet maxima, a soft gate's closed
  maxima, label-window samples, the isolation noise) and is scored and ranked
  like every other candidate.

Its leave-one-log-out figures keep the choice made on all training logs (the
choice is not repeated per fold, as a soft gate's factor is not).

Which candidates get the choice: the search first scores the drawn
candidates with one gain and filter each, then gives the best
:data:`SEEDS_PER_GROUP` of each family and rate estimate
(:func:`per_joint_seeds`) their other gains and filters, the variants'
statistics computed in a second pass over the logs (with ``--jobs`` the
workers keep each log's model terms from the first pass; on a cluster the
pass reads each log and computes its model terms again). Every
group of two or more is composed: the seeds' and any drawn candidates that
already differ only in gain and filter (a small search space draws them
all). Making every drawn observer candidate a group multiplied
the statistics by 4.8 (5830 variants for 1530 candidates on the realistic
sensors) and put the choice itself, 500 groups of 12 on the client, in the
way of every speed-up; a per-joint setting refines a candidate that is good
on its own, and the best ones of each kind are where a better one is found.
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


def _first_detection(stats: LogStatistics, cand: Candidate, thresholds: CriterionLevels) -> np.ndarray:
    """(L, n): the earliest delay over the candidate's criteria of each joint alone, NaN where none fires."""
    out = None
    for crit in cand.criteria:
        d = joint_detections(stats, cand, thresholds, crit)
        out = d if out is None else np.fmin(out, d)
    return out


def _tie_key(cand: Candidate) -> tuple[float, float]:
    return float(cand.rate_filter_s), -float(cand.gain)


def choose_settings(stats: Sequence[LogStatistics], members: Sequence[tuple[int, Candidate]]
                    ) -> tuple[np.ndarray, list[dict | None]] | None:
    """Each joint's member among candidates that differ only in gain and rate filter (module docstring).

    Parameters
    ----------
    stats : sequence of LogStatistics
        The training logs' statistics.
    members : sequence of (index, Candidate)
        The candidates (their positions in the search), one gain and filter each.

    Returns
    -------
    choice : ndarray of int, shape (n,)
        Per joint, the position in ``members`` of its setting.
    per_member : list of dict or None
        Per member: ``detected`` (n,) training collisions each joint detects
        alone and ``delay_s`` (n,) their median delay (inf where none);
        None for a member without thresholds.
    None when no member has thresholds (no quiet time).
    """
    rows: list[dict | None] = []
    for k, cand in members:
        thr = candidate_thresholds(stats, k, cand, prune=False)
        if thr is None:
            rows.append(None)
            continue
        delays = [_first_detection(s, cand, thr) for s in stats if s.n_labels]
        n = len(thr.open[cand.criteria[0]])
        d = np.concatenate(delays) if delays else np.zeros((0, n))
        hit = np.isfinite(d)
        med = np.array([np.median(d[hit[:, j], j]) if hit[:, j].any() else np.inf for j in range(n)])
        rows.append({"detected": hit.sum(axis=0), "delay_s": med})
    live = [i for i, r in enumerate(rows) if r is not None]
    if not live:
        return None
    n = rows[live[0]]["detected"].size
    choice = np.empty(n, dtype=int)
    for j in range(n):
        choice[j] = min(live, key=lambda i: (-int(rows[i]["detected"][j]), float(rows[i]["delay_s"][j]),
                                             *_tie_key(members[i][1])))
    return choice, rows


def _columns(values: Sequence[np.ndarray], choice: np.ndarray) -> np.ndarray:
    """Column j from ``values[choice[j]]``; the last axis is the joint's."""
    return np.stack([values[i][..., j] for j, i in enumerate(choice)], axis=-1)


def _assembled(levels: Sequence[CriterionLevels], choice: np.ndarray) -> CriterionLevels:
    """Quiet maxima joint by joint from the chosen members."""
    first = levels[0]
    return CriterionLevels({c: _columns([lv.open[c] for lv in levels], choice) for c in first.open},
                           {c: _columns([lv.closed[c] for lv in levels], choice) for c in first.closed})


SEEDS_PER_GROUP = 4
"""Best-ranked candidates per family and rate estimate that get the per-joint choice."""


def per_joint_seeds(ranked: Sequence[Candidate], per_group: int = SEEDS_PER_GROUP) -> list[Candidate]:
    """The first ``per_group`` observer candidates of ``ranked`` per family and rate estimate.

    Parameters
    ----------
    ranked : sequence of Candidate
        Scored candidates, best first.
    per_group : int
        Seeds per (family, rate estimate); the residual has no estimate.

    Returns
    -------
    list of Candidate
        The seeds, in ranked order. Candidates that already have per-joint
        settings and the torque family (no observer) are never seeds.
    """
    taken: dict[tuple[str, str], int] = {}
    out = []
    for cand in ranked:
        if not cand.uses_observer or cand.per_joint_filters:
            continue
        group = (cand.family, cand.rate_estimate if cand.uses_rate else "")
        if taken.get(group, 0) < per_group:
            taken[group] = taken.get(group, 0) + 1
            out.append(cand)
    return out


def filter_variants(candidates: Sequence[Candidate], gains: Sequence[float], filters: Sequence[float],
                    drawn: Sequence[Candidate] = ()) -> list[Candidate]:
    """Each observer candidate at every other gain of ``gains`` (and, watching the rate, filter of ``filters``).

    Only those not among ``candidates`` nor ``drawn``, same estimate and
    everything else. Their statistics are what the per-joint choice chooses
    among (:func:`compose_per_joint`); the search does not score them on their
    own, so the candidate budget keeps its meaning for the drawn candidates.
    """
    have = set(candidates) | set(drawn)
    out = []
    for cand in candidates:
        if not cand.uses_observer or cand.per_joint_filters:
            continue
        for gain in gains:
            for tf in (filters if cand.uses_rate else [cand.rate_filter_s]):
                variant = replace(cand, gain=float(gain), rate_filter_s=float(tf))
                if variant not in have:
                    have.add(variant)
                    out.append(variant)
    return out


def _per_joint(values: Sequence[float]) -> float | tuple[float, ...]:
    """One number where every joint has the same, else a tuple."""
    return float(values[0]) if all(v == values[0] for v in values) else tuple(float(v) for v in values)


def compose_per_joint(stats: Sequence[LogStatistics], candidates: Sequence[Candidate]) -> list[Candidate]:
    """One composite per group of candidates that differ only in gain and rate filter (module docstring).

    A composite whose joints all chose the same member is that member and is
    not added. ``stats`` (computed for ``candidates``) are extended in place:
    each log's quiet maxima get each composite's entry, at
    ``len(candidates)`` and on, and its label-window samples and isolation
    noise.

    Returns
    -------
    list of Candidate
        The composites, in the order of their statistics.
    """
    out: list[Candidate] = []
    groups: dict[Candidate, list[tuple[int, Candidate]]] = {}
    for k, cand in enumerate(candidates):
        if cand.uses_observer and not cand.per_joint_filters:
            groups.setdefault(cand.filter_base, []).append((k, cand))
    for base, members in groups.items():
        members = sorted(members, key=lambda m: (float(m[1].gain), float(m[1].rate_filter_s)))
        if len(members) < 2:
            continue
        chosen = choose_settings(stats, members)
        if chosen is None:
            continue
        choice, _ = chosen
        if np.all(choice == choice[0]):
            continue
        picks = [members[i][1] for i in choice]
        composite = replace(base, gain=_per_joint([c.gain for c in picks]),
                            rate_filter_s=_per_joint([c.rate_filter_s for c in picks]))
        setting = composite.signals
        observers = [c.signals.observer for _, c in members]
        for s in stats:
            s.quiet_max.append(_assembled([s.quiet_max[k] for k, _ in members], choice))
            if setting not in s.window_signals:
                parts = [s.window_signals[c.signals] for _, c in members]
                s.window_signals[setting] = {c: _columns([p[c] for p in parts], choice) for c in parts[0]}
            if setting.observer not in s.residual_noise and all(o in s.residual_noise for o in observers):
                noise = [s.residual_noise[o] for o in observers]
                s.residual_noise[setting.observer] = (_columns([sq for sq, _ in noise], choice), noise[0][1])
        out.append(composite)
    return out
