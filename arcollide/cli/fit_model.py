"""``arcollide fit-model``: identify payload, rotor inertia and inertial corrections."""

from __future__ import annotations

import contextlib

import click

from arcollide._serialize import to_json
from arcollide.cli.types import FINITE_FLOAT, JOBS, robot_option, scheduler_option


@click.command("fit-model")
@click.argument("logs", nargs=-1, required=True)
@robot_option("Nominal robot model (URDF or DH TOML).", default="required")
@click.option("--friction", "friction_path", required=True, type=click.Path(dir_okay=False),
              help="Friction TOML from fit-friction.")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False),
              help="Identified model to write, in the nominal model's format (.toml or .urdf).")
@click.option("--holdout", multiple=True,
              help="Logs held apart for validation (repeatable; default: every fourth log).")
@click.option("--unloaded", multiple=True,
              help="Logs of the same arm without its payload (repeatable): with them the payload mass is "
                   "the difference and identifiable; without, it leans on the prior.")
@click.option("--robust", is_flag=True, help="Huber loss instead of least squares.")
@click.option("--window", "window_s", type=FINITE_FLOAT, default=0.25, show_default=True,
              help="Integration window of the momentum form, s.")
@click.option("--regularization", type=FINITE_FLOAT, default=3.0, show_default=True,
              help="Strength of the pull toward the nominal model.")
@click.option("--time-base", type=click.Choice(["stamps", "nominal", "auto"]), default="auto", show_default=True,
              help="Times the equations integrate on: the log's stamps; the nominal period; or auto: nominal "
                   "where the samples are uniform and only the stamps jitter or run late (see info).")
@click.option("--velocity", type=click.Choice(["log", "positions", "auto"]), default="auto", show_default=True,
              help="Velocity the equations take: the log's; the backward difference of the positions on the "
                   "time base; or auto: per joint, the positions' where its noise is below half the log's.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@click.option("--summary", "summary_path", type=click.Path(dir_okay=False), default=None,
              help="Also write the JSON summary to this file (the report reads it).")
@click.option("--jobs", type=JOBS, default=1, show_default=True, help="Worker processes (0: one per core).")
@scheduler_option()
def fit_model(logs, robot_path, friction_path, out_path, holdout, unloaded, robust, window_s, regularization,
              time_base, velocity, as_json, summary_path, jobs, scheduler):
    """Identify payload, rotor inertia and link corrections from collision-free LOGS.

    Labeled logs may be given: their label windows are left out. The dynamics
    are fitted in momentum form over short windows (no acceleration needed),
    physically consistent and pulled toward the nominal model; the observer
    residual before and after is measured on fitted and held-apart logs.
    With --unloaded logs of the same arm without its payload, the payload is
    what differs between the two sets.
    """
    from arcollide._fileio import atomic_path, check_output
    from arcollide._parallel import using_scheduler
    from arcollide._storage import as_path
    from arcollide.errors import IdentificationError
    from arcollide.identify import fit_model as run
    from arcollide.identify import format_key_parameters, write_fitted_model
    from arcollide.logs import Reading, expand_log_paths

    if window_s <= 0:
        raise IdentificationError(f"--window must be positive, got {window_s}")
    if regularization <= 0:
        raise IdentificationError(f"--regularization must be positive, got {regularization}")
    paths = expand_log_paths(list(logs))
    held = expand_log_paths(list(holdout)) if holdout else None
    if held:
        paths = sorted(set(paths) | set(held))
    unloaded_paths = expand_log_paths(list(unloaded)) if unloaded else []
    check_output(out_path, IdentificationError, "--out", inputs=[*paths, *unloaded_paths, robot_path, friction_path])
    from arcollide.robot.write import check_model_output

    check_model_output(robot_path, out_path, shown=f"--out {out_path}")  # before the fit, not after it
    if summary_path:
        check_output(summary_path, IdentificationError, "--summary", inputs=[*paths, out_path])
    with using_scheduler(scheduler, jobs):
        report = run(paths, robot_path, as_path(friction_path), holdout=held, unloaded=unloaded_paths,
                     robust=robust, window_s=window_s, regularization=regularization, jobs=jobs,
                     reading=Reading(time_base, velocity))
    summary = report.summary()
    summary["model_file"] = str(out_path)
    text = to_json(summary)
    # Both files move into place only when both are written.
    with atomic_path(out_path) as tmp_model, contextlib.ExitStack() as stack:
        if summary_path:
            stack.enter_context(atomic_path(summary_path)).write_text(text + "\n")
        write_fitted_model(report, tmp_model, as_path(friction_path))
    if as_json:
        click.echo(text)
        return
    for line in format_key_parameters(report):
        click.echo(line)
    names = report.nominal.joint_names
    for part in ("fit", "holdout", "unloaded"):
        if part not in report.residual:
            continue
        before, after = report.residual[part]["nominal"], report.residual[part]["identified"]
        if before is None:
            continue
        click.echo(f"collision-free residual r on {part} logs, RMS / max [N m]: nominal -> identified")
        for i, name in enumerate(names):
            click.echo(f"  {name:>12}: {before['rms'][i]:7.2f} / {before['max'][i]:7.2f}  ->  "
                       f"{after['rms'][i]:7.2f} / {after['max'][i]:7.2f}")
    for item in report.unidentified:
        click.echo(f"not identified: {item}")
    for item in report.warnings:
        click.echo(f"warning: {item}")
    if not unloaded_paths:
        click.echo("payload mass: " + summary["payload_mass_source"])
    click.echo(f"wrote {out_path}")
