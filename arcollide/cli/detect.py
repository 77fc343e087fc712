"""``arcollide detect``: collision events per log."""

from __future__ import annotations


import sys

import click

from arcollide.cli.types import JOBS, report_failed, robot_option, scheduler_option
from arcollide._serialize import to_json


def common_options(fn):
    """--robot, --friction, --detector, --time-base, --jobs, --scheduler."""
    fn = scheduler_option()(fn)
    fn = click.option("--time-base", type=click.Choice(["stamps", "nominal", "auto"]), default=None,
                      help="Times the observer steps on: the log's stamps; the nominal period (each sample "
                           "a whole number of periods after the first, dropped samples counted); or auto: "
                           "nominal where the samples are uniform and only the stamps jitter (see info). "
                           "Default: the detector's [observer] time_base, the one it was tuned on "
                           "(stamps for a file without it).")(fn)
    fn = click.option("--jobs", type=JOBS, default=1, show_default=True,
                      help="Worker processes over logs (0: one per core); with fewer logs than jobs, "
                           "each log's model terms are shared between the spare ones and its gate and "
                           "thresholds made beside its observer (same events).")(fn)
    fn = click.option("--detector", "detector_path", required=True, type=click.Path(dir_okay=False),
                      help="Detector TOML (gains, thresholds, gate).")(fn)
    fn = click.option("--friction", "friction_path", required=True, type=click.Path(dir_okay=False),
                      help="Friction TOML (from fit-friction or written by hand).")(fn)
    fn = robot_option()(fn)
    return fn

@click.command("detect")
@click.argument("logs", nargs=-1, required=True)
@common_options
@click.option("--json", "as_json", is_flag=True, help="Print {\"logs\": [{\"path\", \"events\"}]} on stdout.")
def detect(logs, robot_path, friction_path, detector_path, jobs, time_base, scheduler, as_json):
    """Detect collisions in LOGS (files, directories or globs) with a detector file.

    Prints the events of each log: time, criterion that fired, peak, joints
    over threshold and the isolated link (0-based: contact on that link or
    beyond). Event times are on the time base (--time-base, or the
    detector's). Where a drive is at its torque limit (the robot model's
    effort limits) every criterion is suppressed; each such stretch is
    listed as a "saturation" event (peak: largest |torque| / limit), not a
    detection. A log that cannot be read is reported at the end (exit code
    2); the others are still printed.
    """
    from arcollide._parallel import using_scheduler
    from arcollide.detect.run import format_event_table, run_files
    from arcollide.detect.saturation import saturation_count
    from arcollide.logs import expand_log_paths

    paths = expand_log_paths(list(logs))
    with using_scheduler(scheduler, jobs):
        outcomes = run_files(paths, robot_path, friction_path, detector_path, jobs=jobs, time_base=time_base,
                             keep_going=True)
    ok = [o for o in outcomes if o.error is None]
    if as_json:
        doc = {"logs": [{"path": str(o.path), "events": o.events} for o in ok],
               "failed": [{"path": str(o.path), "error": o.error} for o in outcomes if o.error is not None]}
        click.echo(to_json(doc))
    else:
        for o in ok:
            n_sat = saturation_count(o.events)
            sat = f", {n_sat} drive saturation episode(s)" if n_sat else ""
            click.echo(f"{o.path}: {len(o.events) - n_sat} event(s){sat} in {o.duration_s:.1f} s")
            if o.events:
                click.echo(format_event_table(o.events))
    if report_failed(outcomes):
        sys.exit(2)
