"""``arcollide sensitivity``: detection probability against contact force, from collision-free logs."""

from __future__ import annotations

import sys

import click

from arcollide.cli.types import FINITE_FLOAT, JOBS, robot_option, value_or_dash
from arcollide._serialize import to_json




def _force_95_text(row) -> str:
    f = row["force_95"]
    if f is None:
        return "not reached"
    tau = f.get("peak_tau_ext_n_m")
    torque = f"; peak joint torque {tau['median']:.3g} N m median" if tau else ""
    return (f"{f['force_n']:g} N ({f['detected']}/{f['trials']} there, {f['trials_at_or_above']} trials at or above"
            f"{torque})")


def _lines(doc) -> list[str]:
    forces = doc["settings"]["forces_n"]
    lines = [f"{doc['trials']} virtual collisions on {len(doc['inputs']['logs'])} collision-free log(s), "
             f"{doc['passes']} injected copies ({doc['log_time_s'] / 60.0:.1f} min of log)"]
    lines.append("")
    lines.append("detection probability per contact force [N]:")
    lines.append(f"  {'link':<14} {'kind':<5} " + " ".join(f"{f:>5g}" for f in forces) + "   95 % force")
    by_name = {(r["link"], r["kind"]): r for r in doc["force_95"]}
    for entry in doc["by_link"]:
        for kind, v in entry["kinds"].items():
            probs = " ".join(f"{value_or_dash(c['probability'], '5.2f'):>5}" for c in v["curve"])
            lines.append(f"  {entry['link']} {entry['name']:<12} {kind:<5} {probs}   "
                         f"{_force_95_text(by_name[(entry['link'], kind)])}")
    lines.append("  (95 % force: from there on every grid force is detected in >= 95 % of its trials; a rate, "
                 "not a bound: 19/20 has a one-sided 95 % lower bound of 78 %)")
    lines.append("")
    lines.append("delay of detected trials, per kind [ms]:")
    for kind, v in doc["overall"].items():
        d = v["delay_ms"]
        lines.append(f"  {kind:<5} {v['detected']}/{v['trials']} detected, median {value_or_dash(d['median'], '.1f')}, "
                     f"p95 {value_or_dash(d['p95'], '.1f')}")
    lines.append("")
    lines.append("by motion phase at onset (detected/trials):")
    for kind, phases in doc["by_phase"].items():
        lines.append(f"  {kind:<5} " + ", ".join(f"{p} {v['detected']}/{v['trials']}" for p, v in phases.items()))
    fa = doc["false_alarms"]
    u = fa["untouched"]
    lines.append("")
    lines.append(f"false alarms on the untouched logs: {u['alarms']} in {u['duration_s'] / 60.0:.2f} min "
                 f"({value_or_dash(u['per_hour'], '.2f')}/h); alarms after trials on the injected copies: "
                 f"{fa['after_trials']['alarms']}")
    for r in doc["force_limits"]:
        lines.append(f"force limit {r['region']} ({r['kind']}, link {r['link']}): {r['max_force_n']:g} N, "
                     f"95 % force {value_or_dash(r['force_95_n'], 'g') if r['force_95_n'] is not None else 'not reached'}: "
                     f"{'met' if r['met'] else 'NOT MET'}")
    for g in doc["gates"]:
        failing = f" (failing: {', '.join(g['failing'])})" if g["failing"] else ""
        lines.append(f"gate {g['name']}: {'pass' if g['passed'] else 'FAIL'}{failing}")
    return lines


@click.command("sensitivity")
@click.argument("logs", nargs=-1, required=True)
@robot_option()
@click.option("--friction", "friction_path", required=True, type=click.Path(dir_okay=False),
              help="Friction TOML (from fit-friction or written by hand).")
@click.option("--detector", "detector_path", required=True, type=click.Path(dir_okay=False),
              help="Detector TOML (gains, thresholds, gate).")
@click.option("--jobs", type=JOBS, default=1, show_default=True, help="Worker processes over logs (0: one per core).")
@click.option("--forces", default=None,
              help="Contact-force grid in N, comma-separated [default: 10,20,30,50,75,100,150,200,300].")
