"""Thresholds from quiet time, joints no collision reaches switched off, and their leave-one-log-out folds.

Thresholds are ``margin * max over logs of the quiet maximum``
(:mod:`arcollide.tune.statistics`), and a joint's threshold that no
training collision reaches is switched off (``inf``, :func:`prune_unreached`):
it protects against nothing and can only raise false alarms. No training log
has a false alarm by construction (verified exactly for the chosen detectors
by :func:`arcollide.tune.scoring.exact_metrics`, which runs
:mod:`arcollide.detect` itself, and raised where the run coupling across
joints would still let one through). Leave-one-log-out thresholds are the
same rule applied to the other logs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from arcollide.tune import kernels
from arcollide.tune.detector import closed_factor
from arcollide.tune.levels import CriterionLevels
from arcollide.tune.space import Candidate
from arcollide.tune.statistics import LogStatistics, PeakKey

ZERO_SIGNAL_FLOOR = 1e-9
"""Smallest quiet maximum a threshold is set from: a signal identically zero in quiet time
still needs a positive threshold (signal unit)."""


def thresholds_from(quiet: Sequence[CriterionLevels], cand: Candidate) -> CriterionLevels | None:
    """``margin * max`` of quiet maxima over logs; None without quiet samples."""
    open_, closed = {}, {}
    for crit in cand.criteria:
        vals = [q.open[crit] for q in quiet]
        if not vals:
            return None
        m = np.max(np.stack(vals), axis=0)
        if not np.all(np.isfinite(m)):
            return None
        open_[crit] = cand.margin * np.maximum(m, ZERO_SIGNAL_FLOOR)
        soft = [q.closed[crit] for q in quiet if crit in q.closed]
        if soft:  # a soft gate (-inf: never closed in quiet time)
            closed[crit] = cand.margin * np.maximum(np.max(np.stack(soft), axis=0), ZERO_SIGNAL_FLOOR)
    return CriterionLevels(open_, closed)


def window_runs(stats: LogStatistics, cand: Candidate, crit: str, closed: np.ndarray | None = None
                ) -> np.ndarray | None:
    """Per label-window sample and joint, the smallest value of the debounce run ending there.

    ``min over the last d samples of |signal| / (1 + c a(t))`` (0 where a hard
    gate is closed, divided by ``closed`` where a soft one is; 0 before the
    start-up time and where a drive saturates; runs do not reach across
    windows): a joint's criterion fires at a window sample on its own exactly
    when this exceeds its base threshold.

    Returns
    -------
    ndarray, shape (M, n), or None
        Signal unit, exact at the samples of the windows proper
        (``stats.in_window``; the lead-in samples only serve the runs after
        them); None when the log has no label or no such signal.
    """
    sig = stats.window_signals.get(cand.signals, {}) if stats.n_labels else {}
    if crit not in sig:
        return None
    gmask = stats.window_gates.get(cand.gate.mask)
    live = stats.window_t >= stats.settle_until
    if stats.window_saturated is not None:
        live = live & ~stats.window_saturated
    x = np.abs(sig[crit]) / stats.window_rise.get(cand.rise_of(crit), 1.0)
    off = ~live[:, None]
    if cand.gated(crit) and gmask is not None:
        if closed is not None:  # a soft gate: relative to the raised thresholds
            x = np.where(kernels.joint_mask(gmask), x / closed, x)
        else:
            off = off | kernels.joint_mask(gmask)
    x = np.where(off, 0.0, x)
    if stats.label_spans.lead_ins_cover(cand.debounce):
        # every lead-in a debounce long: no run ending in a window proper reaches the window before
        # it, so no reset at the windows' edges (the lead-in samples' own runs may reach back, and
        # nothing reads them); samples as rows for the kernel, in place in x, the function's own copy
        return kernels.trailing_min_rows(x.T, cand.debounce, overwrite=True).T
    run = x.copy()
    for j in range(1, cand.debounce):
        same = stats.window_label[j:] == stats.window_label[:-j]
        np.minimum(run[j:], np.where(same[:, None], x[:-j], 0.0), out=run[j:])
    return run


def label_peaks(stats: LogStatistics, cand_index: int, cand: Candidate,
                closed: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per label and joint, the largest value a criterion holds for a debounce run in the label's window.

    The maximum over the window proper of :func:`window_runs`: a joint's
    criterion detects the label on its own exactly when this exceeds its
    base threshold. Memoized on ``stats``.

    Returns
    -------
    dict
        Criterion -> (L, n), signal unit (0 where nothing counts).
    """
    key = PeakKey(cand_index, None if closed is None else tuple(np.asarray(closed, dtype=np.float64).tolist()))
    if key in stats.label_peaks:
        return stats.label_peaks[key]
    out = {}
    L = stats.n_labels
    sig = stats.window_signals.get(cand.signals, {}) if L else {}
    for crit in cand.criteria:
        run = window_runs(stats, cand, crit, closed)
        if run is None:
            out[crit] = np.zeros((L, 0 if crit not in sig else sig[crit].shape[1]))
            continue
        out[crit] = stats.label_spans.max_in(run)
    stats.label_peaks[key] = out
    return out


