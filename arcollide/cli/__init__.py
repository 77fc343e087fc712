"""Command-line interface: click commands that parse options and call the library.

Each command lives in its own module of this package; this module builds the
group and turns every :class:`arcollide.errors.ArcollideError` into exit code 2
with one line on stderr, never a traceback.
"""

from __future__ import annotations

import importlib
import sys
import warnings

import click

from arcollide import __version__
from arcollide._pages import command_of, keep_freed_memory, prefer_small_pages
from arcollide.errors import ArcollideError, ArcollideWarning

# (command name, module under arcollide.cli, attribute). Listed in the order
# of the data flow so `arcollide --help` reads like the pipeline.
COMMANDS: list[tuple[str, str, str]] = [
    ("info", "info", "info"),
    ("simulate", "simulate", "simulate"),
    ("fit-friction", "fit_friction", "fit_friction"),
    ("fit-model", "fit_model", "fit_model"),
    ("tune", "tune", "tune"),
    ("detect", "detect", "detect"),
    ("evaluate", "evaluate", "evaluate"),
    ("sensitivity", "sensitivity", "sensitivity"),
    ("report", "report", "report"),
    ("demo", "demo", "demo"),
]


class _Group(click.Group):
    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name, _, _ in COMMANDS]

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        for cmd_name, module, attr in COMMANDS:
            if cmd_name == name:
                mod = importlib.import_module(f"arcollide.cli.{module}")
                return getattr(mod, attr)
        return None


def _print_version(ctx: click.Context, _param, value: bool) -> None:
    if not value or ctx.resilient_parsing:
        return
    from arcollide import _compiled

    kernels = ", ".join(f"{name} {'built' if built else 'not built (its numpy formulation runs)'}"
                        for name, built in _compiled.available().items())
    click.echo(f"arcollide, version {__version__}\ncompiled kernels: {kernels}")
    ctx.exit()


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--version", is_flag=True, expose_value=False, is_eager=True, callback=_print_version,
              help="Show the version and which compiled kernels this install has, then exit.")
def cli() -> None:
    """Sensorless collision detection for robot arms, from ordinary joint logs."""


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    # arcollide's own warnings are for users: one line like an error's; others keep Python's form
    if issubclass(category, ArcollideWarning):
        click.echo(f"arcollide: warning: {message}", err=True)
    else:
        _python_showwarning(message, category, filename, lineno, file, line)


_python_showwarning = warnings.showwarning


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the click group, map user errors to exit 2, warnings to one line."""
    # before anything imports numpy; arcollide/_pages.py says why and for which commands
    command = command_of(sys.argv[1:] if argv is None else argv)
    prefer_small_pages(command)
    keep_freed_memory(command)
    warnings.showwarning = _warning_line
    try:
        cli.main(args=argv, prog_name="arcollide", standalone_mode=False)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.ClickException as exc:
        # One line, like every other user error (click's own form takes four).
        where = ""
        ctx = getattr(exc, "ctx", None)
        if ctx is not None and ctx.command_path:
            where = f"{ctx.command_path}: "
        click.echo(f"arcollide: error: {where}{exc.format_message()}", err=True)
        sys.exit(exc.exit_code)
    except click.exceptions.Abort:
        click.echo("Aborted.", err=True)
        sys.exit(130)
    except ArcollideError as exc:
        click.echo(f"arcollide: error: {exc}", err=True)
        sys.exit(2)
    except BrokenPipeError:
        sys.exit(0)
    except OSError as exc:
        # A path the user gave cannot be written or read (no such directory,
        # permission, not a directory): their environment, not a bug.
        target = exc.filename if exc.filename is not None else ""
        click.echo(f"arcollide: error: cannot use {target}: {exc.strerror or exc}", err=True)
        sys.exit(2)
    sys.exit(0)
