"""Robot models from a TOML file with a DH table.

File layout (angles in rad, or strings such as ``"pi/2"``, ``"-pi/2"``,
``"pi"``; lengths in m)::

    name = "AR10"
    convention = "standard"        # or "modified" (Craig)
    gravity = [0.0, 0.0, -9.81]    # optional, m/s^2, world frame

    [[joints]]
    name = "joint_1"
    a = 0.0
    alpha = "pi/2"
    d = 0.1807
    offset = "pi/2"                # theta_i = q_i + offset
    mass = 7.37                    # link i, kg
    com = [0.0, -0.03, 0.0]        # m, in DH frame i
    inertia = [Ixx, Iyy, Izz, Ixy, Ixz, Iyz]   # kg m^2 about the COM, frame i axes
    rotor_inertia = 6.5e-5         # optional, kg m^2, motor side
    gear_ratio = 160.0             # optional
    torque_constant = 0.11         # optional, N m/A, motor side
    q_min = -6.283                 # optional limits: rad, rad/s, N m
    q_max = 6.283
    dq_max = 2.094
    tau_max = 330.0

    [tool]                         # optional flange offset after the last DH frame
    xyz = [0.0, 0.0, 0.0]
    rpy = [0.0, 0.0, 0.0]

    [payload]                      # optional, in the flange frame
    mass = 1.0
    com = [0.0, 0.0, 0.05]
    inertia = [0.001, 0.001, 0.001, 0.0, 0.0, 0.0]

Standard convention: ``A_i = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``,
joint i turns about z of frame i-1, link i's parameters are given in frame i.
Modified convention: ``A_i = Rx(alpha_i) Tx(a_i) Rz(q_i + offset_i) Tz(d_i)``
where row i holds ``a_{i-1}, alpha_{i-1}`` in Craig's notation; link i's
parameters are given in frame i.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from arcollide._fileio import read_toml
from arcollide.errors import RobotError
from arcollide.robot.model import Inertial, Joint, RobotModel

_PI_EXPR = re.compile(
    r"^\s*(?P<sign>[-+])?\s*(?P<num>\d+(?:\.\d*)?)?\s*\*?\s*pi\s*(?:/\s*(?P<den>\d+(?:\.\d*)?))?\s*$"
)


def parse_angle(value: Any, where: str) -> float:
    """An angle in rad from a number or a string like ``"-pi/2"`` or ``"2*pi/3"``."""
    if isinstance(value, bool):
        raise RobotError(f"{where}: expected an angle, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str):
        m = _PI_EXPR.match(value)
        if m:
            num = float(m.group("num") or 1.0)
            den = float(m.group("den") or 1.0)
            return (-1.0 if m.group("sign") == "-" else 1.0) * num * math.pi / den
        try:
            return float(value)
        except ValueError:
            pass
    raise RobotError(f"{where}: cannot read angle {value!r} (use rad or e.g. \"pi/2\")")


def rot_x(angle: float) -> np.ndarray:
    """Homogeneous rotation about x by ``angle`` rad."""
    c, s = math.cos(angle), math.sin(angle)
    t = np.eye(4)
    t[1:3, 1:3] = [[c, -s], [s, c]]
    return t


def rot_z(angle: float) -> np.ndarray:
    """Homogeneous rotation about z by ``angle`` rad."""
    c, s = math.cos(angle), math.sin(angle)
    t = np.eye(4)
    t[0:2, 0:2] = [[c, -s], [s, c]]
    return t


def translation(x: float, y: float, z: float) -> np.ndarray:
    """Homogeneous translation in m."""
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def rpy_matrix(xyz, rpy) -> np.ndarray:
    """Pose from translation (m) and URDF roll-pitch-yaw (rad): ``Rz(y) Ry(p) Rx(r)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    t = np.eye(4)
    t[:3, :3] = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    t[:3, 3] = [float(v) for v in xyz]
    return t


def _number(table: dict, key: str, where: str, default: float | None = None) -> float:
    if key not in table:
        if default is None:
            raise RobotError(f"{where}: missing key '{key}'")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RobotError(f"{where}: '{key}' must be a number, got {value!r}")
    if not math.isfinite(value):
        raise RobotError(f"{where}: '{key}' is {value}")
    return float(value)