def prune_unreached(thresholds: CriterionLevels, peaks: Sequence[dict[str, np.ndarray]]) -> CriterionLevels:
    """Switch off (``inf``) each joint's criterion that no training label reaches.

    Every watched joint adds false-alarm risk; one whose threshold no
    training collision crosses adds no detection. Nothing is switched off
    when the logs have no label, or when no joint of any criterion is
    reached (no evidence either way). A soft gate's closed thresholds stay as
    they are: the open threshold decides whether a joint is watched.

    Parameters
    ----------
    thresholds : CriterionLevels
        Thresholds (signal unit).
    peaks : sequence of dict
        :func:`label_peaks` of the logs the thresholds were set on.
    """
    reached = {}
    for crit, thr in thresholds.open.items():
        rows = [p[crit] for p in peaks if crit in p and p[crit].shape[0]]
        if not rows:
            return thresholds
        reached[crit] = np.any(np.concatenate(rows) > thr, axis=0)
    if not any(r.any() for r in reached.values()):
        return thresholds
    return CriterionLevels({c: np.where(reached[c], thr, np.inf) for c, thr in thresholds.open.items()},
                           dict(thresholds.closed))


def candidate_thresholds(stats: Sequence[LogStatistics], cand_index: int, cand: Candidate, prune: bool = True
                         ) -> CriterionLevels | None:
    """Thresholds of one candidate set on ``stats``: margin x quiet maximum, unreached joints off.

    None without quiet samples.
    """
    thr = thresholds_from([s.quiet_max[cand_index] for s in stats if s.quiet_s > 0], cand)
    if thr is None or not prune:
        return thr
    closed = closed_factor(cand, thr)
    return prune_unreached(thr, [label_peaks(s, cand_index, cand, closed) for s in stats])


def loo_thresholds(stats: Sequence[LogStatistics], cand_index: int, cand: Candidate, prune: bool = True
                   ) -> list[CriterionLevels | None]:
    """Leave-one-log-out thresholds: for each log, set on the others (quiet time and labels).

    The same as :func:`candidate_thresholds` on every log set with one log
    left out, computed for all of them at once: the maximum over the others
    is the overall maximum, or the second largest where the log left out
    holds it, and a joint is reached when some other log's label peak
    crosses that fold's threshold.
    """
    L = len(stats)
    if L < 2:
        return [None] * L
    has_quiet = np.array([s.quiet_s > 0 for s in stats])
    others_quiet = has_quiet.sum() - has_quiet  # logs with quiet time among the others
    ok = others_quiet > 0

    def others_max(values, n: int) -> np.ndarray:
        """(fold, joint): the largest of ``values`` (one (n,) per log, None without quiet time) over the
        logs other than the fold's."""
        q = np.stack([np.asarray(v, dtype=np.float64) if v is not None else np.full(n, -np.inf) for v in values])
        order = np.argsort(-q, axis=0, kind="stable")
        top = np.take_along_axis(q, order[:1], axis=0)[0]
        second = np.take_along_axis(q, order[1:2], axis=0)[0]
        return np.where(np.arange(L)[:, None] == order[0][None, :], second[None, :], top[None, :])

    quiet = [s.quiet_max[cand_index] if s.quiet_s > 0 else None for s in stats]
    open_folds: dict[str, np.ndarray] = {}
    closed_folds: dict[str, np.ndarray] = {}
    first = stats[0].quiet_max[cand_index]
    for crit in cand.criteria:
        m = others_max([q.open[crit] if q is not None else None for q in quiet], len(first.open[crit]))
        ok &= np.all(np.isfinite(m), axis=1)
        open_folds[crit] = cand.margin * np.maximum(m, ZERO_SIGNAL_FLOOR)
        if crit in first.closed:  # a soft gate: the closed maxima of the others
            closed_folds[crit] = cand.margin * np.maximum(
                others_max([q.closed[crit] if q is not None else None for q in quiet], len(first.closed[crit])),
                ZERO_SIGNAL_FLOOR)
    if prune:
        # a soft gate's label peaks with the factor of the thresholds set on every log (an
        # approximation: each fold's own factor differs where the log left out set a maximum)
        full = thresholds_from([q for q in quiet if q is not None], cand)
        closed = closed_factor(cand, full) if full is not None else None
        peaks = [label_peaks(s, cand_index, cand, closed) for s in stats]
        labelled = np.array([p[cand.criteria[0]].shape[0] > 0 for p in peaks])
        reached = {}
        for crit in cand.criteria:
            n = open_folds[crit].shape[1]
            pmax = np.stack([p[crit].max(axis=0) if p[crit].shape[0] else np.full(n, -np.inf) for p in peaks])
            # (fold, other log, joint): the other log's largest label peak over the fold's threshold
            over = (pmax[None, :, :] > open_folds[crit][:, None, :]) & ~np.eye(L, dtype=bool)[:, :, None]
            reached[crit] = over.any(axis=1)
        other_labels = (labelled.sum() - labelled) > 0
        any_reached = np.any(np.stack([r.any(axis=1) for r in reached.values()]), axis=0)
        switch = other_labels & any_reached
        for crit in cand.criteria:
            open_folds[crit] = np.where(switch[:, None] & ~reached[crit], np.inf, open_folds[crit])
    return [CriterionLevels({c: f[i] for c, f in open_folds.items()}, {c: f[i] for c, f in closed_folds.items()})
            if ok[i] else None for i in range(L)]
