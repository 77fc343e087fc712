"""Parameter types shared by the commands: the checks click does not make."""

from __future__ import annotations

import math

import click


class FiniteFloat(click.types.FloatParamType):
    """A float option that must be a finite number ("nan" and "inf" are usage errors)."""

    name = "float"

    def convert(self, value, param, ctx):
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number


FINITE_FLOAT = FiniteFloat()
"""Use instead of ``type=float``."""

JOBS = click.IntRange(min=0)
"""Worker processes: 0 (one per core) or more."""

FRACTION = click.FloatRange(0.0, 1.0)
"""A number from 0 to 1 (recall, rates)."""

NON_NEGATIVE = click.FloatRange(min=0.0)
"""A finite number >= 0."""


def _bundled_robot_if_none(ctx, param, value):
    # resolved here, not as a literal default: a relative "configs/ar10.toml"
    # only exists inside a clone of the repository
    if value is not None:
        return value
    from arcollide.bundled import config_path

    return str(config_path())


def robot_option(help_text: str = "Robot model (URDF or DH TOML)."):
    """``--robot``, defaulting to the bundled AR10 model wherever arcollide is installed."""
    return click.option("--robot", "robot_path", default=None, callback=_bundled_robot_if_none,
                        show_default="bundled configs/ar10.toml", type=click.Path(dir_okay=False),
                        help=help_text)


def scheduler_option():
    """``--scheduler``: run the parallel work on a dask.distributed cluster."""
    return click.option(
        "--scheduler", default=None, metavar="ADDRESS",
        help="Run on a dask.distributed cluster: 'local' starts one on this machine with --jobs workers, "
             "an address (tcp://host:8786) joins a running one. Needs arcollide[cluster].")


def report_failed(outcomes) -> bool:
    """Print the one-line error of every failed log on stderr; whether there was one."""
    failed = [o for o in outcomes if getattr(o, "error", None) is not None]
    for o in failed:
        click.echo(f"arcollide: error: {o.error}", err=True)
    if failed:
        click.echo(f"arcollide: error: {len(failed)} of {len(outcomes)} log(s) failed (listed above)", err=True)
    return bool(failed)
