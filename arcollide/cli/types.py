"""Parameter types shared by the commands: the checks click does not make."""

from __future__ import annotations

import math

import click


def value_or_dash(value, spec: str) -> str:
    """``value`` formatted with ``spec``, or ``-`` for None (a figure the run has not got)."""
    return "-" if value is None else format(value, spec)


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


def _chain_end(ctx, param, value):
    # eager: read by --robot's callback, which turns the path into a RobotFile naming the chain
    if value is not None:
        ctx.meta[f"arcollide.robot_{param.name}"] = value
    return value


def _robot_file(default_to_bundled: bool):
    def callback(ctx, param, value):
        if value is None and default_to_bundled:
            # resolved here, not as a literal default: a relative "configs/ar10.toml"
            # only exists inside a clone of the repository
            from arcollide.bundled import config_path

            value = str(config_path())
        base, tip = ctx.meta.get("arcollide.robot_base"), ctx.meta.get("arcollide.robot_tip")
        if value is None or (base is None and tip is None):
            return value
        from pathlib import Path

        from arcollide._storage import is_url
        from arcollide.robot import RobotFile

        return RobotFile(value if is_url(value) else Path(value), base, tip)

    return callback


def robot_option(help_text: str = "Robot model (URDF or DH TOML).", default: str = "bundled"):
    """``--robot`` with ``--base``/``--tip`` (a URDF's chain where it is ambiguous).

    ``default``: ``"bundled"`` (the bundled AR10, wherever arcollide is
    installed), ``"none"`` (no model unless given) or ``"required"``.
    """
    def decorate(fn):
        fn = click.option("--tip", "tip", default=None, metavar="LINK", is_eager=True, expose_value=False,
                          callback=_chain_end,
                          help="URDF: the chain's last link (flange or tool frame) where it branches (a gripper).")(fn)
        fn = click.option("--base", "base", default=None, metavar="LINK", is_eager=True, expose_value=False,
                          callback=_chain_end, help="URDF: the chain's first link where the file has several roots.")(fn)
        # a required option gets no default at all: click 8.3 and later take an explicit default=None
        # for a value given, and a left-out --robot reached the callback as None instead of "Missing option"
        kwargs = {"required": True} if default == "required" else {"default": None}
        if default == "bundled":
            kwargs["show_default"] = "bundled configs/ar10.toml"
        return click.option("--robot", "robot_path", callback=_robot_file(default == "bundled"),
                            type=click.Path(dir_okay=False), help=help_text, **kwargs)(fn)

    return decorate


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
