"""Summary pages: inputs and hashes, robot, friction, detector, metrics tables.

Text pages are drawn as monospaced blocks (a table that reads like the CLI's
output); long blocks continue on further pages.
"""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from arcollide.detect.config import PRESLIDING_MODES
from arcollide.friction.standstill import STICK_TRAVEL
from arcollide.detect.presliding import edge_warning
from arcollide.report import style

LINES_PER_PAGE = 68


@dataclass
class MetricRow:
    """One row of the metrics table.

    Attributes
    ----------
    name : str
        What was measured (``this detector``, ``ablation: residual``, ...).
    source : str
        Where the figures come from (``evaluated here on N logs``,
        ``tune summary, held-out`` ...).
    collisions, detected, false_alarms : int or None
    recall : float or None
    false_alarms_per_hour : float or None
    delay_median_ms, delay_p95_ms : float or None
    gated_fraction : float or None
        Share of the time the gate suppresses its criteria (averaged over joints).
    saturated_fraction : float or None
        Share of the time drive saturation suppresses every criterion (None:
        not checked, the model has no effort limits).
    """

    name: str
    source: str
    collisions: int | None = None
    detected: int | None = None
    false_alarms: int | None = None
    recall: float | None = None
    false_alarms_per_hour: float | None = None
    delay_median_ms: float | None = None
    delay_p95_ms: float | None = None
    gated_fraction: float | None = None
    saturated_fraction: float | None = None

    @classmethod
    def from_metrics(cls, name: str, source: str, m) -> MetricRow:
        """From a :class:`~arcollide.detect.metrics.LogMetrics`."""
        d = m.delay_ms()
        return cls(name, source, m.collisions, m.detected, m.false_alarms, m.recall, m.false_alarms_per_hour,
                   d["median"], d["p95"], m.gated_fraction, m.saturated_fraction)

    @classmethod
    def from_dict(cls, name: str, source: str, doc: Mapping[str, Any]) -> MetricRow:
        """From an ``evaluate --json``-style mapping (``recall``, ``false_alarms_per_hour``, ``delay_ms``)."""
        delay = doc.get("delay_ms") or {}
        if not isinstance(delay, Mapping):
            delay = {"median": delay}
        return cls(name, source, _int(doc.get("collisions")), _int(doc.get("detected")),
                   _int(doc.get("false_alarms")), _float(doc.get("recall")),
                   _float(doc.get("false_alarms_per_hour")), _float(delay.get("median")), _float(delay.get("p95")),
                   _float(doc.get("gated_fraction")), _float(doc.get("saturated_fraction")))

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        return dict(self.__dict__)


def _int(v) -> int | None:
    return None if v is None else int(v)


def _float(v) -> float | None:
    try:
        return None if v is None else float(v)
    except (TypeError, ValueError):
        return None


_METRIC_KEYS = ("recall", "false_alarms_per_hour", "delay_ms")
_SET_KEYS = ("training", "train", "cross_validation", "cross_validated", "cv", "validation",
             "holdout", "heldout", "held_out", "test", "evaluation")


def _metric_blocks(entry: Mapping[str, Any]) -> list[tuple[str, Mapping[str, Any]]]:
    """(set name, metrics mapping) pairs of one ablation entry, whatever nesting tune used."""
    if any(k in entry for k in _METRIC_KEYS):
        return [("", entry)]
    out = []
    for key in _SET_KEYS:
        sub = entry.get(key)
        if isinstance(sub, Mapping):
            sub = sub.get("totals", sub)
            if any(k in sub for k in _METRIC_KEYS):
                out.append((key, sub))
    return out


def selected_rows(doc: Mapping[str, Any] | None, source: str, name: str = "tune: selected") -> list[MetricRow]:
    """Rows of tune's selected detector per set (training, cross-validation, held-out)."""
    if not doc:
        return []
    block = doc.get("selected") if isinstance(doc.get("selected"), Mapping) else None
    if block is None:
        # a detector TOML's [training] table holds the sets at top level
        block = doc
    return [MetricRow.from_dict(name, f"{source}, {set_name}", m) for set_name, m in _metric_blocks(block)
            if set_name]


def ablation_rows(doc: Mapping[str, Any] | None, source: str) -> list[MetricRow]:
    """Metric rows of the ``ablation`` part of a tune summary (or a detector's ``[training]``).

    Accepts a list of entries (each with ``name``/``label``/``kind``) or a
    mapping name -> entry; an entry holds the metrics directly or per set
    (``heldout``, ``cv``, ``training``, ...), each becoming a row.
    """
    if not doc:
        return []
    abl = doc.get("ablation")
    if abl is None:
        return []
    items: list[tuple[str, Mapping[str, Any]]] = []
    if isinstance(abl, Mapping):
        items = [(str(k), v) for k, v in abl.items() if isinstance(v, Mapping)]
    elif isinstance(abl, Sequence):
        for i, v in enumerate(abl):
            if isinstance(v, Mapping):
                items.append((str(v.get("name") or v.get("family") or v.get("label") or v.get("kind")
                                  or f"row {i + 1}"), v))
    rows = []
    for name, entry in items:
        for set_name, block in _metric_blocks(entry):
            rows.append(MetricRow.from_dict(f"ablation: {name}", f"{source}{', ' + set_name if set_name else ''}", block))
    return rows


