"""Evaluation of events against labeled collision windows (docs/method.md, Evaluation).

Rules
-----
* An event matches a label when ``start <= t <= end + tolerance``.
* A label is detected when at least one event matches it; several events in
  one window count once. Its delay is the first matching event's ``t`` minus
  ``start``.
* Every event that matches no label is a false alarm.
* ``free_motion_s`` is the log duration minus the union of the windows
  ``[start, end + tolerance]`` (clipped to the log).
* ``false_alarms_per_hour = false_alarms / free_motion_s * 3600``.
* Drive saturation events (``"signal": "saturation"``) are neither
  detections nor false alarms: callers pass the collision events only, and
  the saturation mask for ``saturated_s`` and ``saturation_episodes``.

All functions are pure: event times and label windows as arrays.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arcollide.errors import DetectError
from arcollide.logs.saturation import episodes


@dataclass
class LabelTable:
    """Collision windows of one log.

    Attributes
    ----------
    start, end : ndarray, shape (L,)
        Window bounds in s on the log's clock.
    extra : list of dict
        Other columns of each label row (``kind``, ``link``, ``peak_force``,
        peak torque, motion phase, ...), kept for per-label results.
    source : str
        The labels file, for messages.
    """

    start: np.ndarray
    end: np.ndarray
    extra: list[dict[str, Any]] = field(default_factory=list)
    source: str = "<labels>"

    def __post_init__(self) -> None:
        self.start = np.asarray(self.start, dtype=np.float64).reshape(-1)
        self.end = np.asarray(self.end, dtype=np.float64).reshape(-1)
        if not self.extra:
            self.extra = [{} for _ in range(self.start.size)]

    def __len__(self) -> int:
        return int(self.start.size)

    def check_within(self, t_first: float, t_last: float, log_where: str) -> None:
        """Raise :class:`DetectError` for a window outside ``[t_first, t_last]``."""
        eps = 1e-9 * max(1.0, abs(t_last))
        for i, (s, e) in enumerate(zip(self.start, self.end)):
            if not (s <= e):
                raise DetectError(f"{self.source}: label {i + 1} ends before it starts ({s} s > {e} s)")
            if s < t_first - eps or e > t_last + eps:
                raise DetectError(
                    f"{self.source}: label {i + 1} ({s:.6g} s to {e:.6g} s) falls outside the log "
                    f"{log_where} ({t_first:.6g} s to {t_last:.6g} s); times must be on the log's own clock"
                )


def label_table(labels: Any, source: str = "<labels>") -> LabelTable:
    """Adapt a labels object (``arcollide.logs.read_labels``, DataFrame, mapping) to a LabelTable."""
    if labels is None:
        raise ValueError("labels is None")
    if isinstance(labels, LabelTable):
        return labels
    src = str(getattr(labels, "source", None) or getattr(labels, "path", None) or source)
    extras = getattr(labels, "extras", None)
    if extras is not None and hasattr(extras, "columns"):
        # arcollide.logs.Labels: start/end arrays and a DataFrame of the other columns
        rows = [{c: _scalar(v) for c, v in row.items()} for row in extras.to_dict("records")]
        return LabelTable(labels.start, labels.end, rows, src)
    frame = getattr(labels, "frame", None)
    if frame is None:
        frame = getattr(labels, "table", None)
    if frame is None and hasattr(labels, "columns"):
        frame = labels
    if frame is not None:
        cols = [c for c in frame.columns if c not in ("start", "end")]
        extra = [{c: _scalar(row[c]) for c in cols} for _, row in frame.iterrows()] if cols else []
        return LabelTable(frame["start"].to_numpy(float), frame["end"].to_numpy(float), extra, src)
    start = getattr(labels, "start", None)
    if start is None and isinstance(labels, Mapping):
        start, end = labels["start"], labels["end"]
        extra_cols = {k: v for k, v in labels.items() if k not in ("start", "end")}
    else:
        end = labels.end
        extra_cols = dict(getattr(labels, "extra", {}) or getattr(labels, "columns", {}) or {})
    start = np.asarray(start, dtype=np.float64)
    extra = [{k: _scalar(np.asarray(v)[i]) for k, v in extra_cols.items()} for i in range(start.size)] if extra_cols else []
    return LabelTable(start, np.asarray(end, dtype=np.float64), extra, src)


def _scalar(v: Any) -> Any:
    """Plain JSON-able value of one label cell: missing (NaN, pandas NA) -> None."""
    if isinstance(v, np.generic):
        v = v.item()
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return None
    try:
        import pandas as pd

        if v is pd.NA or v is pd.NaT:
            return None
    except ImportError:  # pragma: no cover - pandas is a dependency
        pass
    return v


def window_union_length(start: np.ndarray, end: np.ndarray, lo: float, hi: float) -> float:
    """Length in s of the union of ``[start_i, end_i]`` clipped to ``[lo, hi]``."""
    if start.size == 0:
        return 0.0
    s = np.clip(start, lo, hi)
    e = np.clip(end, lo, hi)
    order = np.argsort(s, kind="stable")
    s, e = s[order], e[order]
    reach = np.maximum.accumulate(e)
    # a new merged interval starts where s exceeds everything reached so far
    new = np.concatenate(([True], s[1:] > reach[:-1]))
    group = np.cumsum(new) - 1
    g_start = s[new]
    g_end = np.zeros(g_start.size)
    np.maximum.at(g_end, group, e)
    return float(np.sum(np.maximum(g_end - g_start, 0.0)))


@dataclass
class LogMetrics:
    """Figures of one log (or of a set of logs, for totals).

    Attributes
    ----------
    collisions, detected, false_alarms : int
        Counts.
    free_motion_s : float
        Seconds outside label windows (plus tolerance).
    delays_s : ndarray
        Delay of each detected label in s.
    labels : list of dict
        Per label: ``start``, ``end``, ``detected``, ``delay_ms`` and the
        extra label columns.
    duration_s : float
        Log duration in s.
    gated_s : float
        Time the gate is closed for the criteria it applies to, in s, averaged
        over joints (a per-joint gate closing on one of six joints for 6 s
        counts 1 s): how long a hard gate keeps the detector partly blind, or
        a soft one holds its thresholds up.
    saturated_s : float or None
        Time drive saturation suppresses every criterion (samples at a limit
        plus the hold), s; None when not checked (the condition is off or
        the model has no effort limits).
    saturation_episodes : int or None
        Number of those stretches (saturation events); None when not checked.
    """

    collisions: int
    detected: int
    false_alarms: int
    free_motion_s: float
    delays_s: np.ndarray
    labels: list[dict[str, Any]] = field(default_factory=list)
    duration_s: float = 0.0
    gated_s: float = 0.0
    saturated_s: float | None = None
    saturation_episodes: int | None = None

    @property
    def gated_fraction(self) -> float | None:
        """gated_s / duration_s, None for an empty log."""
        return self.gated_s / self.duration_s if self.duration_s > 0 else None

    @property
    def saturated_fraction(self) -> float | None:
        """saturated_s / duration_s, None when not checked or for an empty log."""
        if self.saturated_s is None or not self.duration_s > 0:
            return None
        return self.saturated_s / self.duration_s

    @property
    def recall(self) -> float | None:
        """detected / collisions, None without collisions."""
        return self.detected / self.collisions if self.collisions else None

    @property
    def false_alarms_per_hour(self) -> float | None:
        """False alarms per hour of free motion, None without free motion."""
        return self.false_alarms / self.free_motion_s * 3600.0 if self.free_motion_s > 0 else None

    def delay_ms(self) -> dict[str, float | None]:
        """Median, 95th percentile and maximum delay in ms (None when nothing detected)."""
        if self.delays_s.size == 0:
            return {"median": None, "p95": None, "max": None}
        d = self.delays_s * 1000.0
        return {"median": float(np.median(d)), "p95": float(np.percentile(d, 95)), "max": float(d.max())}

    def as_dict(self, with_labels: bool = True) -> dict[str, Any]:
        """The figures (docs/formats.md, evaluate --json) and per-label results as plain JSON values."""
        out = {
            "collisions": int(self.collisions),
            "detected": int(self.detected),
            "recall": self.recall,
            "false_alarms": int(self.false_alarms),
            "free_motion_s": float(self.free_motion_s),
            "false_alarms_per_hour": self.false_alarms_per_hour,
            "delay_ms": self.delay_ms(),
            "gated_fraction": self.gated_fraction,
            "saturation_episodes": self.saturation_episodes,
            "saturated_s": self.saturated_s,
            "saturated_fraction": self.saturated_fraction,
        }
        if with_labels:
            out["labels"] = self.labels
        return out


def match_events(
    event_t: np.ndarray, start: np.ndarray, end: np.ndarray, tolerance: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Match event times to label windows.

    Parameters
    ----------
    event_t : ndarray, shape (E,)
        Event times in s.
    start, end : ndarray, shape (L,)
        Label windows in s.
    tolerance : float
        Extra time after ``end`` in which an event still matches, s.

    Returns
    -------
    detected : ndarray of bool, shape (L,)
    delay_s : ndarray, shape (L,)
        First matching event time minus start (NaN when not detected), s.
    false_alarm : ndarray of bool, shape (E,)
        Events that match no window.
    """
    event_t = np.asarray(event_t, dtype=np.float64)
    detected, delay, false_alarm, _ = _match(event_t, start, end, tolerance)
    return detected, delay, false_alarm


