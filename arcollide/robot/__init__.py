"""Robot models (URDF, DH TOML) and batched rigid-body dynamics."""

from __future__ import annotations

from pathlib import Path

from arcollide._storage import as_path
from arcollide.errors import RobotError
from arcollide.robot.model import Inertial, Joint, RobotModel


def load_robot(path, base: str | None = None, tip: str | None = None) -> RobotModel:
    """Load a robot model from a URDF (``.urdf``) or a DH-table TOML (``.toml``).

    Parameters
    ----------
    path : str or Path
        Model file.
    base, tip : str, optional
        URDF link names bounding the serial chain where it is ambiguous.

    Raises
    ------
    RobotError
        With one line naming the file and what is wrong.
    """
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


__all__ = ["Inertial", "Joint", "RobotModel", "load_robot"]
