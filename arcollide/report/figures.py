"""Report figures drawn from :class:`~arcollide.report.logdata.LogData`.

Each function returns one matplotlib Figure (one report page / one PNG).
Layout of a log page: one row per joint, one column per signal (residual r,
rate r', velocity error e), every axis on one shared time axis; label
windows shaded gold, gate windows grey, thresholds as red dashed lines,
detections as vertical lines (green: matches a label, red: false alarm).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from arcollide.report import style
from arcollide.report.decimate import mask_spans
from arcollide.report.logdata import LogData, Window

COLUMNS = ("residual", "rate", "velocity_error")


def _columns(data_signals: dict, kind: str) -> list[str]:
    cols = [c for c in COLUMNS if c in data_signals or c == "velocity_error"]
    if "torque" in data_signals:
        cols = ["torque"] + cols
    return cols


def _threshold_line(ax: Axes, thr, j: int, t_span: tuple[float, float], label: str | None) -> None:
    """Draw +/- threshold of joint j: constant (n,) or decimated (times, values)."""
    if isinstance(thr, tuple):
        tt, vv = thr
        if not np.isfinite(vv[:, j]).any():
            _unwatched(ax)
            return
        tt = tt[:, j] if tt.ndim == 2 else tt
        ax.plot(tt, vv[:, j], color=style.THRESHOLD_COLOR, ls="--", lw=0.9, label=label)
        ax.plot(tt, -vv[:, j], color=style.THRESHOLD_COLOR, ls="--", lw=0.9)
    else:
        arr = np.asarray(thr)
        if arr.ndim == 2:  # full-resolution time-varying threshold (zoom windows)
            return
        v = float(arr[j])
        if not np.isfinite(v):
            _unwatched(ax)
            return
        ax.axhline(v, color=style.THRESHOLD_COLOR, ls="--", lw=0.9, label=label)
        ax.axhline(-v, color=style.THRESHOLD_COLOR, ls="--", lw=0.9)


def _unwatched(ax: Axes) -> None:
    """Say so on the axes of a joint whose threshold is off (inf: no training collision reached it)."""
    ax.text(0.99, 0.95, "threshold off", transform=ax.transAxes, ha="right", va="top", fontsize=7,
            color=style.THRESHOLD_COLOR)


def _fit_ylim(ax: Axes, y: np.ndarray, thr) -> None:
    """Keep the signal readable under a time-varying threshold that rises far above it.

    ``thr`` is ``(times, values)`` of one joint's threshold (constant
    thresholds: pass None, nothing to do).

    The y-range covers the signal and the threshold's lowest level (its
    constant part); higher threshold values run off the axis instead of
    squashing the signal into a flat line.
    """
    if thr is None:
        return
    col = np.asarray(thr[1] if isinstance(thr, tuple) else thr, dtype=np.float64)
    if not np.isfinite(col).any():  # empty, or a joint whose threshold is off
        return
    low = float(np.nanmin(col))
    peak = float(np.nanmax(np.abs(y))) if y.size else 0.0
    lim = 1.25 * max(peak, low)
    if np.isfinite(lim) and lim > 0 and float(np.nanmax(col)) > lim:
        ax.set_ylim(-lim, lim)


def _event_lines(ax: Axes, events: Sequence[dict], joint: str | None = None) -> None:
    """Detections as vertical lines: green = matches a label, red = false alarm, blue = unlabelled.

    Solid and thicker on the axes of a joint that crossed its threshold,
    dotted elsewhere. One LineCollection per style, so a log with thousands
    of detections still draws in a fraction of a second.
    """
    groups: dict[tuple[str, bool], list[float]] = {}
    for e in events:
        fa = e.get("false_alarm")
        color = style.FALSE_ALARM_COLOR if fa else (style.HIT_COLOR if fa is False else "tab:blue")
        fired_here = joint is None or joint in e["joints"]
        groups.setdefault((color, fired_here), []).append(float(e["t"]))
    for (color, here), xs in groups.items():
        ax.vlines(xs, 0, 1, transform=ax.get_xaxis_transform(), colors=color, linewidths=1.4 if here else 0.7,
                  linestyles="solid" if here else "dotted", alpha=0.9, zorder=3)


def _label_spans(labels, min_gap_s: float = 0.0) -> list[tuple[float, float]]:
    """Label windows (s); windows closer than ``min_gap_s`` merge (one pixel apart on a long axis)."""
    spans = sorted((float(r["start"]), float(r["end"])) for r in (labels or []))
    if min_gap_s <= 0 or len(spans) < 2:
        return spans
    out = [list(spans[0])]
    for a, b in spans[1:]:
        if a - out[-1][1] < min_gap_s:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def _gate_label(closed_factor) -> str:
    """Legend text of a gate span: suppressed (hard gate) or thresholds raised (soft gate)."""
    return ("gate: detection suppressed" if np.all(np.isinf(closed_factor))
            else "gate closed: thresholds raised (soft gate)")


def _legend_handles(has_gate: bool, labeled: bool, has_fa: bool, closed_factor=np.inf,
                    has_saturation: bool = False) -> list:
    handles = [Line2D([], [], color=style.THRESHOLD_COLOR, ls="--",
                      label="threshold (+/-; where it rises with target acceleration it may leave the axis)")]
    if labeled:
        handles.append(Patch(color=style.LABEL_COLOR, alpha=0.5, label="labelled collision"))
        handles.append(Patch(color=style.MISSED_COLOR, alpha=0.5, label="labelled collision, missed"))
    if has_gate:
        handles.append(Patch(color=style.GATE_COLOR, alpha=0.35, label=_gate_label(closed_factor)))
    if has_saturation:
        handles.append(Patch(color=style.SATURATION_COLOR, alpha=0.3,
                             label="drive at its torque limit: every criterion suppressed"))
    handles.append(Line2D([], [], color=style.HIT_COLOR, lw=1.4, label="detection (matches a label)"))
    if has_fa or not labeled:
        handles.append(Line2D([], [], color=style.FALSE_ALARM_COLOR if labeled else "tab:blue", lw=1.4,
                              label="false alarm" if labeled else "detection (log unlabelled)"))
    return handles


def _column_title(col: str, criteria: Sequence[str], applies_to: Sequence[str]) -> str:
    name = style.signal_axis_label(col)
    if col in criteria:
        extra = " (detector criterion, gated)" if col in applies_to else " (detector criterion)"
    elif col == "velocity_error":
        extra = " (gate input)" if applies_to else " (shown for context, no gate)"
    else:
        extra = " (shown for context, not thresholded)"
    return name + extra


def log_page(data: LogData, title_prefix: str = "") -> Figure:
    """One log, all joints: r, r' and e with thresholds, labels, gate and detections."""
    cols = _columns(data.overview, data.detector_kind)
    n = len(data.joint_names)
    fig = style.new_figure(style.PAGE_LANDSCAPE, layout=None)
    axes = fig.subplots(n, len(cols), sharex=True, squeeze=False)
    style.grid_margins(fig)
    span = (data.t_first, data.t_last)
    min_w = (span[1] - span[0]) / 1500.0
    labels = _label_spans(data.labels, min_w)
    missed = _label_spans([r for r in data.labels or [] if not r.get("detected")], min_w)
    has_gate = bool(data.gate_spans)
    for j, joint in enumerate(data.joint_names):
        for c, col in enumerate(cols):
            ax = axes[j, c]
            style.shade_spans(ax, labels, style.LABEL_COLOR, 0.5, min_width=min_w)
            style.shade_spans(ax, missed, style.MISSED_COLOR, 0.5, min_width=min_w, zorder=0.6)
            if col == "velocity_error" or col in data.gate_applies_to:
                spans = data.gate_spans if data.joint_gate_spans is None else data.joint_gate_spans[j]
                style.shade_spans(ax, spans, style.GATE_COLOR, 0.35 if col == "velocity_error" else 0.18,
                                  min_width=min_w)
            if col in data.criteria:
                style.shade_spans(ax, data.saturation_spans, style.SATURATION_COLOR, 0.3, min_width=min_w)
            if col not in data.overview:
                ax.text(0.5, 0.5, "no target velocity in the log", transform=ax.transAxes, ha="center",
                        va="center", color="0.4")
            else:
                tt = data.overview_t[col][:, j]
                ax.plot(tt, data.overview[col][:, j], color=style.joint_color(j), lw=0.8)
                if col in data.thresholds:
                    _threshold_line(ax, data.thresholds[col], j, span, None)
                    thr = data.thresholds[col]
                    _fit_ylim(ax, data.overview[col][:, j],
                              (thr[0], thr[1][:, j]) if isinstance(thr, tuple) else None)
            _event_lines(ax, data.events, joint if col in data.criteria else None)
            if j == 0:
                ax.set_title(_column_title(col, data.criteria, data.gate_applies_to))
            if c == 0:
                ax.set_ylabel(f"{joint}\n[{style.SIGNAL_LABELS[col][1]}]", color=style.joint_color(j))
            else:
                ax.set_ylabel(f"[{style.SIGNAL_LABELS[col][1]}]")
            if j == n - 1:
                ax.set_xlabel("time [s]")
    axes[0, 0].set_xlim(*span)
    fa = sum(1 for e in data.events if e.get("false_alarm"))
    fig.legend(handles=_legend_handles(has_gate, data.labeled, fa > 0, data.gate_closed_factor,
                                       bool(data.saturation_spans)), loc="lower center", ncol=6, frameon=False)
    fig.suptitle(f"{title_prefix}{data.name}: {data.duration_s:.1f} s, {len(data.events)} detections"
                 + (f", {len(data.saturation_spans)} drive saturation episodes" if data.saturation_spans else "")
                 + (f", {data.metrics.detected}/{data.metrics.collisions} collisions found, {fa} false alarms"
                    if data.metrics is not None else " (unlabelled log)")
                 + f"  [{data.path}]", fontsize=12)
    return fig


