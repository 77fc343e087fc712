"""Scoring: which labels a candidate detects, its leave-one-log-out alarms, the ranking, exact figures.

Every candidate is scored from the statistics of :mod:`arcollide.tune.statistics`
with its thresholds from :mod:`arcollide.tune.thresholds` (detection in the
label windows is rerun on the stored window samples, no filter runs again);
the few detectors tune reports are then run through :mod:`arcollide.detect`
itself (:func:`exact_metrics`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arcollide._columns import max_columns
from arcollide.detect.config import DetectorConfig
from arcollide.detect.metrics import LogMetrics, evaluate_log, total_metrics
from arcollide.detect.pipeline import compute_signals, criteria_of, detect_events
from arcollide.detect.saturation import collision_events
from arcollide.tune import kernels
from arcollide.tune.data import TuneLog, label_window_mask
from arcollide.tune.detector import closed_factor
from arcollide.tune.levels import CriterionLevels
from arcollide.tune.space import Candidate
from arcollide.tune.statistics import LogStatistics
from arcollide.tune.thresholds import candidate_thresholds, loo_thresholds


def window_detection(stats: LogStatistics, cand: Candidate, thresholds: CriterionLevels
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which labels a candidate detects with given thresholds, and when.

    Returns
    -------
    detected : ndarray of bool, (L,)
    delay_s : ndarray, (L,)
        First firing time minus label start, s (NaN when missed).
    peak_ratio : ndarray, (L,)
        Largest ``|signal| / threshold`` inside the window (0 where a hard
        gate is closed, against the raised thresholds where a soft one is).
    """
    L = stats.n_labels
    if L == 0:
        return np.zeros(0, bool), np.zeros(0), np.zeros(0)
    sig = stats.window_signals[cand.signals]
    gmask = stats.window_gates.get(cand.gate.mask)
    ratio = np.zeros(stats.window_t.size)
    closed = closed_factor(cand, thresholds)
    for crit in cand.criteria:
        r = np.abs(sig[crit]) / (thresholds.open[crit] * stats.window_rise.get(cand.rise_of(crit), 1.0))
        if cand.gated(crit) and gmask is not None:
            # a hard gate: 0; a soft one: against the raised thresholds
            r = np.where(kernels.joint_mask(gmask), 0.0 if closed is None else r / closed, r)
        np.maximum(ratio, max_columns(r), out=ratio)
    if stats.window_saturated is not None:
        ratio[stats.window_saturated] = 0.0  # nothing counts where a drive saturates
    over = (ratio > 1.0) & (stats.window_t >= stats.settle_until)
    spans = stats.label_spans
    d = cand.debounce
    if spans.lead_ins_cover(d):
        # d over-threshold samples in a row (the smallest of the trailing d): with lead-ins that long,
        # the run ending at a window proper's sample never reaches the window before it (the first
        # window has nothing before it: no run is complete in its first d - 1 samples)
        fire = kernels.trailing_min_rows(over.view(np.uint8)[None, :], d)[0].view(bool)
        fire[: d - 1] = False
    else:
        # run lengths of consecutive over-threshold samples, reset at each window
        idx = np.arange(over.size)
        label = stats.window_label
        label_start = np.concatenate(([True], label[1:] != label[:-1]))
        breaks = np.where(~over, idx, np.where(label_start, idx - 1, -1))
        last_break = np.maximum.accumulate(breaks)
        fire = over & (np.where(over, idx - last_break, 0) >= d)
    fire &= stats.in_window
    detected = np.zeros(L, dtype=bool)
    delay = np.full(L, np.nan)
    firing = np.flatnonzero(fire)
    if firing.size:
        # each label's first firing sample: the first at or after its window proper's start, if before its end
        first = firing[np.minimum(np.searchsorted(firing, spans.start), firing.size - 1)]
        detected = (first >= spans.start) & (first < spans.stop)
        delay[detected] = stats.window_t[first[detected]] - stats.starts[detected]
    return detected, delay, spans.max_in(ratio)


