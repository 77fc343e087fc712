"""``arcollide fit-friction``: joint friction from back-and-forth sweep logs."""

from __future__ import annotations

from pathlib import Path

import click

from arcollide._serialize import to_json
from arcollide.cli.types import FINITE_FLOAT, JOBS, robot_option


class _ModelChoice(click.Choice):
    """The friction model names, looked up in :data:`arcollide.friction.models.MODELS` when needed.

    Not at import: `arcollide --help` imports every command module, and the
    friction package would bring numpy and the fitting code into it.
    """

    def __init__(self) -> None:
        super().__init__(())

    @property
    def choices(self) -> tuple[str, ...]:
        from arcollide.friction.models import MODELS

        return tuple(MODELS)

    @choices.setter
    def choices(self, _names) -> None:  # click.Choice.__init__ assigns it; the names are MODELS'
        pass


def _split_joints(value: str | None) -> list[str] | None:
    if value is None:
        return None
    names = [s.strip() for s in value.split(",") if s.strip()]
    if not names:
        raise click.BadParameter("give at least one joint name", param_hint="--joints")
    return names


@click.command("fit-friction")
@click.argument("logs", nargs=-1, required=True)
@robot_option("Robot model (URDF or DH TOML): joint names and gravity g(q) for the half-sum check.",
              default="required")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False),
              help="Friction TOML to write.")
@click.option("--joints", default=None,
              help="Comma-separated joints to identify (default: every joint swept in the logs).")
@click.option("--model", type=_ModelChoice(), default=None,
              help="Use this model for every joint (default: chosen per joint by --criterion).")
@click.option("--criterion", type=click.Choice(["bic", "aic"]), default="bic", show_default=True,
              help="Information criterion for the model choice.")
@click.option("--robust", is_flag=True, help="Huber loss instead of least squares.")
@click.option("--segments", "segments_path", type=click.Path(dir_okay=False), default=None,
              help="CSV joint,start,end[,log] of manual plateau spans (s), replacing detection.")
@click.option("--min-plateau", type=FINITE_FLOAT, default=0.2, show_default=True,
              help="Shortest usable plateau after dropping transients, s.")
@click.option("--settle", type=FINITE_FLOAT, default=None,
              help="Transient dropped at each plateau start, s (default max(0.1 s, 10 %)).")
@click.option("--position-normalization/--no-position-normalization", default=True, show_default=True,
              help="Move levels that cover a short position range onto the wide levels' range "
                   "(removes position-dependent friction bias).")
@click.option("--plots", "plots_dir", type=click.Path(file_okay=False), default=None,
              help="Directory for per-joint figures (sweep, friction, gravity PNGs).")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@click.option("--jobs", type=JOBS, default=1, show_default=True,
              help="Worker processes (0: one per core).")
def fit_friction(logs, robot_path, out_path, joints, model, criterion, robust, segments_path,
                 min_plateau, settle, position_normalization, plots_dir, as_json, jobs):
    """Identify joint friction from sweep LOGS (files, directories or globs).

    Each swept joint moves back and forth at several constant speeds while the
    others are held; friction per speed is the symmetric torque difference
    (tau+ - tau-)/2 over the common position range, gravity the half-sum.
    """
    from arcollide._fileio import check_output
    from arcollide.errors import FrictionError
    from arcollide.friction.analysis import FitSettings, fit_friction_files
    from arcollide.friction.io import write_friction
    from arcollide.report.friction_plots import save_figures
    from arcollide.friction.segment import SegmentOptions
    from arcollide.logs import expand_log_paths

    paths = expand_log_paths(list(logs))
    check_output(out_path, FrictionError, "--out", inputs=paths)
    if plots_dir is not None:
        check_output(plots_dir, FrictionError, "--plots", directory=True)
    settings = FitSettings(segment=SegmentOptions(settle=settle, min_duration=min_plateau),
                           normalize_positions=position_normalization)
    result = fit_friction_files(paths, robot_path, joints=_split_joints(joints), model=model, robust=robust,
                                criterion=criterion, segments_path=segments_path, settings=settings, jobs=jobs)
    # figures before the friction file, so a failed plot leaves no friction file
    figures = save_figures(result, plots_dir, jobs=jobs) if plots_dir is not None else []
    write_friction(out_path, result.friction_set)
    if as_json:
        doc = result.summary()
        doc["friction_file"] = str(Path(out_path))
        doc["plots"] = [str(p) for p in figures]
        click.echo(to_json(doc))
    else:
        for name, a in result.joints.items():
            fit = a.fit
            paper = a.fits.get("paper")
            click.echo(
                f"{name}: {a.chosen} ({a.criterion})  RMS {fit.rms:.3g} N m  R^2 {fit.r2:.4f}  "
                + (f"(paper model RMS {paper.rms:.3g} N m)  " if paper and a.chosen != "paper" else "")
                + f"{len(a.levels)} speeds / {a.n_plateaus} plateaus  "
                f"{a.speeds.min():.3g}..{a.speeds.max():.3g} rad/s"
                + (f"  gravity check RMS {a.gravity.rms:.3g} N m" if a.gravity is not None else "")
            )
        click.echo(f"wrote {out_path}")
