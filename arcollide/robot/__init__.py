"""Robot models (URDF, DH TOML) and batched rigid-body dynamics."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from arcollide._storage import as_path
from arcollide.errors import RobotError
from arcollide.robot.model import Inertial, Joint, RobotModel


@dataclass(frozen=True)
class RobotFile(os.PathLike):
    """A robot model file and, for a URDF whose chain is ambiguous, the links that bound it.

    It is a path-like (``os.fspath`` gives the file), so it travels wherever a
    model's path does (worker processes, provenance hashes) and
    :func:`load_robot` applies ``base`` and ``tip`` on every load: what the
    CLI's ``--robot FILE --base LINK --tip LINK`` hands to the library.

    Attributes
    ----------
    path : Path or str
        The file, or an fsspec URL.
    base, tip : str or None
        URDF link names (None: the chain's own root, or its single end).
    """

    path: Path | str
    base: str | None = None
    tip: str | None = None

    def __fspath__(self) -> str:
        return str(self.path)

    def __str__(self) -> str:
        return str(self.path)


def load_robot(path, base: str | None = None, tip: str | None = None) -> RobotModel:
    """Load a robot model from a URDF (``.urdf``) or a DH-table TOML (``.toml``).

    Parameters
    ----------
    path : str, Path or RobotFile
        Model file (a :class:`RobotFile` also names the chain's links).
    base, tip : str, optional
        URDF link names bounding the serial chain where it is ambiguous
        (they override a RobotFile's).

    Raises
    ------
    RobotError
        With one line naming the file and what is wrong.
    """
    if isinstance(path, RobotFile):
        base = base if base is not None else path.base
        tip = tip if tip is not None else path.tip
        path = path.path
    path = as_path(path)
    if path.is_dir():
        raise RobotError(f"{path}: is a directory, expected a robot model file (.urdf or .toml)")
    if not path.is_file():
        hint = "" if path.is_absolute() else f" (relative to the working directory {Path.cwd()}; pass --robot)"
        raise RobotError(f"No such robot model file: {path}{hint}")
    suffix = path.suffix.lower()
    if suffix == ".toml":
        from arcollide.robot.dh import load_dh_toml

        return load_dh_toml(path)
    if suffix in (".urdf", ".xml"):
        from arcollide.robot.urdf import load_urdf

        return load_urdf(path, base=base, tip=tip)
    raise RobotError(f"{path}: unknown robot model format '{suffix}' (expected .urdf or .toml)")


__all__ = ["Inertial", "Joint", "RobotFile", "RobotModel", "load_robot"]
