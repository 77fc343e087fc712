"""``arcollide evaluate``: recall, false alarms and delay against labeled logs."""

from __future__ import annotations

import sys

import click

from arcollide.cli.detect import common_options
from arcollide._serialize import to_json
from arcollide.cli.types import FINITE_FLOAT, FRACTION, NON_NEGATIVE, report_failed, value_or_dash



def _row(name: str, m, saturation: bool = False) -> str:
    d = m.delay_ms()
    sat = (f" {value_or_dash(m.saturation_episodes, 'd'):>4} "
           f"{value_or_dash(None if m.saturated_fraction is None else 100 * m.saturated_fraction, '.2f'):>6}") if saturation else ""
    return (f"{name[:40]:<40} {m.collisions:>5} {m.detected:>5} {value_or_dash(m.recall, '.3f'):>7} "
            f"{m.false_alarms:>4} {m.free_motion_s / 60.0:>8.2f} {value_or_dash(m.false_alarms_per_hour, '.2f'):>7} "
            f"{value_or_dash(d['median'], '.1f'):>7} {value_or_dash(d['p95'], '.1f'):>7} {value_or_dash(d['max'], '.1f'):>7} "
            f"{value_or_dash(None if m.gated_fraction is None else 100 * m.gated_fraction, '.1f'):>7}{sat}")

@click.command("evaluate")
@click.argument("logs", nargs=-1, required=True)
@common_options
@click.option("--tolerance", type=FINITE_FLOAT, default=0.1, show_default=True,
              help="An event matches a label when start <= t <= end + tolerance [s].")
@click.option("--min-recall", type=FRACTION, default=None, help="CI gate: exit 1 if total recall is below this.")
@click.option("--max-false-alarms-per-hour", type=NON_NEGATIVE, default=None,
              help="CI gate: exit 1 if false alarms per hour of free motion exceed this.")
@click.option("--json", "as_json", is_flag=True, help="Print totals, per-log and per-label figures as JSON.")
def evaluate(logs, robot_path, friction_path, detector_path, jobs, time_base, scheduler, tolerance, min_recall,
             max_false_alarms_per_hour, as_json):
    """Score a detector on labeled LOGS (files, directories or globs).

    Each log's <stem>.labels.csv gives its collision windows (a header-only
    sidecar: collision-free). Logs without a sidecar are listed and skipped.
    Exit code 1 when a --min-recall or --max-false-alarms-per-hour gate fails;
    a log that cannot be read is reported at the end with exit code 2 (the
    totals are those of the others). Drive saturation episodes (columns sat
    and sat %: the share of the time they suppress the detector; shown when
    the robot model has effort limits) count neither as detections nor as
    false alarms.
    """
    from arcollide._parallel import using_scheduler
    from arcollide.detect.run import evaluate_outcomes, run_files
    from arcollide.errors import DetectError
    from arcollide.logs import expand_log_paths

    if tolerance < 0:
        raise DetectError(f"--tolerance must not be negative, got {tolerance}")
    paths = expand_log_paths(list(logs))
    with using_scheduler(scheduler, jobs):
        outcomes = run_files(paths, robot_path, friction_path, detector_path, evaluate=True,
                             tolerance=tolerance, jobs=jobs, time_base=time_base, keep_going=True)
    if all(o.error is not None for o in outcomes):
        report_failed(outcomes)
        sys.exit(2)
    ev = evaluate_outcomes(outcomes, min_recall, max_false_alarms_per_hour)
    if as_json:
        click.echo(to_json(ev.as_dict()))
    else:
        sat = ev.totals.saturated_s is not None
        click.echo(f"{'log':<40} {'coll':>5} {'det':>5} {'recall':>7} {'FA':>4} {'free min':>8} "
                   f"{'FA/h':>7} {'med ms':>7} {'p95 ms':>7} {'max ms':>7} {'gated %':>7}"
                   + (f" {'sat':>4} {'sat %':>6}" if sat else ""))
        for o in outcomes:
            if o.metrics is not None:
                click.echo(_row(o.path.name, o.metrics, sat))
        click.echo(_row("TOTAL", ev.totals, sat))
        for o in outcomes:
            if o.metrics is None and o.error is None:
                click.echo(f"skipped (no labels sidecar): {o.path}")
        for g in ev.gates:
            value = "-" if g["value"] is None else f"{g['value']:.4g}"
            click.echo(f"gate {g['name']}: {value} vs {g['limit']:.4g}: {'pass' if g['passed'] else 'FAIL'}")
    if report_failed(outcomes):
        sys.exit(2)
    if not ev.passed:
        sys.exit(1)