@dataclass(kw_only=True)
class CandidateScore:
    """Training figures of one candidate (from window detection).

    Attributes
    ----------
    index : int
        Position of the candidate in the search.
    candidate : Candidate
    thresholds : CriterionLevels
        Its thresholds set on the training logs.
    collisions, detected : int
        Training labels, and those detected.
    delays_s : ndarray
        Delay of each detected label, s.
    peak_ratio : ndarray
        Largest ``|signal| / threshold`` in each label window.
    loo_alarm_logs : int
        Training logs that would alarm under thresholds set on the others.
    """

    index: int
    candidate: Candidate
    thresholds: CriterionLevels
    collisions: int
    detected: int
    delays_s: np.ndarray
    peak_ratio: np.ndarray
    loo_alarm_logs: int = 0

    @property
    def recall(self) -> float:
        return self.detected / self.collisions if self.collisions else 0.0

    def delay_ms(self) -> tuple[float, float]:
        if self.delays_s.size == 0:
            return (np.inf, np.inf)
        d = self.delays_s * 1000.0
        return (float(np.median(d)), float(np.percentile(d, 95)))

    @property
    def watched(self) -> int:
        """Joint criteria with a finite threshold (the ways the detector can fire), not counting
        the residual backstop of ``rate+residual``.

        The backstop is set on all quiet time, ungated and constant, so it
        adds next to no false-alarm risk: over 543 rate candidates scored with
        and without it (72 min of training, 134 held-out min), it never made
        one more held-out log alarm, and it found 4.6 more of the 26 held-out
        collisions of 10-20 N m on average. Counted, it would lose every tie
        in recall to the rate alone, as on a small training set where no slow
        push shows what it is for.
        """
        return int(sum(np.isfinite(np.asarray(v)).sum() for c, v in self.thresholds.open.items()
                       if not self.candidate.is_backstop(c)))

    def rank_key(self) -> tuple:
        """Logs that would alarm under leave-one-log-out thresholds (fewer first), then recall
        (higher first), watched joint criteria (fewer first), median then p95 delay, safety
        margin, detection margin.

        Training logs have no false alarm by construction, so without the
        first key the smallest safety margin always wins and the thresholds
        sit exactly on the training maxima; held-out logs then alarm. Of two
        detectors that find the same collisions, the one watching fewer
        joint criteria has fewer ways to raise a false alarm on new logs: a
        second criterion that finds nothing more does not win on a
        millisecond of delay.
        """
        med, p95 = self.delay_ms()
        det = self.peak_ratio[self.peak_ratio > 1.0]
        return (self.loo_alarm_logs, -self.recall, self.watched, med, p95, -self.candidate.margin,
                -(float(np.median(det)) if det.size else 0.0))


def loo_alarm_logs(stats: Sequence[LogStatistics], cand_index: int, cand: Candidate, prune: bool = True) -> int:
    """Logs whose own quiet-time maximum exceeds the thresholds the other logs give.

    Such a log would have had a false alarm had it not been among the
    training logs: a cheap leave-one-log-out estimate (no detection rerun)."""
    count = 0
    for i, thr in enumerate(loo_thresholds(stats, cand_index, cand, prune)):
        own = stats[i].quiet_max[cand_index] if stats[i].quiet_s > 0 else None
        if thr is None or own is None:
            continue
        closed = closed_factor(cand, thr)
        if any(np.any(np.asarray(own.open[c]) > thr.open[c]) for c in cand.criteria):
            count += 1
        elif closed is not None and any(np.any(np.asarray(own.closed[c]) > closed * thr.open[c])
                                        for c in cand.criteria if c in own.closed):
            count += 1
    return count