def _vector(table: dict, key: str, size: int, where: str) -> np.ndarray:
    value = table.get(key)
    if value is None:
        raise RobotError(f"{where}: missing key '{key}'")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RobotError(f"{where}: '{key}' must be {size} numbers, got {value!r}") from None
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise RobotError(f"{where}: '{key}' must be {size} finite numbers, got {value!r}")
    return arr


def read_inertial(table: dict, where: str) -> Inertial:
    """Mass (kg), COM (m) and inertia 6-vector (kg m^2) of one TOML table."""
    mass = _number(table, "mass", where)
    if mass < 0:
        raise RobotError(f"{where}: mass is negative ({mass} kg)")
    return Inertial.from_vector(mass, _vector(table, "com", 3, where), _vector(table, "inertia", 6, where))


def load_dh_toml(path: Path) -> RobotModel:
    """Load a DH-table TOML robot model (see the module docstring)."""
    doc = read_toml(path, RobotError, "robot model")
    where = str(path)
    convention = doc.get("convention", "standard")
    if convention not in ("standard", "modified"):
        raise RobotError(f"{where}: convention must be 'standard' or 'modified', got {convention!r}")
    rows = doc.get("joints")
    if not isinstance(rows, list) or not rows:
        raise RobotError(f"{where}: no [[joints]] table")
    fixed = []  # the q-independent part of each DH transform
    parsed = []
    for k, row in enumerate(rows):
        rw = f"{where}: joints[{k}]"
        name = row.get("name")
        if not isinstance(name, str) or not name:
            raise RobotError(f"{rw}: missing 'name'")
        rw = f"{where}: joint {name}"
        a = _number(row, "a", rw)
        d = _number(row, "d", rw)
        alpha = parse_angle(row.get("alpha", 0.0), f"{rw} alpha")
        offset = parse_angle(row.get("offset", 0.0), f"{rw} offset")
        if convention == "standard":
            fixed.append(rot_z(offset) @ translation(0, 0, d) @ translation(a, 0, 0) @ rot_x(alpha))
        else:
            fixed.append(rot_x(alpha) @ translation(a, 0, 0) @ rot_z(offset) @ translation(0, 0, d))
        parsed.append((name, row, rw))

    tool_extra = np.eye(4)
    if "tool" in doc:
        tool = doc["tool"]
        tool_extra = rpy_matrix(
            _vector(tool, "xyz", 3, f"{where}: [tool]") if "xyz" in tool else np.zeros(3),
            _vector(tool, "rpy", 3, f"{where}: [tool]") if "rpy" in tool else np.zeros(3),
        )

    joints = []
    for k, (name, row, rw) in enumerate(parsed):
        inertial = read_inertial(row, rw)
        if convention == "standard":
            origin = fixed[k - 1] if k > 0 else np.eye(4)
            # Link k's frame here is frame k-1 turned by q_k; DH frame k sits at fixed[k] in it.
            inertial = inertial.transformed(fixed[k])
        else:
            origin = fixed[k]
        drive = {
            key: _number(row, key, rw, default)
            for key, default in (
                ("rotor_inertia", 0.0), ("gear_ratio", 1.0), ("torque_constant", 0.0),
                ("q_min", -math.inf), ("q_max", math.inf), ("dq_max", math.inf), ("tau_max", math.inf),
            )
        }
        if drive["rotor_inertia"] < 0:
            raise RobotError(f"{rw}: rotor_inertia is negative")
        if drive["gear_ratio"] <= 0:
            raise RobotError(f"{rw}: gear_ratio must be positive")
        joints.append(Joint(name=name, origin=origin, axis=(0.0, 0.0, 1.0), link=inertial,
                            link_name=f"link_{k + 1}", **drive))
    tool_pose = (fixed[-1] if convention == "standard" else np.eye(4)) @ tool_extra
    gravity = _vector(doc, "gravity", 3, where) if "gravity" in doc else np.array([0.0, 0.0, -9.81])
    model = RobotModel(
        name=str(doc.get("name", path.stem)), joints=tuple(joints), tool=tool_pose, gravity=gravity,
        source=path, source_format="dh-toml",
        metadata={
            "document": doc,
            "convention": convention,
            # Pose of DH frame k in link k's frame: to write link parameters back in DH frames.
            "dh_frames": [fixed[k] if convention == "standard" else np.eye(4) for k in range(len(joints))],
        },
    )
    if "payload" in doc:
        payload = read_inertial(doc["payload"], f"{where}: [payload]")
        model = model.with_payload(payload)
        model = replace(model, metadata={**model.metadata, "payload": payload})
    return model