def _window_axes(ax: Axes, w: Window, col: str, j: int, events: Sequence[dict], joint: str,
                 criteria: Sequence[str], applies_to: Sequence[str], labels, missed=()) -> None:
    t = w.t
    style.shade_spans(ax, labels, style.LABEL_COLOR, 0.5)
    style.shade_spans(ax, list(missed), style.MISSED_COLOR, 0.5, zorder=0.6)
    sup = w.suppressed if w.suppressed.ndim == 1 else w.suppressed[:, j]
    if col == "velocity_error" or col in applies_to:
        style.shade_spans(ax, mask_spans(t, sup), style.GATE_COLOR, 0.35 if col == "velocity_error" else 0.18)
    if col not in w.signals:
        ax.text(0.5, 0.5, "no target velocity", transform=ax.transAxes, ha="center", va="center", color="0.4")
        return
    ax.plot(t, w.signals[col][:, j], color=style.joint_color(j), lw=1.0)
    thr = w.thresholds.get(col)
    if thr is not None:
        if not np.isfinite(thr[j] if thr.ndim == 1 else thr[:, j]).any():
            _unwatched(ax)
        elif thr.ndim == 1:
            ax.axhline(thr[j], color=style.THRESHOLD_COLOR, ls="--", lw=0.9)
            ax.axhline(-thr[j], color=style.THRESHOLD_COLOR, ls="--", lw=0.9)
        else:
            ax.plot(t, thr[:, j], color=style.THRESHOLD_COLOR, ls="--", lw=0.9)
            ax.plot(t, -thr[:, j], color=style.THRESHOLD_COLOR, ls="--", lw=0.9)
            _fit_ylim(ax, w.signals[col][:, j], (t, thr[:, j]))
    inside = [e for e in events if t[0] <= e["t"] <= t[-1]]
    _event_lines(ax, inside, joint if col in criteria else None)