def _fmt(v, spec: str, none: str = "-") -> str:
    return none if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, spec)


def metrics_table(rows: Sequence[MetricRow]) -> list[str]:
    """The metrics table as aligned text lines."""
    # wide enough for the longest ablation row, "ablation: rate+residual, K, T per joint, second order"
    w = max([50] + [len(r.name) for r in rows])
    head = (f"{'':<{w}} {'detected':>9} {'recall':>7} {'false':>6} {'FA/hour':>8} "
            f"{'delay median':>13} {'p95':>7} {'gated':>6} {'drive':>6}  source")
    lines = [head, f"{'':<{w}} {'':>9} {'':>7} {'alarms':>6} {'':>8} {'[ms]':>13} {'[ms]':>7} {'[%]':>6} "
                   f"{'sat.%':>6}", "-" * (w + 100)]
    previous = None
    for r in rows:
        group = r.name.strip() if r.name.startswith(("ablation", "tune")) else "here"
        if previous is not None and group != previous:
            lines.append("")
        previous = group
        det = f"{r.detected}/{r.collisions}" if r.collisions is not None and r.detected is not None else "-"
        lines.append(
            f"{r.name:<{w}} {det:>9} {_fmt(r.recall, '.3f'):>7} {_fmt(r.false_alarms, 'd'):>6} "
            f"{_fmt(r.false_alarms_per_hour, '.2f'):>8} {_fmt(r.delay_median_ms, '.1f'):>13} "
            f"{_fmt(r.delay_p95_ms, '.1f'):>7} "
            f"{_fmt(None if r.gated_fraction is None else 100 * r.gated_fraction, '.0f'):>6} "
            f"{_fmt(None if r.saturated_fraction is None else 100 * r.saturated_fraction, '.1f'):>6}  {r.source}")
    return lines


def text_pages(title: str, lines: Sequence[str], lines_per_page: int = LINES_PER_PAGE,
               fontsize: float = 8.0) -> list[Figure]:
    """Monospaced text pages; a long block continues on the next page (titled 'continued')."""
    pages = []
    chunks = [lines[i:i + lines_per_page] for i in range(0, max(len(lines), 1), lines_per_page)] or [[]]
    for k, chunk in enumerate(chunks):
        fig = style.new_figure(style.PAGE_LANDSCAPE, layout=None)
        fig.text(0.02, 0.975, title + (f" (continued, {k + 1}/{len(chunks)})" if k else ""), fontsize=14,
                 weight="bold", va="top")
        fig.text(0.02, 0.935, "\n".join(chunk), family="monospace", fontsize=fontsize, va="top")
        pages.append(fig)
    return pages


def _per_joint_text(value, names, infinite: str = "inf") -> str:
    def number(v) -> str:
        return f"{float(v):.4g}" if np.isfinite(float(v)) else infinite

    if isinstance(value, Mapping):
        return ", ".join(f"{j} {number(value[j])}" for j in names if j in value)
    return f"{number(value)} (every joint)" if not isinstance(value, str) else value


def robot_lines(model) -> list[str]:
    """Robot model: joints, gear ratio, rotor inertia, torque limits, link masses."""
    lines = [f"model: {model.name}  ({model.where}), {model.n} joints"]
    lines.append(f"  {'joint':<10} {'gear':>7} {'rotor inertia':>14} {'tau_max':>8} {'link mass':>10}")
    lines.append(f"  {'':<10} {'ratio':>7} {'[kg m^2]':>14} {'[N m]':>8} {'[kg]':>10}")
    for i, name in enumerate(model.joint_names):
        lines.append(f"  {name:<10} {model.gear_ratio[i]:7.4g} {model.rotor_inertia[i]:14.4g} "
                     f"{model.tau_max[i]:8.4g} {model.masses[i]:10.4g}")
    return lines


def friction_lines(friction, names) -> list[str]:
    """Friction model per joint: name, parameters, fit RMS, speed range."""
    lines = []
    for name in names:
        jf = friction.joints.get(name)
        if jf is None:
            lines.append(f"  {name:<10} (no friction entry)")
            continue
        params = ", ".join(f"{k}={v:.4g}" for k, v in jf.params.items())
        lines.append(f"  {name:<10} {jf.model:<16} {params}")
        lines.append(f"  {'':<10} fit RMS {jf.rms:.3g} N m, {jf.n_levels} speeds, "
                     f"{jf.v_min:.3g}..{jf.v_max:.3g} rad/s, chosen by {jf.criterion}")
    return lines