def score_candidates(stats: Sequence[LogStatistics], candidates: Sequence[Candidate], prune: bool = True,
                     indices: Sequence[int] | None = None) -> list[CandidateScore]:
    """Thresholds and training figures of every candidate, best first (see :meth:`CandidateScore.rank_key`).

    ``prune``: switch off the joints no training collision reaches
    (:func:`arcollide.tune.thresholds.prune_unreached`). ``indices``: the
    positions of the candidates to score (default: all).
    """
    scores = []
    for k in range(len(candidates)) if indices is None else indices:
        cand = candidates[k]
        thr = candidate_thresholds(stats, k, cand, prune)
        if thr is None:
            continue
        det_all, delay_all, peak_all = [], [], []
        for s in stats:
            det, delay, peak = window_detection(s, cand, thr)
            det_all.append(det)
            delay_all.append(delay[det])
            peak_all.append(peak)
        det = np.concatenate(det_all) if det_all else np.zeros(0, bool)
        scores.append(CandidateScore(
            index=k, candidate=cand, thresholds=thr, collisions=int(det.size), detected=int(det.sum()),
            delays_s=np.concatenate(delay_all) if delay_all else np.zeros(0),
            peak_ratio=np.concatenate(peak_all) if peak_all else np.zeros(0),
            loo_alarm_logs=loo_alarm_logs(stats, k, cand, prune),
        ))
    scores.sort(key=lambda s: s.rank_key())
    return scores


def quiet_alarm_factor(signals, config: DetectorConfig, labels, tolerance: float) -> float:
    """The factor on every threshold of ``config`` above which no alarm fires outside label windows.

    A false alarm is a run of ``debounce`` consecutive samples, each over
    threshold in some criterion and joint (the run may pass from one joint to
    another), firing outside every window ``[start, end + tolerance]`` and
    after the start-up time: with every threshold times ``f``, none is left
    once ``f`` exceeds the largest, over firing samples in quiet time, of the
    smallest over the run of the largest ``|signal| / threshold`` over
    criteria and joints.

    Parameters
    ----------
    signals : Signals
    config : DetectorConfig
    labels : LabelTable
    tolerance : float
        s.

    Returns
    -------
    float
        Dimensionless: below 1 where no alarm fires in quiet time, 0 without a quiet sample.
    """
    t = signals.t
    worst = np.zeros(t.size)
    for crit in criteria_of(signals, config):
        np.maximum(worst, max_columns(crit.ratio()), out=worst)
    worst[: np.searchsorted(t, t[0] + config.settle_s, side="left")] = 0.0
    d = max(1, int(config.debounce))
    # runs[k]: the smallest of worst[k - d + 1 .. k], the run that fires at k (none before sample d - 1)
    runs = kernels.trailing_min_rows(worst[None, :], d, overwrite=True)[0]
    runs[: d - 1] = 0.0
    quiet = ~label_window_mask(t, labels, tolerance)
    return float(runs[quiet].max()) if quiet.any() else 0.0


def exact_metrics(tlog: TuneLog, config: DetectorConfig, tolerance: float = 0.1) -> LogMetrics:
    """Figures of one detector on one log, exactly as ``arcollide evaluate`` computes them.

    With a false alarm, the result's ``quiet_alarm_factor`` is the factor on
    the thresholds that would leave none (:func:`quiet_alarm_factor`; 0 otherwise).
    """
    signals = compute_signals(tlog.terms, config)
    events = detect_events(signals, config)
    t = tlog.terms.t
    found = collision_events(events)  # saturation events are neither detections nor false alarms
    metrics = evaluate_log([e["t"] for e in found], tlog.labels, float(t[0]), float(t[-1]), tolerance,
                           events=found, suppressed=signals.suppressed, saturated=signals.saturated)
    for row, peak, phase, kind in zip(metrics.labels, tlog.peak_tau_ext, tlog.phase, tlog.kind):
        row["peak_tau_ext"] = None if not np.isfinite(peak) else float(peak)
        row["phase"] = phase
        row["kind"] = kind
    metrics.events = events  # type: ignore[attr-defined]
    metrics.quiet_alarm_factor = (  # type: ignore[attr-defined]
        quiet_alarm_factor(signals, config, tlog.labels, tolerance) if metrics.false_alarms else 0.0)
    return metrics


def totals(per_log: Sequence[LogMetrics]) -> LogMetrics:
    """:func:`arcollide.detect.metrics.total_metrics` keeping the per-label rows."""
    tot = total_metrics(per_log)
    tot.labels = [row for m in per_log for row in m.labels]
    return tot
