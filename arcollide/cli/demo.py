"""``arcollide demo``: the whole job on the bundled data, in one command."""

from __future__ import annotations


import click

from arcollide.cli.types import JOBS, robot_option
from arcollide._serialize import to_json


@click.command("demo")
@click.option("--out", "out_dir", default="reports/demo", show_default=True, type=click.Path(file_okay=False),
              help="Directory for the report and every intermediate file.")
@click.option("--data", "data_dir", default=None, show_default="bundled data/",
              type=click.Path(file_okay=False), help="Sweeps and labeled logs.")
@robot_option("Nominal robot model.")
@click.option("--format", "formats", default="pdf,png", show_default=True, help="Report formats: pdf, png or pdf,png.")
@click.option("--max-candidates", type=int, default=1000, show_default=True, help="Tune's candidate budget.")
@click.option("--no-nominal", is_flag=True, help="Skip tuning with the nominal model (the comparison row).")
@click.option("--sensitivity-trials", type=click.IntRange(min=0), default=20, show_default=True,
              help="Virtual collisions per link, kind and force of the sensitivity step (0: skip it).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
@click.option("--jobs", type=JOBS, default=1, show_default=True, help="Worker processes (0: one per core).")
def demo(out_dir, data_dir, robot_path, formats, max_candidates, no_nominal, sensitivity_trials, as_json, jobs):
    """Run fit-friction, fit-model, tune, evaluate and report on --data.

    fit-friction on the sweeps, fit-model on the collision-free time of the
    training logs, tune on the training labeled logs (with the identified
    and, for comparison, the nominal model), evaluate on the held-apart
    logs, and the report of the held-apart logs. Prints friction RMS per
    joint, the payload found, recall / false alarms / delay on the held-out
    logs and where the report is.
    """
    from arcollide._fileio import check_output
    from arcollide.demo import format_demo, run_demo
    from arcollide.errors import DemoError
    from arcollide.report import parse_formats

    if max_candidates < 1:
        raise DemoError(f"--max-candidates must be at least 1, got {max_candidates}")
    check_output(out_dir, DemoError, "--out", directory=True)
    echo = None if as_json else (lambda s: click.echo(f"[demo] {s}", err=True))
    result = run_demo(out_dir, data_dir, robot_path, jobs=jobs, formats=parse_formats(formats),
                      max_candidates=max_candidates, compare_nominal=not no_nominal,
                      sensitivity_trials=sensitivity_trials, echo=echo)
    if as_json:
        click.echo(to_json(result.as_dict()))
    else:
        click.echo(format_demo(result))