def zoom_page(data: LogData, w: Window, note: str = "") -> Figure:
    """Full-resolution zoom around one collision or false alarm: all joints, r, r', e."""
    cols = _columns(w.signals, data.detector_kind)
    n = len(data.joint_names)
    fig = style.new_figure(style.PAGE_LANDSCAPE, layout=None)
    axes = fig.subplots(n, len(cols), sharex=True, squeeze=False)
    style.grid_margins(fig, top=0.905 if note else 0.93)
    labels = [s for s in _label_spans(data.labels) if s[1] >= w.t[0] and s[0] <= w.t[-1]]
    missed = [s for s in _label_spans([r for r in data.labels or [] if not r.get("detected")])
              if s[1] >= w.t[0] and s[0] <= w.t[-1]]
    for j, joint in enumerate(data.joint_names):
        for c, col in enumerate(cols):
            ax = axes[j, c]
            _window_axes(ax, w, col, j, data.events, joint, data.criteria, data.gate_applies_to, labels, missed)
            if j == 0:
                ax.set_title(_column_title(col, data.criteria, data.gate_applies_to))
            ax.set_ylabel((f"{joint}\n" if c == 0 else "") + f"[{style.SIGNAL_LABELS[col][1]}]",
                          color=style.joint_color(j) if c == 0 else "black")
            if j == n - 1:
                ax.set_xlabel("time [s]")
    axes[0, 0].set_xlim(float(w.t[0]), float(w.t[-1]))
    has_gate = bool(w.suppressed.any())
    fa = any(e.get("false_alarm") for e in data.events if w.t[0] <= e["t"] <= w.t[-1])
    fig.legend(handles=_legend_handles(has_gate, data.labeled, fa, data.gate_closed_factor), loc="lower center", ncol=6,
               frameon=False)
    fig.suptitle(f"{data.name}: {w.title}" + (f"\n{note}" if note else ""), fontsize=12)
    return fig


