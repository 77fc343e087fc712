"""``arcollide report``: PDF/PNG pages of residuals, gating, friction and metrics."""

from __future__ import annotations


import click

from arcollide._serialize import to_json
from arcollide.cli.types import FINITE_FLOAT, JOBS, robot_option, scheduler_option


@click.command("report")
@click.argument("logs", nargs=-1)
@robot_option("Robot model the detector runs with (URDF or DH TOML).")
@click.option("--friction", "friction_path", required=True, type=click.Path(dir_okay=False),
              help="Friction TOML.")
@click.option("--detector", "detector_path", required=True, type=click.Path(dir_okay=False),
              help="Detector TOML.")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="Output directory (report.pdf, one PNG per page, report.json).")
@click.option("--format", "formats", default="pdf,png", show_default=True, help="pdf, png or pdf,png.")
@click.option("--sweeps", multiple=True,
              help="Sweep logs for the friction pages, Fig. 3-5 (repeatable; files, directories, globs).")
@click.option("--tune-summary", type=click.Path(dir_okay=False), default=None,
              help="JSON summary of arcollide tune: its ablation rows go into the metrics table.")
@click.option("--fit-model-summary", type=click.Path(dir_okay=False), default=None,
              help="JSON summary of arcollide fit-model --summary: adds the nominal-vs-identified page.")
@click.option("--sensitivity", "sensitivity_path", type=click.Path(), default=None,
              help="Results of arcollide sensitivity --out DIR (DIR/sensitivity.json or DIR): adds the "
                   "sensitivity pages.")
@click.option("--baseline-detector", type=click.Path(dir_okay=False), default=None,
              help="A second detector evaluated on the same logs as a comparison row "
                   "(e.g. tuned with the nominal model).")
@click.option("--baseline-robot", type=click.Path(dir_okay=False), default=None,
              help="Robot model of --baseline-detector (default: the fit-model summary's nominal, else --robot).")
@click.option("--baseline-name", default="baseline detector", show_default=True,
              help="Row name of --baseline-detector in the metrics table.")
@click.option("--tolerance", type=FINITE_FLOAT, default=0.1, show_default=True,
              help="A detection matches a label when start <= t <= end + tolerance [s].")
@click.option("--max-zooms", type=int, default=8, show_default=True,
              help="Zoom pages per log for collisions, and again for false alarms.")
@click.option("--json", "as_json", is_flag=True, help="Print pages, files and metrics as JSON.")
@click.option("--jobs", type=JOBS, default=1, show_default=True, help="Worker processes over logs (0: one per core).")
@scheduler_option()
def report(logs, robot_path, friction_path, detector_path, out_dir, formats, sweeps, tune_summary,
           fit_model_summary, sensitivity_path, baseline_detector, baseline_robot, baseline_name, tolerance,
           max_zooms, as_json, jobs, scheduler):
    """Draw the report of LOGS (files, directories or globs) run through a detector.

    A summary page (inputs with sha256, robot, friction, detector, metrics
    with tune's ablation rows), the paper's figures reproduced from the data
    (Fig. 1, 2, 3-5 with --sweeps, 8, 9), a fit-model page, the sensitivity
    pages with --sensitivity (then LOGS may be left out), and per log a
    page of every joint's r, r' and velocity error plus a zoom page around
    each collision and false alarm. Written atomically: on an error the
    output directory is left as it was.
    """
    from pathlib import Path

    from arcollide.errors import ReportError
    from arcollide.logs import expand_log_paths
    from arcollide.report import ReportInputs, build_report

    if tolerance < 0:
        raise ReportError(f"--tolerance must not be negative, got {tolerance}")
    if max_zooms < 0:
        raise ReportError(f"--max-zooms must not be negative, got {max_zooms}")
    from arcollide._fileio import check_output

    check_output(out_dir, ReportError, "--out", directory=True)
    paths = expand_log_paths(list(logs)) if logs else []
    sweep_paths = expand_log_paths(list(sweeps)) if sweeps else []
    if sweep_paths:
        from arcollide.logs import read_labels

        # a directory given to --sweeps may hold labeled logs too; sweeps have no labels
        sweep_paths = [p for p in sweep_paths if read_labels(p) is None]
        if not sweep_paths:
            raise ReportError(f"--sweeps {sweeps[0]}: every log there has a labels sidecar; "
                              "sweep logs (for fit-friction's Fig. 3-5) have none")
    if not paths and not sweep_paths and sensitivity_path is None:
        raise ReportError("no logs given: name LOGS, --sweeps and/or --sensitivity")
    base_robot = baseline_robot
    if baseline_detector and not base_robot and fit_model_summary:
        from arcollide.report.fitmodel_page import load_fit_model_summary

        base_robot = load_fit_model_summary(fit_model_summary).get("robot")
    from arcollide._storage import as_path

    inputs = ReportInputs(
        logs=paths, robot=robot_path if not isinstance(robot_path, str) else as_path(robot_path),
        friction=as_path(friction_path), detector=as_path(detector_path),
        sweeps=sweep_paths, tune_summary=as_path(tune_summary) if tune_summary else None,
        fit_model_summary=Path(fit_model_summary) if fit_model_summary else None,
        baseline_detector=as_path(baseline_detector) if baseline_detector else None,
        baseline_robot=as_path(base_robot) if base_robot else None, baseline_name=baseline_name, tolerance=tolerance,
        sensitivity=Path(sensitivity_path) if sensitivity_path else None,
    )
    from arcollide._parallel import using_scheduler

    from arcollide._storage import is_url

    # the data pass (every log through the detector) runs on the cluster; the pages are drawn here
    with using_scheduler(scheduler, jobs):
        if is_url(out_dir):  # drawn locally, then uploaded file by file
            import tempfile

            from arcollide.report.build import upload_report

            with tempfile.TemporaryDirectory(prefix=".arcollide-report-") as scratch:
                result = upload_report(build_report(inputs, scratch, formats, jobs=jobs, max_zooms=max_zooms),
                                       out_dir)
        else:
            result = build_report(inputs, out_dir, formats, jobs=jobs, max_zooms=max_zooms)
    if as_json:
        click.echo(to_json(result.as_dict()))
        return
    click.echo(f"{len(result.pages)} pages in {result.seconds:.1f} s")
    if result.pdf:
        click.echo(f"wrote {result.pdf}")
    if result.pngs:
        click.echo(f"wrote {len(result.pngs)} PNGs in {result.out_dir}")