def _match(event_t: np.ndarray, start, end, tolerance: float):
    """:func:`match_events` plus the index (into ``event_t``) of each window's first event."""
    order = np.argsort(event_t, kind="stable")
    et = event_t[order]
    start = np.asarray(start, dtype=np.float64)
    stop = np.asarray(end, dtype=np.float64) + tolerance
    first = np.searchsorted(et, start, side="left")
    has = first < et.size
    clipped = np.minimum(first, max(et.size - 1, 0))
    first_t = np.where(has, et[clipped] if et.size else np.nan, np.nan)
    detected = has & (first_t <= stop)
    delay = np.where(detected, first_t - start, np.nan)
    first_index = np.where(detected, order[clipped] if et.size else -1, -1)
    # an event is matched if some window contains it: count windows with
    # start <= t minus windows with stop < t, per event, on sorted bounds
    n_started = np.searchsorted(np.sort(start), et, side="right")
    n_stopped = np.searchsorted(np.sort(stop), et, side="left")
    false_alarm = np.empty(et.size, dtype=bool)
    false_alarm[order] = (n_started - n_stopped) <= 0  # back in the caller's event order
    return detected, delay, false_alarm, first_index


def evaluate_log(
    event_t: np.ndarray,
    labels: LabelTable,
    t_first: float,
    t_last: float,
    tolerance: float = 0.1,
    events: Sequence[Mapping[str, Any]] | None = None,
    suppressed: np.ndarray | None = None,
    saturated: np.ndarray | None = None,
) -> LogMetrics:
    """Figures of one log from its event times and labels (rules: module docstring).

    Parameters
    ----------
    event_t : ndarray, shape (E,)
        Event times in s.
    labels : LabelTable
        Collision windows (may be empty: a collision-free labeled log).
    t_first, t_last : float
        First and last sample time of the log, s.
    tolerance : float
        Matching tolerance after each window's end, s.
    events : sequence of dict, optional
        The events behind ``event_t`` (same order, event format); when given,
        each label row also says which criterion caught it (``signal``) and
        the isolation estimate of that event (``link_estimate``, 0-based, and
        ``links_estimate``, the links it may be on).
    suppressed : ndarray of bool, shape (N,) or (N, n), optional
        The detector's gate mask on the log's samples (True = suppressed),
        for :attr:`LogMetrics.gated_s`; taken as evenly spaced samples.
    saturated : ndarray of bool, shape (N,), optional
        Where drive saturation suppresses every criterion
        (:attr:`arcollide.detect.pipeline.Signals.saturated`), for
        :attr:`LogMetrics.saturated_s` and ``saturation_episodes`` (its
        runs); taken as evenly spaced samples. None: not checked.
    """
    event_t = np.asarray(event_t, dtype=np.float64)
    detected, delay, fa, first_index = _match(event_t, labels.start, labels.end, tolerance)
    free = (t_last - t_first) - window_union_length(labels.start, labels.end + tolerance, t_first, t_last)
    rows = []
    for i in range(len(labels)):
        row = {"start": float(labels.start[i]), "end": float(labels.end[i]), "detected": bool(detected[i]),
               "delay_ms": float(delay[i] * 1000.0) if detected[i] else None}
        if events is not None:
            # the first matching event: which criterion caught it, isolation estimate
            first = events[int(first_index[i])] if detected[i] else None
            row["signal"] = first["signal"] if first else None
            row["link_estimate"] = first["link"] if first else None
            row["links_estimate"] = list(first.get("links", [first["link"]])) if first else None
            if first and "link_probability" in first:
                row["link_probability"] = list(first["link_probability"])
        row.update(labels.extra[i] if i < len(labels.extra) else {})
        rows.append(row)
    duration = float(t_last - t_first)
    gated = float(np.mean(suppressed)) * duration if suppressed is not None and np.size(suppressed) else 0.0
    sat_s = sat_n = None
    if saturated is not None:
        sat_s = float(np.mean(saturated)) * duration if np.size(saturated) else 0.0
        sat_n = int(episodes(saturated)[0].size)
    return LogMetrics(
        collisions=len(labels),
        detected=int(detected.sum()),
        false_alarms=int(fa.sum()),
        free_motion_s=float(max(free, 0.0)),
        delays_s=delay[detected],
        labels=rows,
        duration_s=duration,
        gated_s=gated,
        saturated_s=sat_s,
        saturation_episodes=sat_n,
    )


def total_metrics(per_log: Sequence[LogMetrics]) -> LogMetrics:
    """Totals over logs: counts and free time summed, delays pooled."""
    delays = [m.delays_s for m in per_log]
    checked = [m for m in per_log if m.saturated_s is not None]
    return LogMetrics(
        collisions=sum(m.collisions for m in per_log),
        detected=sum(m.detected for m in per_log),
        false_alarms=sum(m.false_alarms for m in per_log),
        free_motion_s=float(sum(m.free_motion_s for m in per_log)),
        delays_s=np.concatenate(delays) if delays else np.zeros(0),
        labels=[],
        duration_s=float(sum(m.duration_s for m in per_log)),
        gated_s=float(sum(m.gated_s for m in per_log)),
        saturated_s=float(sum(m.saturated_s for m in checked)) if checked else None,
        saturation_episodes=sum(m.saturation_episodes or 0 for m in checked) if checked else None,
    )
