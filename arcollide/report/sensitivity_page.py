"""The sensitivity pages: detection probability against contact force, and the sensitivity table.

Drawn from the JSON that ``arcollide sensitivity --out DIR`` writes
(:func:`arcollide.detect.sensitivity.load_result` reads it): one curve per
link of the probability of detecting a virtual collision against its peak
contact force, hard impacts and soft contacts side by side, the same against
each joint's peak external torque below, and a text page with the 95 %
force of every link and kind, the delays, the force limits and the false
alarms.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from arcollide.report import style
from arcollide.report.summary import text_pages

SOFT_SHAPE_NAMES = {"push": "pushes", "clamp": "clamps"}


def kind_title(kind: str, settings: dict[str, Any]) -> str:
    """``hard impacts (half-sine, 5-50 ms)``: a kind with the shapes and durations the trials were drawn with.

    Files written before the durations were recorded (no ``hard_duration_s``) had the defaults.
    """
    from arcollide.sim.virtual import HARD_DURATION_S, SHAPES, SOFT_DURATION_S

    def span(values, unit_ms: bool) -> str:
        lo, hi = (float(v) for v in values)
        scale, unit = (1e3, "ms") if unit_ms else (1.0, "s")
        return f"{lo * scale:g}-{hi * scale:g} {unit}" if lo != hi else f"{lo * scale:g} {unit}"

    if kind == "hard":
        return f"hard impacts (half-sine, {span(settings.get('hard_duration_s', HARD_DURATION_S), True)})"
    if kind == "soft":
        shapes = settings.get("soft_shapes", SHAPES["soft"])
        names = " and ".join(SOFT_SHAPE_NAMES.get(s, s) for s in shapes)
        return f"soft {names} ({span(settings.get('soft_duration_s', SOFT_DURATION_S), False)})"
    return kind


def _f95_label(row: dict | None) -> str:
    return "not reached" if row is None else f"95 % at {row['force_n']:g} N"


def _torque_x(row: dict) -> float:
    # a bin drawn at its geometric middle (the open top bin at 1.5 x its low edge)
    lo, hi = row["low_n_m"], row["high_n_m"]
    if hi is None:
        return 1.5 * lo
    return float(np.sqrt(max(lo, 0.5 * hi) * hi)) if lo > 0 else 0.5 * hi


def _log_ticks(ax, ticks) -> None:
    """Log x axis labelled at the given values in plain numbers (10, 20, 50, not 10^1)."""
    from matplotlib.ticker import FixedLocator, NullLocator

    ax.set_xscale("log")
    ax.xaxis.set_major_locator(FixedLocator(list(ticks)))
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xticklabels([f"{v:g}" for v in ticks])


def sensitivity_figure(doc: dict[str, Any]) -> Figure:
    """Probability of detection against force per link (top) and against peak joint torque per joint (bottom)."""
    kinds = list(doc["settings"]["kinds"])
    level = float(doc["settings"].get("level", 0.95))
    fig = style.new_figure(style.PAGE_LANDSCAPE)
    axes = fig.subplots(2, len(kinds), squeeze=False)
    fig.suptitle(f"Detection sensitivity from {doc['trials']} virtual collisions on "
                 f"{len(doc['inputs']['logs'])} collision-free log(s), detector {doc['inputs']['detector']}",
                 fontsize=12, weight="bold")
    for col, kind in enumerate(kinds):
        ax = axes[0, col]
        for entry in doc["by_link"]:
            v = entry["kinds"].get(kind)
            if v is None:
                continue
            pts = [(c["force_n"], c["probability"]) for c in v["curve"] if c["probability"] is not None]
            if not pts:
                continue
            x, y = zip(*pts)
            ax.plot(x, y, marker="o", ms=4, color=style.joint_color(entry["link"]),
                    label=f"{entry['link']} {entry['name']}: {_f95_label(v['force_95'])}")
        ax.axhline(level, color=style.THRESHOLD_COLOR, lw=0.8, ls="--", label=f"{level:.0%}")
        _log_ticks(ax, doc["settings"]["forces_n"])
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("peak contact force [N]")
        ax.set_ylabel("probability of detection")
        trials = doc["overall"].get(kind, {}).get("trials", 0)
        ax.set_title(f"{kind_title(kind, doc['settings'])}: per link ({trials} trials, "
                     f"{doc['settings']['trials_per_force']} per link and force)")
        ax.legend(loc="lower right", title="link (0-based)")
        ax = axes[1, col]
        for j, entry in enumerate(doc["by_joint"]):
            v = entry["kinds"].get(kind)
            if v is None:
                continue
            pts = [(_torque_x(c), c["probability"]) for c in v["curve"] if c["trials"] > 0]
            if not pts:
                continue
            x, y = zip(*pts)
            ax.plot(x, y, marker="s", ms=3.5, color=style.joint_color(j), label=entry["joint"])
        ax.axhline(level, color=style.THRESHOLD_COLOR, lw=0.8, ls="--")
        _log_ticks(ax, [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0])
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlabel("peak external torque of the joint [N m] (bins: 2, 5, 10, 20, 50, 100)")
        ax.set_ylabel("probability of detection")
        ax.set_title(f"{kind}: per joint, against that joint's peak |tau_ext|")
        ax.legend(loc="lower right")
    return fig


def sensitivity_lines(doc: dict[str, Any]) -> list[str]:
    """The sensitivity table as text lines: 95 % forces, delays, phases, force limits, false alarms."""
    s = doc["settings"]
    forces = s["forces_n"]
    lines = [f"logs: {', '.join(doc['inputs']['logs'])}",
             f"robot {doc['inputs']['robot']}, friction {doc['inputs']['friction']}, "
             f"detector {doc['inputs']['detector']}",
             f"{doc['trials']} trials ({s['trials_per_force']} per link, kind and force; seed {s['seed']}), "
             f"{doc['passes']} injected copies, {doc['log_time_s'] / 60.0:.1f} min of log; "
             f"a trial is detected when an event fires within [start, end + {s['tolerance_s']:g} s]",
             "contacts: " + "; ".join(kind_title(k, s) for k in s["kinds"]), ""]
    lines.append(f"{'link':<16} {'kind':<5} " + " ".join(f"{f:>6g}" for f in forces)
                 + "  95 % force [N] (trials; median peak joint torque there)")
    for entry in doc["by_link"]:
        for kind, v in entry["kinds"].items():
            probs = " ".join("     -" if c["probability"] is None else f"{c['probability']:6.2f}" for c in v["curve"])
            f = v["force_95"]
            tau = "" if f is None or not f.get("peak_tau_ext_n_m") else f", {f['peak_tau_ext_n_m']['median']:.3g} N m"
            f95 = "not reached" if f is None else (f"{f['force_n']:g} ({f['detected']}/{f['trials']}, "
                                                   f"{f['trials_at_or_above']} at or above{tau})")
            lines.append(f"{entry['link']} {entry['name']:<14} {kind:<5} {probs}  {f95}")
    lines += ["", "delay of detected trials [ms]: overall median and p95, and per force the median of the "
              "links' medians:"]
    for kind in s["kinds"]:
        parts = []
        for i, force in enumerate(forces):
            d = [e["kinds"][kind]["curve"][i] for e in doc["by_link"] if kind in e["kinds"]]
            med = [c["delay_ms"]["median"] for c in d if c["delay_ms"]["median"] is not None]
            parts.append(f"{force:g} N {np.median(med):.0f}" if med else f"{force:g} N -")
        o = doc["overall"][kind]
        lines.append(f"  {kind:<5} overall median {o['delay_ms']['median'] or float('nan'):.1f}, "
                     f"p95 {o['delay_ms']['p95'] or float('nan'):.1f}; median of the links' medians: "
                     + ", ".join(parts))
    lines += ["", "by motion phase at onset (detected/trials):"]
    for kind, phases in doc["by_phase"].items():
        lines.append(f"  {kind:<5} " + ", ".join(f"{p} {v['detected']}/{v['trials']}" for p, v in phases.items()))
    fa = doc["false_alarms"]
    u = fa["untouched"]
    per_hour = "-" if u["per_hour"] is None else f"{u['per_hour']:.2f}"
    lines += ["", f"false alarms on the untouched logs: {u['alarms']} in {u['duration_s'] / 60.0:.2f} min "
              f"({per_hour}/h); new alarms on the injected copies outside every trial: {fa['after_trials']['alarms']}"]
    if doc["force_limits"]:
        lines += ["", "force limits (met: the 95 % force of that link and kind is at or below the limit):"]
        for r in doc["force_limits"]:
            got = "not reached" if r["force_95_n"] is None else f"{r['force_95_n']:g} N"
            lines.append(f"  {r['region']:<20} link {r['link']} {r['kind']:<12} limit {r['max_force_n']:g} N, "
                         f"95 % force {got}: {'met' if r['met'] else 'NOT MET'}")
    for g in doc.get("gates", []):
        lines.append(f"gate {g['name']}: {'pass' if g['passed'] else 'FAIL'}"
                     + (f" ({', '.join(g['failing'])})" if g["failing"] else ""))
    lines += ["", "The 95 % force is the smallest grid force from which on every grid force is detected in >= 95 % of",
              "its trials: a rate, not a bound (19 of 20 has a one-sided 95 % lower confidence bound of 78 %,",
              "probability_low in the JSON; more trials narrow it)."]
    lines += ["", "Virtual collisions change only the measured torque (tau_m - J^T F); the controller's reaction",
              "to a real contact (velocity error, and the velocity-error gate's response to it) is not in them:",
              "behind a velocity-error gate virtual impacts are caught more often than real ones would be",
              "(README: 48 against 37 of 84 simulated impacts with the bundled detector); pushes agree."]
    return lines


def sensitivity_pages(doc: dict[str, Any]) -> Iterator[tuple[str, Figure]]:
    """(name, figure) of the sensitivity pages: the curves, then the table."""
    yield "sensitivity", sensitivity_figure(doc)
    for k, fig in enumerate(text_pages("detector sensitivity (virtual collisions)", sensitivity_lines(doc))):
        yield ("sensitivity_table" if k == 0 else f"sensitivity_table_{k + 1}"), fig