def _pick_joint(names: Sequence[str], number: int) -> int:
    """Index of the joint the paper calls ``joint<number>``: by name if present, else by position."""
    for i, name in enumerate(names):
        digits = "".join(ch for ch in name if ch.isdigit())
        if digits and int(digits) == number:
            return i
    return min(number - 1, len(names) - 1)


def _first_collision_log(logs: Sequence[LogData]) -> LogData:
    for d in logs:
        if d.labels:
            return d
    return logs[0]


def fig_single_joint(logs: Sequence[LogData], signal: str, figure: str, joint_number: int = 3) -> Figure:
    """Paper Fig. 1 (``residual``) or Fig. 2 (``rate``): one joint over a collision log.

    The threshold is the detector's own when it thresholds this signal;
    otherwise the smallest *fixed* threshold that gives no false alarm on
    this log (its largest collision-free ``|signal|``), which is what the
    paper's Fig. 1 argues about.
    """
    data = _first_collision_log(logs)
    j = _pick_joint(data.joint_names, joint_number)
    joint = data.joint_names[j]
    fig = style.new_figure(style.PAGE_WIDE)
    ax = fig.subplots()
    min_w = data.duration_s / 1500.0
    labels = _label_spans(data.labels, min_w)
    style.shade_spans(ax, labels, style.LABEL_COLOR, 0.5, label="labelled collision", min_width=min_w)
    missed = _label_spans([r for r in data.labels or [] if not r.get("detected")], min_w)
    style.shade_spans(ax, missed, style.MISSED_COLOR, 0.5, label="labelled collision, missed", min_width=min_w,
                      zorder=0.6)
    if signal in data.gate_applies_to and signal in data.criteria:
        spans = data.gate_spans if data.joint_gate_spans is None else data.joint_gate_spans[j]
        style.shade_spans(ax, spans, style.GATE_COLOR, 0.2, label=_gate_label(data.gate_closed_factor),
                          min_width=min_w)
    name, unit = style.SIGNAL_LABELS[signal]
    ax.plot(data.overview_t[signal][:, j], data.overview[signal][:, j], color=style.joint_color(j), lw=0.9,
            label=f"{name} of {joint}")
    if signal in data.thresholds:
        _threshold_line(ax, data.thresholds[signal], j, (data.t_first, data.t_last), "detector threshold")
        what = "the detector's threshold"
    else:
        v = float(data.quiet_peak[signal][j])
        ax.axhline(v, color=style.THRESHOLD_COLOR, ls="--", lw=1.0,
                   label=f"fixed threshold {v:.3g} {unit}: largest collision-free |{name.split()[-1]}|")
        ax.axhline(-v, color=style.THRESHOLD_COLOR, ls="--", lw=1.0)
        what = "the lowest fixed threshold without a false alarm on this log"
    for fa, color, kind in ((False, style.HIT_COLOR, "detection"), (True, style.FALSE_ALARM_COLOR, "false alarm")):
        xs = [e["t"] for e in data.events
              if joint in e["joints"] and e["signal"] == signal and bool(e.get("false_alarm")) == fa]
        if xs:
            ax.plot(xs, np.zeros(len(xs)), marker="v", color=color, ms=8, ls="none", zorder=4,
                    label=f"{kind} by {name.split()[-1]} on {joint}")
    thr = data.thresholds.get(signal)
    if isinstance(thr, tuple):
        _fit_ylim(ax, data.overview[signal][:, j], (thr[0], thr[1][:, j]))
    ax.set_xlim(data.t_first, data.t_last)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{name} of {joint} [{unit}]")
    ax.legend(loc="upper right", ncol=2)
    paper = {"residual": "Momentum residual r of joint 3", "rate": "Change rate of the momentum residual r of joint 3"}
    ax.set_title(f"{figure}: {paper[signal]} ({joint}), log {data.name}, against {what}")
    return fig


