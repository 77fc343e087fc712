"""The summary ``arcollide tune`` prints for people (``--json`` prints the dict itself)."""

from __future__ import annotations

from arcollide.tune.data import TORQUE_BIN_NAMES

MAX_SATURATION_LOGS = 10
"""Training logs with saturation listed by name in the text summary; the rest are counted."""


def _f(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def _line(name: str, fig: dict | None) -> str:
    if fig is None:
        return f"  {name:<22} (not available)"
    d = fig["delay_ms"]
    return (f"  {name:<22} recall {_f(fig['recall'], '.3f'):>5} ({fig['detected']}/{fig['collisions']})  "
            f"FA {fig['false_alarms']:>3} in {fig['free_motion_s'] / 60:.1f} min ({_f(fig['false_alarms_per_hour'], '.2f')}/h)  "
            f"delay ms median {_f(d['median'], '.1f')} p95 {_f(d['p95'], '.1f')}"
            + (f"  gate closed {100 * fig['gated_fraction']:.0f} %" if fig.get("gated_fraction") else "")
            + (f"  drive saturated {100 * fig['saturated_fraction']:.2f} % ({fig['saturation_episodes']} episodes)"
               if fig.get("saturation_episodes") else ""))


def _saturation(doc: dict | None, n_logs: int) -> list[str]:
    """Drive saturation on the training logs (nothing when none was checked)."""
    if not doc or doc.get("saturated_s") is None:
        return []
    head = (f"drive saturation (|tau| >= {100 * (1 - doc['margin']):g} % of the limit, held {doc['hold_s']:g} s): "
            f"{doc['saturated_s']:.2f} s in {doc['episodes']} episodes on {doc['logs_with_saturation']} of "
            f"{n_logs} training logs")
    if not doc["episodes"]:
        return [head]
    shown = doc["per_log"][:MAX_SATURATION_LOGS]
    lines = [head + "; criteria suppressed there, no threshold set from it:"]
    lines += [f"  {e['log']}: {e['saturated_s']:.2f} s, {e['episodes']} episode(s)" for e in shown]
    if len(doc["per_log"]) > len(shown):
        lines.append(f"  ... {len(doc['per_log']) - len(shown)} more logs (tune --json: search.saturation.per_log)")
    return lines


def gain_text(cand: dict) -> str:
    """A candidate's observer gain as text: ``gain 25 1/s`` or ``gain [1/s] 10,25,...`` (one per joint)."""
    k = cand["gain"]
    return f"gain [1/s] {','.join(f'{v:g}' for v in k)}" if isinstance(k, list) else f"gain {k:g} 1/s"


def _residual_filter(cand: dict) -> str:
    """The residual criterion's low-pass as text (empty without one)."""
    tr = cand.get("residual_filter_s") or 0.0
    return f", low-passed T_r {tr:g} s" if tr > 0 else ""


def _rate_filter(cand: dict) -> str:
    """A candidate's rate filter as text: ``T 0.02 s`` or ``T [s] 0.1,0.1,0.05,...``, and its order."""
    tc = cand["rate_filter_s"]
    text = f"T [s] {','.join(f'{v:g}' for v in tc)}" if isinstance(tc, list) else f"T {tc:g} s"
    return text + (" (second order)" if cand.get("rate_estimate") == "second_order" else "")


def _bins(name: str, fig: dict | None) -> str:
    if fig is None:
        return ""
    parts = []
    for b in TORQUE_BIN_NAMES:
        e = fig["recall_by_peak_tau_ext"].get(b)
        if e and e["collisions"]:
            parts.append(f"{b} N m: {e['detected']}/{e['collisions']}")
        else:
            parts.append(f"{b} N m: -")
    return f"  {name:<22} " + "  ".join(parts)


def _phases(name: str, fig: dict | None) -> str:
    if fig is None:
        return ""
    parts = [f"{ph}: {e['detected']}/{e['collisions']}" for ph, e in sorted(fig["recall_by_phase"].items())]
    return f"  {name:<22} " + "  ".join(parts)


def _virtual(doc: dict | None) -> list[str]:
    """What tune injected (nothing when it tuned on labeled collisions only)."""
    if not doc:
        return []
    kinds = ", ".join(f"{k} {n}" for k, n in doc["by_kind"].items())
    lo, hi = doc["mix"]["peak_tau_ext_n_m"]
    lines = [f"virtual collisions ({doc['reason']}): {doc['injected']} ({kinds}; peak joint torque {lo:g}-{hi:g} N m, "
             f"log-uniform) injected into {doc['logs']} logs ({doc['collision_free_s'] / 60:.1f} min collision-free), "
             f"seed {doc['seed']}; their windows are not quiet time; "
             + (f"{', '.join(doc['gates_not_searched'])} gates not searched" if doc["gates_not_searched"]
                else "every gate searched")]
    if doc["unlabeled_logs_used"]:
        lines.append(f"  {len(doc['unlabeled_logs_used'])} logs without a labels sidecar taken as collision-free")
    return lines


def _velocity_note(search: dict) -> str:
    """`` (every joint positions: written positions)``-like note on what --velocity auto chose."""
    per_joint = search.get("velocity_per_joint")
    if search.get("velocity") != "auto" or not per_joint:
        return ""
    kinds = set(per_joint.values())
    chosen = (f"every joint {kinds.pop()}" if len(kinds) == 1
              else ", ".join(f"{j} {v}" for j, v in per_joint.items()))
    return f" ({chosen}: written {search.get('velocity_written', 'auto')})"


def _race_note(race: dict | None) -> str:
    """How the search raced its candidates (arcollide.tune.race), for the first line."""
    if not race:
        return ""
    n = len(race["first_round_logs"])
    return (f", raced: all on {n} log{'' if n == 1 else 's'}, the best {race['kept']} of "
            f"{race['candidates']} on all")


def format_summary(summary: dict) -> str:
    """Text summary: selected detector, figures, recall by torque bin and phase, ablation."""
    sel = summary["selected"]
    c = sel["candidate"]
    s = summary["search"]
    lines = [
        f"searched {s['candidates'] if s.get('race') else s['scored']} candidates on "
        f"{len(summary['inputs']['logs'])} labeled logs "
        f"({s['quiet_s'] / 60:.1f} min quiet time){_race_note(s.get('race'))} in "
        f"{sum(s['time_s'].values()):.1f} s, time base {s.get('time_base', 'stamps')}, "
        f"velocity {s.get('velocity', 'log')}{_velocity_note(s)}",
        f"selected: {c['kind']}  {gain_text(c)}  {_rate_filter(c)}  standstill {c['standstill']}  "
        f"gate {c['gate']['kind']} {c['gate']['threshold']:g}/{c['gate']['hold_s']:g} s"
        f"{' per joint' if c['gate'].get('per_joint') else ''}"
        f"{' soft' if c['gate'].get('soft') else ''}"
        f"  debounce {c['debounce']}  "
        f"rise {c['rise']:g}{'  residual: constant backstop, ungated' if c['kind'] == 'rate+residual' else ''}"
        f"{_residual_filter(c)}"
        f"  safety margin {sel['safety_margin']:g} (x{sel['threshold_factor']:.3g} after check)",
        *([("presliding distance [mrad]: " + ", ".join(f"{v * 1e3:.3g}" for v in
                                                          s["presliding"]["distance_rad"].values()))]
          if s.get("presliding") else []),
        "thresholds: " + "; ".join(f"{k}: " + ", ".join("off" if v is None else f"{v:.3g}" for v in t.values())
                                   for k, t in sel["thresholds"].items()),
        *_virtual(summary.get("virtual")),
        *_saturation(s.get("saturation"), len(summary["inputs"]["logs"])),
        *(f"warning: {w}" for w in summary.get("warnings", [])),
        *([f"warning: {sel['training']['false_alarms']} false alarm(s) remain on the training logs after raising "
           f"the thresholds x{sel['threshold_factor']:.3g}; add collision-free logs or widen the margin"]
          if sel["training"]["false_alarms"] else []),
        "figures:",
        _line("training", sel["training"]),
        _line("leave-one-log-out", sel["cross_validation"]),
        _line("held-out", sel["holdout"]),
    ]
    diff = sel.get("cv_minus_training")
    if diff:
        lines.append(f"  cross-validated minus training: recall {_f(diff['recall'], '+.3f')}, "
                     f"FA/h {_f(diff['false_alarms_per_hour'], '+.2f')}, "
                     f"median delay {_f(diff['delay_ms_median'], '+.1f')} ms")
    diff = sel.get("holdout_minus_training")
    if diff:
        lines.append(f"  held-out minus training: recall {_f(diff['recall'], '+.3f')}, "
                     f"FA/h {_f(diff['false_alarms_per_hour'], '+.2f')}, "
                     f"median delay {_f(diff['delay_ms_median'], '+.1f')} ms")
    lines.append("recall by peak external joint torque:")
    for name, key in (("training", "training"), ("leave-one-log-out", "cross_validation"), ("held-out", "holdout")):
        if sel[key] is not None:
            lines.append(_bins(name, sel[key]))
    lines.append("recall by motion phase at onset:")
    for name, key in (("training", "training"), ("leave-one-log-out", "cross_validation"), ("held-out", "holdout")):
        if sel[key] is not None:
            lines.append(_phases(name, sel[key]))
    best = sel["holdout"] or sel["cross_validation"] or sel["training"]
    lines.append(f"smallest external torque caught: {_f(best['smallest_caught_tau_ext'], '.3g')} N m; "
                 f"largest missed: {_f(best['largest_missed_tau_ext'], '.3g')} N m")
    iso = best.get("isolation")
    if iso:
        level = sel.get("isolation_level")
        lines.append(f"isolation{f' (link sets of {level:g} of the probability)' if level else ''}: the labelled "
                     f"link in the reported set for {iso['link_in_set']}/{iso['n']} detected collisions, one link for "
                     f"{iso['single_link']}/{iso['n']}")
    which = "held-out" if sel["holdout"] else "leave-one-log-out"
    lines.append(f"ablation (best of each family; figures {which}):")
    for row in summary["ablation"]:
        if "name" not in row:
            lines.append(_line(row["family"], row["holdout"] or row["cross_validation"]))
    choices = [row for row in summary["ablation"] if "name" in row]
    if choices:
        lines.append(f"rate filter (best {choices[0]['family']} of each choice; figures {which}):")
        for row in choices:
            lines.append(_line(row["name"].split(", ", 1)[-1], row["holdout"] or row["cross_validation"])
                         + f"  {gain_text(row['candidate'])}  {_rate_filter(row['candidate'])}")
    return "\n".join(l for l in lines if l)
