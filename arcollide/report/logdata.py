"""What the report draws of one log, computed once (in a worker process when --jobs > 1).

:func:`analyse_log` reads a log, runs the detector through
:func:`arcollide.detect.pipeline.detect_log`, scores it against its labels
with :func:`arcollide.detect.metrics.evaluate_log` and keeps only what the
figures need: min/max-decimated overview signals (a few thousand points per
joint however long the log), gate spans, label windows, events, and
full-resolution windows around collisions, false alarms and motion phases.
The result is small and pickles cheaply back from a worker.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arcollide.report.decimate import DEFAULT_BUCKETS, mask_spans, minmax_decimate

ZOOM_BEFORE_S = 0.3
"""Zoom windows start this long before a label start or an event, s."""
ZOOM_AFTER_S = 0.6
"""Zoom windows end this long after a label end or an event, s."""
MAX_ZOOMS_PER_KIND = 8
"""Zoom pages per log for collisions, and again for false alarms (long logs are capped)."""
MAX_LINK_WINDOWS = 3
"""Fig. 8 candidate windows per log and per contact place."""
PHASE_WINDOW_S = 0.6
"""Half width of the Fig. 9 windows around a start, stop, acceleration or reversal, s."""


@dataclass
class Window:
    """Full-resolution signals of one time window of a log.

    Attributes
    ----------
    title : str
        What the window shows (``collision 2 (link 5, 34 N m)``).
    kind : str
        ``collision``, ``false_alarm`` or a motion phase (``start``,
        ``stop``, ``acceleration``, ``reversal``).
    t : ndarray, shape (M,)
        Times, s (log clock).
    signals : dict
        Signal kind -> (M, n) array (``residual`` N m, ``rate`` N m/s,
        ``torque`` N m, ``velocity_error`` rad/s, ``dq_ref``/``dq`` rad/s).
    thresholds : dict
        Criterion -> (n,) or (M, n) threshold in the signal's unit.
    suppressed : ndarray of bool, shape (M,) or (M, n)
        Gate mask.
    label : dict or None
        The label row (collision windows).
    center : float
        The time the window is about, s.
    """

    title: str
    kind: str
    t: np.ndarray
    signals: dict[str, np.ndarray]
    thresholds: dict[str, np.ndarray]
    suppressed: np.ndarray
    label: dict | None = None
    center: float = 0.0


@dataclass
class LogData:
    """Everything the report draws of one log.

    Attributes
    ----------
    path : Path
    joint_names : tuple of str
    t_first, t_last : float
        First and last sample time, s.
    detector_kind : str
    criteria : tuple of str
        Criteria the detector thresholds (the others are drawn for context).
    overview_t, overview : dict
        Signal kind -> decimated times (M, n) in s and values (M, n).
    thresholds : dict
        Criterion -> (n,) constant threshold, or decimated (times, values).
    gate_spans : list of (float, float)
        Spans where the gate suppresses (any joint), s.
    joint_gate_spans : list of list of (float, float) or None
        Per joint, its own suppressed spans (per-joint gates only), s.
    gate_applies_to : tuple of str
        Criteria the gate suppresses (empty without a gate).
    gate_closed_factor : ndarray, shape (n,)
        Threshold factor per joint of those criteria while the gate is
        closed (``inf``: suppressed); the thresholds above include it.
    labels : list of dict
        Label rows (``start``, ``end``, ``detected``, ``delay_ms``, extras);
        empty for a collision-free log; None for an unlabeled log.
    events : list of dict
        Detector events (``t``, ``joints``, ``signal``, ``peak``, ``link``)
        with ``false_alarm`` added (None when unlabeled); drive saturation
        events are not among them (:attr:`saturation_spans`).
    metrics : LogMetrics or None
    windows : list of Window
        Zoom windows (collisions, false alarms), capped per kind.
    zoom_counts : dict
        Kind -> (shown, total).
    phase_windows : dict
        Motion phase -> Window (for Fig. 9), phases found in this log.
    has_target : bool
    quiet_peak : dict
        Signal kind -> (n,) largest ``|signal|`` outside label windows (plus
        tolerance) and after the first second (observer start-up): the
        lowest fixed threshold without a false alarm on this log.
    link_windows : list of Window
        Collision windows for Fig. 8, chosen by the labels' ``link`` column
        (end effector: the last link; behind joint 4: link 2), up to
        :data:`MAX_LINK_WINDOWS` each, whatever the zoom cap.
    saturation_spans : list of (float, float)
        Drive saturation events (``t``, ``t_end``), s: every criterion suppressed.
    """

    path: Path
    joint_names: tuple[str, ...]
    t_first: float
    t_last: float
    detector_kind: str
    criteria: tuple[str, ...]
    overview_t: dict[str, np.ndarray]
    overview: dict[str, np.ndarray]
    thresholds: dict[str, Any]
    gate_spans: list[tuple[float, float]]
    joint_gate_spans: list[list[tuple[float, float]]] | None
    gate_applies_to: tuple[str, ...]
    labels: list[dict] | None
    events: list[dict]
    metrics: Any
    windows: list[Window] = field(default_factory=list)
    zoom_counts: dict[str, tuple[int, int]] = field(default_factory=dict)
    phase_windows: dict[str, Window] = field(default_factory=dict)
    has_target: bool = False
    gate_closed_factor: np.ndarray = field(default_factory=lambda: np.array([np.inf]))
    quiet_peak: dict[str, np.ndarray] = field(default_factory=dict)
    link_windows: list[Window] = field(default_factory=list)
    saturation_spans: list[tuple[float, float]] = field(default_factory=list)

    @property
    def name(self) -> str:
        """Log stem, for titles and file names."""
        return self.path.stem

    @property
    def duration_s(self) -> float:
        """Log duration, s."""
        return self.t_last - self.t_first

    @property
    def labeled(self) -> bool:
        """Whether the log has a labels sidecar."""
        return self.labels is not None


def windows_mask(t: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """True where ``start_i <= t <= end_i`` for some window i; O(N + W log N) for thousands of windows.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Increasing sample times, s.
    start, end : ndarray, shape (W,)
        Window bounds, s.
    """
    t = np.asarray(t, dtype=np.float64)
    depth = np.zeros(t.size + 1, dtype=np.int64)
    a = np.searchsorted(t, np.asarray(start, dtype=np.float64), side="left")
    b = np.searchsorted(t, np.asarray(end, dtype=np.float64), side="right")
    np.add.at(depth, a, 1)
    np.add.at(depth, b, -1)
    return np.cumsum(depth[:-1]) > 0


def display_signals(terms, signals, config) -> dict[str, np.ndarray]:
    """Every signal a page shows: the detector's own plus r and r' for context.

    A ``residual`` detector has no rate residual and a ``torque`` detector
    no observer at all; they are computed here with the detector's gains and
    rate filter so every log page has the same columns.

    Returns
    -------
    dict
        ``residual`` (N m), ``rate`` (N m/s), optionally ``torque`` (N m)
        and ``velocity_error`` (rad/s), each (N, n).
    """
    from arcollide.detect import filters
    from arcollide.detect.pipeline import observer_input_for

    out: dict[str, np.ndarray] = {}
    residual, rate = signals.residual, signals.rate
    if residual is None or rate is None:
        gains = config.per_joint("[observer] gain", config.gain, terms.joint_names, terms.where)
        u = observer_input_for(terms, config)
        residual, rate = filters.observer_and_rate(terms.t, terms.p, u, gains,
                                                   config.rate_filters(terms.joint_names, terms.where),
                                                   order=config.rate_order)
    if signals.torque_error is not None:
        out["torque"] = signals.torque_error
    # drawn against the residual's thresholds: the residual as its criterion watches it
    out["residual"] = residual if signals.residual_criterion is None else signals.residual_criterion
    out["rate"] = rate
    if signals.velocity_error is not None:
        out["velocity_error"] = signals.velocity_error
    return out


def _slice_window(t, shown, thresholds, suppressed, lo, hi, title, kind, label=None, center=0.0,
                  extra: dict | None = None) -> Window:
    a = int(np.searchsorted(t, lo, side="left"))
    b = int(np.searchsorted(t, hi, side="right"))
    sl = slice(a, max(b, a + 1))
    sig = {k: v[sl] for k, v in shown.items()}
    for k, v in (extra or {}).items():
        if v is not None:
            sig[k] = v[sl]
    thr = {k: _threshold_rows(v, sl) for k, v in thresholds.items()}
    return Window(title, kind, t[sl].copy(), sig, thr, suppressed[sl], label, center)


def _threshold_rows(threshold, sl: slice) -> np.ndarray:
    """Rows ``sl`` of a threshold: constant (n,) stays (n,); time-varying -> (rows, n).

    Time-varying thresholds may be arrays or lazy series
    (:func:`arcollide.detect.events.threshold_rows` evaluates both).
    """
    from arcollide.detect.events import threshold_rows

    if isinstance(threshold, np.ndarray) and threshold.ndim == 1:
        return threshold
    return np.asarray(threshold_rows(threshold, sl))


def _label_title(i: int, row: dict, joint_names) -> str:
    parts = [f"collision {i + 1}"]
    link = row.get("link")
    if link is not None:
        link = int(link)
        name = joint_names[link] if 0 <= link < len(joint_names) else str(link)
        parts.append(f"link {link} (moved by {name})")
    tau = row.get("peak_tau_ext")
    if tau is not None:
        parts.append(f"peak tau_ext {float(tau):.3g} N m")
    elif row.get("peak_force") is not None:
        parts.append(f"peak force {float(row['peak_force']):.3g} N")
    parts.append("detected" if row.get("detected") else "MISSED")
    if row.get("delay_ms") is not None:
        parts[-1] += f" after {row['delay_ms']:.0f} ms"
    return ", ".join(parts)


def motion_events(t: np.ndarray, dq_ref: np.ndarray) -> dict[str, float]:
    """First time of a start, stop, acceleration and reversal of the target motion, s.

    Phases come from :func:`arcollide.logs.phases.motion_phases` on the
    target velocity (target acceleration by backward difference). ``start``
    is a standstill -> moving change, ``stop`` moving -> standstill,
    ``acceleration`` the middle of an accelerating stretch that does not
    begin at a standstill (speeding up while already moving) and lies more
    than two windows from every start and reversal, or, if the log has none,
    under the key ``acceleration_fallback``, the accelerating stretch
    farthest from them; ``reversal`` the middle of a reversal stretch.

    Returns
    -------
    dict
        Phase name -> time in s; phases the log does not contain are absent.
    """
    from arcollide.detect.filters import derivative
    from arcollide.logs.phases import PHASES, motion_phases

    if t.size < 3:
        return {}
    phase = motion_phases(t, dq_ref, derivative(t, dq_ref))
    still = phase == PHASES.index("standstill")
    out: dict[str, float] = {}
    ch = np.flatnonzero(still[1:] != still[:-1]) + 1
    starts = [k for k in ch if not still[k]]
    stops = [k for k in ch if still[k]]
    margin = PHASE_WINDOW_S
    # skip transitions too close to either end of the log to show a full window
    ok = lambda k: t[k] - t[0] > margin and t[-1] - t[k] > margin  # noqa: E731
    for name, ks in (("start", starts), ("stop", stops)):
        good = [k for k in ks if ok(k)]
        if good:
            out[name] = float(t[good[0]])
    stretches = {}
    for name in ("accelerating", "reversal"):
        m = (phase == PHASES.index(name)).astype(np.int8)
        d = np.diff(m, prepend=0, append=0)
        stretches[name] = list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))
    rev = [(a + b) // 2 for a, b in stretches["reversal"] if ok((a + b) // 2)]
    if rev:
        out["reversal"] = float(t[rev[0]])
    # an acceleration that is neither a start nor a reversal: speeding up
    # while already moving, away (two windows) from any reversal
    taken = [float(t[k]) for k in rev] + [float(t[k]) for k in starts]
    far = lambda k: all(abs(t[k] - x) > 2 * margin for x in taken)  # noqa: E731
    acc = [(a, b) for a, b in stretches["accelerating"] if ok((a + b) // 2)]
    moving = [(a + b) // 2 for a, b in acc if a > 0 and not still[a - 1] and far((a + b) // 2)]
    if moving:
        out["acceleration"] = float(t[moving[0]])
    elif acc:
        # no clean one: the accelerating stretch farthest from any start or
        # reversal, under its own key so another log's clean one wins
        mids = [(a + b) // 2 for a, b in acc]
        dist = [min((abs(t[k] - x) for x in taken), default=np.inf) for k in mids]
        out["acceleration_fallback"] = float(t[mids[int(np.argmax(dist))]])
    return out


def analyse_log(path, model, friction, config, tolerance: float = 0.1, n_buckets: int = DEFAULT_BUCKETS,
                max_zooms: int = MAX_ZOOMS_PER_KIND) -> LogData:
    """Run the detector on one log file and keep what the report draws.

    Parameters
    ----------
    path : Path
        Log file (labels sidecar beside it, optional).
    model, friction, config
        RobotModel, FrictionSet and DetectorConfig.
    tolerance : float
        Matching tolerance after a label's end, s (as ``evaluate``).
    n_buckets : int
        Min/max buckets of the overview signals.
    max_zooms : int
        Zoom windows kept per kind (collisions, false alarms).

    Raises
    ------
    ArcollideError
        Unreadable log or labels, joints that do not match, a detector the
        log cannot serve (as ``arcollide detect``).
    """
    from arcollide.detect.metrics import evaluate_log, label_table, match_events
    from arcollide.detect.pipeline import criteria_of, detect_log
    from arcollide.detect.saturation import SIGNAL, collision_events
    from arcollide.logs import read_labels, read_log

    path = Path(path)
    log = read_log(path, robot=model)
    labels = read_labels(path)
    table = None
    if labels is not None:
        table = label_table(labels)
        table.check_within(float(log.t[0]), float(log.t[-1]), str(path))
    result = detect_log(log, model, friction, config)
    terms, signals = result.terms, result.signals
    t = terms.t
    shown = display_signals(terms, signals, config)
    suppressed = signals.suppressed
    sup_any = suppressed if suppressed.ndim == 1 else suppressed.any(axis=1)

    overview_t, overview = {}, {}
    for k, v in shown.items():
        overview_t[k], overview[k] = minmax_decimate(t, v, n_buckets)
    # a soft gate raises the gated criteria's thresholds where it is closed: show them so
    effective = dict(signals.thresholds)
    closed = config.closed_factors(terms.joint_names)
    if np.any(np.isfinite(closed)):
        for c in criteria_of(signals, config):
            if c.suppressed is not None:
                full = _threshold_rows(c.threshold, slice(None))
                effective[c.name] = full * c.closed_scale(slice(None), (t.size, full.shape[-1]))
    thresholds: dict[str, Any] = {}
    for k, v in effective.items():
        full = _threshold_rows(v, slice(None))
        thresholds[k] = full if full.ndim == 1 else minmax_decimate(t, full, n_buckets)
    pixel = (t[-1] - t[0]) / max(n_buckets, 1)
    gate_spans = mask_spans(t, sup_any, min_gap_s=pixel) if config.gate.kind != "none" else []
    # a per-joint gate suppresses each joint on its own: its rows show their own spans
    joint_gate_spans = ([mask_spans(t, suppressed[:, j], min_gap_s=pixel) for j in range(suppressed.shape[1])]
                        if config.gate.kind != "none" and suppressed.ndim == 2 else None)

    events = sorted(collision_events(result.events), key=lambda e: e["t"])
    saturation_spans = [(e["t"], e["t_end"]) for e in result.events if e["signal"] == SIGNAL]
    metrics = None
    rows: list[dict] | None = None
    if table is not None:
        times = np.array([e["t"] for e in events])
        metrics = evaluate_log(times, table, float(t[0]), float(t[-1]), tolerance, suppressed=suppressed,
                               saturated=signals.saturated)
        rows = metrics.labels
        _, _, fa = match_events(times, table.start, table.end, tolerance)
        for e, f in zip(events, fa):
            e["false_alarm"] = bool(f)
    else:
        for e in events:
            e["false_alarm"] = None

    quiet = t >= t[0] + max(float(config.settle_s), 0.0)  # the detector's own start-up rule
    if table is not None:
        quiet &= ~windows_mask(t, table.start, table.end + tolerance)
    quiet_peak = {k: (np.abs(v[quiet]).max(axis=0) if quiet.any() else np.full(v.shape[1], np.nan))
                  for k, v in shown.items()}

    extra = {"dq_ref": terms.dq_ref, "dq": terms.dq}
    windows: list[Window] = []
    counts: dict[str, tuple[int, int]] = {}
    if rows:
        for i, row in enumerate(rows[:max_zooms]):
            windows.append(_slice_window(
                t, shown, effective, suppressed, row["start"] - ZOOM_BEFORE_S,
                row["end"] + ZOOM_AFTER_S, _label_title(i, row, terms.joint_names), "collision",
                label=dict(row, index=i), center=row["start"], extra=extra))
        counts["collision"] = (min(len(rows), max_zooms), len(rows))
    link_windows: list[Window] = []
    if rows:
        by_index = {w.label["index"]: w for w in windows}
        last = len(terms.joint_names) - 1
        for wanted in (last, 2):
            picked = [i for i, r in enumerate(rows) if r.get("link") is not None and int(r["link"]) == wanted]
            for i in picked[:MAX_LINK_WINDOWS]:
                row = rows[i]
                w = by_index.get(i) or _slice_window(
                    t, shown, effective, suppressed, row["start"] - ZOOM_BEFORE_S,
                    row["end"] + ZOOM_AFTER_S, _label_title(i, row, terms.joint_names), "collision",
                    label=dict(row, index=i), center=row["start"], extra=extra)
                link_windows.append(w)
    fas = [e for e in events if e.get("false_alarm")]
    for i, e in enumerate(fas[:max_zooms]):
        title = (f"false alarm {i + 1} at {e['t']:.3f} s: {e['signal']} on {', '.join(e['joints'])}, "
                 f"peak {e['peak']:.3g}")
        windows.append(_slice_window(t, shown, effective, suppressed, e["t"] - 2 * ZOOM_BEFORE_S,
                                     e["t"] + ZOOM_AFTER_S, title, "false_alarm", center=e["t"], extra=extra))
    if table is not None:
        counts["false_alarm"] = (min(len(fas), max_zooms), len(fas))

    phase_windows: dict[str, Window] = {}
    if terms.dq_ref is not None:
        for name, tc in motion_events(t, terms.dq_ref).items():
            phase_windows[name] = _slice_window(
                t, shown, effective, suppressed, tc - PHASE_WINDOW_S, tc + PHASE_WINDOW_S,
                f"{name} at {tc:.2f} s", name, center=tc, extra=extra)
            inside = bool(rows) and any(r["start"] - 0.5 <= tc <= r["end"] + 0.5 for r in rows)
            phase_windows[name].label = {"near_collision": bool(inside)}

    return LogData(
        path=path, joint_names=terms.joint_names, t_first=float(t[0]), t_last=float(t[-1]),
        detector_kind=config.kind, criteria=tuple(config.criteria), overview_t=overview_t, overview=overview,
        thresholds=thresholds, gate_spans=gate_spans, joint_gate_spans=joint_gate_spans,
        gate_applies_to=tuple(config.gated_criteria), gate_closed_factor=closed,
        labels=rows, events=events, metrics=metrics, windows=windows, zoom_counts=counts,
        phase_windows=phase_windows, has_target=terms.dq_ref is not None, quiet_peak=quiet_peak,
        link_windows=link_windows, saturation_spans=saturation_spans,
    )