def pick_fig8_collisions(logs: Sequence[LogData], n_end_effector: int = 2) -> list[tuple[LogData, Window]]:
    """Collisions for Fig. 8: at the end effector and behind joint 4, from the labels' link column.

    ``link`` is 0-based (the body moved by joint ``link + 1``): the end
    effector is the last link; "behind joint 4" is link 2, the forearm whose
    far end carries joint 4 (the simulator's ``behind_joint_4`` site, the
    paper's collision 3). Detected collisions are preferred, then larger
    peak torque.
    """
    ee, behind = [], []
    for d in logs:
        last = len(d.joint_names) - 1
        for w in d.link_windows:
            if w.kind != "collision" or w.label is None or w.label.get("link") is None:
                continue
            link = int(w.label["link"])
            key = (not w.label.get("detected"), -float(w.label.get("peak_tau_ext") or 0.0))
            if link == last:
                ee.append((key, d, w))
            elif link == 2:
                behind.append((key, d, w))
    ee.sort(key=lambda x: x[0])
    behind.sort(key=lambda x: x[0])
    out = [(d, w) for _, d, w in ee[:n_end_effector]] + [(d, w) for _, d, w in behind[:1]]
    return out


def fig08(logs: Sequence[LogData], signal: str = "residual") -> Figure:
    """Paper Fig. 8: joints 2-5 around end-effector collisions and one behind joint 4.

    A contact on link k shows in the residuals of joints 1..k+1 and not
    beyond (the Jacobian of a point on link k has no column for later
    joints): an end-effector collision moves joint 5, one behind joint 4 does not.
    """
    picks = pick_fig8_collisions(logs)
    fig = style.new_figure(style.PAGE_LANDSCAPE, layout=None)
    if not picks:
        ax = fig.subplots()
        ax.axis("off")
        ax.text(0.5, 0.5, "Fig. 8: no labelled collision with link = end effector or link 2 (behind joint 4)\n"
                "among the report's logs", ha="center", va="center", fontsize=12)
        return fig
    names = picks[0][0].joint_names
    rows = [_pick_joint(names, k) for k in (2, 3, 4, 5)]
    axes = fig.subplots(len(rows), len(picks), squeeze=False, sharex="col")
    style.grid_margins(fig, top=0.89, wspace=0.2, hspace=0.12)
    name, unit = style.SIGNAL_LABELS[signal]
    for c, (d, w) in enumerate(picks):
        link = int(w.label["link"])
        where = "end effector" if link == len(d.joint_names) - 1 else "behind joint 4"
        for r, j in enumerate(rows):
            ax = axes[r, c]
            _window_axes(ax, w, signal, j, d.events, d.joint_names[j], d.criteria, d.gate_applies_to,
                         [(w.label["start"], w.label["end"])])
            if r == 0:
                ax.set_title(f"{where} (link {link}), {d.name}\n{w.title.split(', ', 1)[1]}", fontsize=9)
            if c == 0:
                ax.set_ylabel(f"{d.joint_names[j]}\n{name} [{unit}]", color=style.joint_color(j))
            if r == len(rows) - 1:
                ax.set_xlabel("time [s]")
    fig.legend(handles=_legend_handles(False, True, False), loc="lower center", ncol=5, frameon=False)
    fig.suptitle(f"Fig. 8: observation results ({name}) of joints 2-5 for collisions at the end effector and "
                 "behind joint 4", fontsize=12)
    return fig


FIG9_PHASES = ("start", "stop", "acceleration", "reversal")