@click.option("--trials", type=click.IntRange(min=1), default=20, show_default=True,
              help="Trials per link, kind (hard/soft) and force.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every draw (same seed, same trials).")
@click.option("--phases", default=None,
              help="Motion phases allowed at onset, comma-separated (standstill, accelerating, decelerating, "
                   "constant, reversal) [default: all].")
@click.option("--links", default=None,
              help="Links to touch: 0-based indices, link names or end_effector, comma-separated [default: all].")
@click.option("--kinds", default="hard,soft", show_default=True, help="Contact kinds: hard, soft or hard,soft.")
@click.option("--hard-durations", default=None, metavar="LOW,HIGH",
              help="Duration range of hard contacts (half-sine impacts) [s], drawn uniformly [default: 0.005,0.05].")
@click.option("--soft-durations", default=None, metavar="LOW,HIGH",
              help="Duration range of soft contacts (pushes, clamps) [s], drawn uniformly [default: 0.3,2].")
@click.option("--soft-shapes", default="push,clamp", show_default=True,
              help="Soft contact shapes, taken in turn: push (raised-cosine rise and fall), clamp (slow rise, "
                   "short hold, release).")
@click.option("--tolerance", type=FINITE_FLOAT, default=0.1, show_default=True,
              help="A detection counts when start <= t <= end + tolerance [s].")
@click.option("--force-limits", type=click.Path(dir_okay=False), default=None,
              help="Body-region force limits (CSV region,link,kind,max_force or TOML [[limit]]): met or not.")
@click.option("--max-detectable-force", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="CI gate: exit 1 when some link/kind's 95 %% force is above this [N] or not reached.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Directory for sensitivity.json (every trial; what report --sensitivity reads).")
@click.option("--json", "as_json", is_flag=True, help="Print the results (without the per-trial rows) as JSON.")
def sensitivity(logs, robot_path, friction_path, detector_path, jobs, forces, trials, seed, phases, links, kinds,
                hard_durations, soft_durations, soft_shapes, tolerance, force_limits, max_detectable_force, out_dir,
                as_json):
    """Detection probability of a detector against contact force, from collision-free LOGS.

    Virtual collisions (hard impacts, soft pushes and clamps at random points
    of every link) are added to copies of the logs as the observer sees an
    external torque; the detector runs on each copy. Logs must be
    collision-free: a header-only labels sidecar or none (a sidecar with
    collisions is an error). Exit code 1 when --max-detectable-force or a
    --force-limits row fails.
    """
    from arcollide._fileio import check_output
    from arcollide.detect.sensitivity import (
        DEFAULT_FORCES,
        parse_duration_range,
        parse_forces,
        run_sensitivity,
        write_result,
    )
    from arcollide.errors import DetectError
    from arcollide.logs import expand_log_paths

    grid = DEFAULT_FORCES if forces is None else parse_forces(forces)
    phase_list = None if phases is None else [p.strip() for p in phases.split(",") if p.strip()]
    link_list = None if links is None else [s.strip() for s in links.split(",") if s.strip()]
    kind_list = [k.strip() for k in kinds.split(",") if k.strip()]
    hard_range = None if hard_durations is None else parse_duration_range(hard_durations, "--hard-durations")
    soft_range = None if soft_durations is None else parse_duration_range(soft_durations, "--soft-durations")
    shape_list = [s.strip() for s in soft_shapes.split(",") if s.strip()]
    if out_dir is not None:
        check_output(out_dir, DetectError, "--out", directory=True)
    paths = expand_log_paths(list(logs))
    result = run_sensitivity(paths, robot_path, friction_path, detector_path, forces=grid, trials=trials,
                             seed=seed, phases=phase_list, links=link_list, kinds=kind_list, tolerance=tolerance,
                             force_limits=force_limits, max_detectable_force=max_detectable_force, jobs=jobs,
                             hard_duration_s=hard_range, soft_duration_s=soft_range, soft_shapes=shape_list)
    written = write_result(result, out_dir) if out_dir is not None else None
    if as_json:
        click.echo(to_json(result.as_dict(with_trials=False)))
    else:
        for line in _lines(result.doc):
            click.echo(line)
        if written is not None:
            click.echo(f"wrote {written}")
    if not result.passed:
        sys.exit(1)