def presliding_edge_lines(presliding, names) -> list[str]:
    """A warning per joint whose presliding distance (rad) is at an end of the range the estimate searches."""
    if not isinstance(presliding, Mapping):
        presliding = {j: presliding for j in names} if presliding is not None else {}
    lines = []
    for j in names:
        if j in presliding and np.isfinite(float(presliding[j])):
            text = edge_warning(j, float(presliding[j]))
            if text:
                lines += textwrap.wrap(f"warning: {text}", 140, subsequent_indent="    ")
    return lines


def detector_lines(config, names) -> list[str]:
    """Detector settings as text."""
    g = config.gate
    lines = [f"kind {config.kind}; criteria {', '.join(config.criteria)}; debounce {config.debounce} samples; "
             f"refractory {config.refractory_s} s"]
    if config.uses_observer:
        lines.append(f"observer gain K_O [1/s]: {_per_joint_text(config.gain, names)}")
        estimate = "1/(1+sT)" if config.rate_order == 1 else "1/(1+sT)^2"
        friction = (f"rate filter {estimate}, T [s] {_per_joint_text(config.rate_filter_s, names)}; "
                    f"standstill friction '{config.standstill}'")
        if config.standstill in ("deadband", "target"):
            friction += f", deadband {_per_joint_text(config.deadband, names)}"
        elif config.standstill in PRESLIDING_MODES:
            friction += f", presliding distance [rad] {_per_joint_text(config.presliding, names)}"
            edges = presliding_edge_lines(config.presliding, names)
        if config.standstill == "stiction":
            friction += (f"; stuck (friction takes up the applied torque) below {STICK_TRAVEL:g} x that "
                         f"travel in {config.stick_s} s")
        lines.append(friction)
        if config.standstill in PRESLIDING_MODES:
            lines += edges
    units = {"rate": "N m/s", "residual": "N m", "torque": "N m"}
    for crit, value in config.thresholds.items():
        # an inf threshold: that joint is not watched by this criterion
        lines.append(f"threshold {crit} [{units[crit]}]: {_per_joint_text(value, names, infinite='off')}")
    for crit, value in config.threshold_rise.items():
        lines.append(f"threshold rise {crit} [{units[crit]} per rad/s^2]: {_per_joint_text(value, names)} "
                     f"(source {config.rise_source}, hold {config.rise_hold_s} s)")
    if g.kind == "none":
        lines.append("gate: none")
    elif g.kind == "velocity_error":
        lines.append(f"gate: velocity error |dq_ref - dq| > {_per_joint_text(g.threshold, names)} rad/s, "
                     f"hold {g.hold_s} s, {'per joint' if g.per_joint else 'whole arm'}, on {', '.join(g.applies_to)}")
    else:
        lines.append(f"gate: target acceleration > {_per_joint_text(g.accel_threshold, names)} rad/s^2"
                     f"{' or target sign change' if g.sign_change else ''}, hold {g.hold_s} s, "
                     f"{'per joint' if g.per_joint else 'whole arm'}, on {', '.join(g.applies_to)}")
    if g.kind != "none":
        closed = config.closed_factors(names)
        lines.append("  while closed: " + ("the criteria are suppressed" if not np.any(np.isfinite(closed))
                                           else f"thresholds x {_per_joint_text(g.closed_factor, names)}"))
    sat = config.saturation
    lines.append(f"drive saturation: |tau_m| >= {100 * (1 - sat.margin):g} % of the model's effort limit, "
                 f"held {sat.hold_s} s: every criterion suppressed, whole arm" if sat.enabled
                 else "drive saturation: off")
    return lines


MAX_LABEL_LINES = 120
"""Labelled collisions listed on the metrics pages; the rest are counted (long logs)."""


def label_lines(logs, max_lines: int = MAX_LABEL_LINES) -> list[str]:
    """Every labelled collision with its outcome (the first ``max_lines``, then a count of the rest)."""
    lines = [f"  {'log':<22} {'#':>3} {'start [s]':>10} {'link':>4} {'peak tau_ext':>13} {'kind':<10} "
             f"{'outcome':<22} note", f"  {'':<22} {'':>3} {'':>10} {'':>4} {'[N m]':>13}"]
    total = sum(len(d.labels or []) for d in logs)
    shown = 0
    for d in logs:
        for i, r in enumerate(d.labels or []):
            if shown >= max_lines:
                break
            shown += 1
            tau = r.get("peak_tau_ext")
            out = f"detected, {r['delay_ms']:.0f} ms" if r.get("detected") else "MISSED"
            lines.append(f"  {d.name[:22]:<22} {i + 1:>3} {r['start']:10.3f} {str(r.get('link', '-')):>4} "
                         f"{_fmt(_float(tau), '.3g'):>13} {str(r.get('kind') or '-')[:10]:<10} {out:<22} "
                         f"{str(r.get('note') or '')[:40]}")
    if total > shown:
        missed = sum(1 for d in logs for r in (d.labels or []) if not r.get("detected"))
        lines.append(f"  ... {total - shown} more collisions not listed ({total} in all, {missed} missed); "
                     "per-label results: arcollide evaluate --json")
    return lines