def pick_fig9_windows(logs: Sequence[LogData]) -> dict[str, tuple[LogData, Window]]:
    """One window per motion phase, preferring windows away from collisions."""
    out: dict[str, tuple[LogData, Window]] = {}
    for near in (False, True):
        for d in logs:
            for name, w in d.phase_windows.items():
                if name in out:
                    continue
                if bool(w.label and w.label.get("near_collision")) == near:
                    out[name] = (d, w)
    fallback = out.pop("acceleration_fallback", None)
    if "acceleration" not in out and fallback is not None:
        out["acceleration"] = fallback
    return out


def fig09(logs: Sequence[LogData], gate_threshold=None) -> Figure:
    """Paper Fig. 9: velocity error e = target - actual under start, stop, acceleration, reversal.

    Top row: target (dashed) and measured velocity of every joint; bottom
    row: the velocity error, with the gate threshold when the detector uses
    the velocity-error gate and the gate windows shaded.
    """
    picks = pick_fig9_windows(logs)
    fig = style.new_figure(style.PAGE_LANDSCAPE, layout=None)
    axes = fig.subplots(2, len(FIG9_PHASES), squeeze=False)
    style.grid_margins(fig, top=0.91, bottom=0.1, left=0.06, wspace=0.25, hspace=0.2)
    for c, phase in enumerate(FIG9_PHASES):
        top, bottom = axes[0, c], axes[1, c]
        if phase not in picks:
            for ax in (top, bottom):
                ax.text(0.5, 0.5, f"no {phase} in the logs", transform=ax.transAxes, ha="center", va="center")
            continue
        d, w = picks[phase]
        t = w.t - w.center
        style.shade_spans(bottom, mask_spans(t, w.suppressed if w.suppressed.ndim == 1 else w.suppressed.any(axis=1)),
                          style.GATE_COLOR, 0.3)
        for j, joint in enumerate(d.joint_names):
            col = style.joint_color(j)
            if "dq_ref" in w.signals:
                top.plot(t, w.signals["dq_ref"][:, j], color=col, ls="--", lw=1.0)
            top.plot(t, w.signals["dq"][:, j], color=col, lw=1.0, label=joint)
            if "velocity_error" in w.signals:
                bottom.plot(t, w.signals["velocity_error"][:, j], color=col, lw=1.0, label=joint)
        if gate_threshold is not None:
            thr = np.atleast_1d(gate_threshold)
            for j in range(len(d.joint_names)) if thr.size > 1 else [0]:
                v = float(thr[j] if thr.size > 1 else thr[0])
                bottom.axhline(v, color=style.THRESHOLD_COLOR if thr.size == 1 else style.joint_color(j),
                               ls="--", lw=0.9)
                bottom.axhline(-v, color=style.THRESHOLD_COLOR if thr.size == 1 else style.joint_color(j),
                               ls="--", lw=0.9)
        top.axvline(0, color="0.3", lw=0.8, ls=":")
        bottom.axvline(0, color="0.3", lw=0.8, ls=":")
        what = ""
        if phase == "reversal" and "dq_ref" in w.signals:
            ref = w.signals["dq_ref"]
            flips = [d.joint_names[j] for j in range(ref.shape[1])
                     if ref[:, j].max() > 1e-2 and ref[:, j].min() < -1e-2]
            if len(flips) > 3:
                what = f": {len(flips)} joints reverse"
            elif flips:
                what = f": {', '.join(flips)} reverse{'s' if len(flips) == 1 else ''}"
        if w.kind == "acceleration_fallback":
            what = " (near a start: no speed-up while moving in these logs)"
        top.set_title(f"{phase}{what}\n({d.name}, t = {w.center:.2f} s)")
        top.set_ylabel("velocity [rad/s]\n(dashed: target)")
        bottom.set_ylabel("e = target - actual [rad/s]")
        bottom.set_xlabel(f"time from the {phase} [s]")
    handles = [Line2D([], [], color=style.joint_color(j), label=name)
               for j, name in enumerate(logs[0].joint_names)]
    handles += [Line2D([], [], color="0.3", ls="--", label="target velocity"),
                Patch(color=style.GATE_COLOR, alpha=0.3, label=_gate_label(logs[0].gate_closed_factor))]
    if gate_threshold is not None:
        handles.append(Line2D([], [], color=style.THRESHOLD_COLOR, ls="--", label="gate threshold"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), frameon=False)
    fig.suptitle("Fig. 9: difference between target and actual velocity under start, stop, acceleration "
                 "and reversal", fontsize=12)
    return fig
