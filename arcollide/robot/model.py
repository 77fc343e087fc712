"""Kinematic chain with inertial and drive parameters: :class:`RobotModel`.

One type for every source (URDF, DH table in TOML). Each joint ``i`` is
revolute and carries link ``i``, the body it moves:

* ``joints[i].origin`` (4, 4): pose of joint ``i``'s frame in the frame of
  link ``i - 1`` (in the base frame for ``i = 0``) at ``q_i = 0``;
* ``joints[i].axis`` (3,): unit rotation axis in that joint frame;
* link ``i``'s frame is the joint frame rotated by ``q_i`` about the axis,
  and its inertial parameters are expressed in that frame.

This is URDF's convention; DH tables are converted to it on loading (see
:mod:`arcollide.robot.dh`). ``tool`` is the fixed pose of the flange in the
frame of the last link.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from arcollide.errors import RobotError


@dataclass(frozen=True, eq=False)
class Inertial:
    """Rigid-body inertial parameters of one link.

    Attributes
    ----------
    mass : float
        Mass in kg.
    com : ndarray, shape (3,)
        Centre of mass in m, in the link frame.
    inertia : ndarray, shape (3, 3)
        Rotational inertia about the centre of mass in kg m^2, link frame axes.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "com", np.asarray(self.com, dtype=float).reshape(3))
        object.__setattr__(self, "inertia", np.asarray(self.inertia, dtype=float).reshape(3, 3))

    @staticmethod
    def from_vector(mass: float, com, inertia6) -> Inertial:
        """From ``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` (kg m^2, about the COM)."""
        ixx, iyy, izz, ixy, ixz, iyz = (float(x) for x in inertia6)
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        return Inertial(mass, com, inertia)

    def inertia_vector(self) -> np.ndarray:
        """``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]`` in kg m^2 about the COM."""
        i = self.inertia
        return np.array([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])

    def transformed(self, transform: np.ndarray) -> Inertial:
        """The same body expressed in a frame where this frame has pose ``transform``."""
        rot = transform[:3, :3]
        return Inertial(self.mass, rot @ self.com + transform[:3, 3], rot @ self.inertia @ rot.T)

    def combined(self, other: Inertial) -> Inertial:
        """Two bodies rigidly joined, both expressed in the same frame."""
        mass = self.mass + other.mass
        if mass <= 0.0:
            return Inertial(0.0, np.zeros(3), np.zeros((3, 3)))
        com = (self.mass * self.com + other.mass * other.com) / mass
        inertia = np.zeros((3, 3))
        for body in (self, other):
            d = body.com - com
            inertia += body.inertia + body.mass * (d @ d * np.eye(3) - np.outer(d, d))
        return Inertial(mass, com, inertia)


@dataclass(frozen=True, eq=False)
class Joint:
    """One revolute joint and its drive.

    Attributes
    ----------
    name : str
        Joint name, as in the logs.
    origin : ndarray, shape (4, 4)
        Joint frame in the previous link's frame at zero angle.
    axis : ndarray, shape (3,)
        Unit rotation axis in the joint frame.
    link : Inertial
        Inertial parameters of the link this joint moves, in its link frame.
    link_name : str
        Name of that link.
    rotor_inertia : float
        Motor rotor inertia on the motor side in kg m^2; the joint sees
        ``rotor_inertia * gear_ratio**2``.
    gear_ratio : float
        Motor turns per joint turn (dimensionless).
    torque_constant : float
        Motor torque constant in N m/A (motor side); joint torque from current
        is ``current * torque_constant * gear_ratio``.
    q_min, q_max : float
        Position limits in rad.
    dq_max : float
        Velocity limit in rad/s.
    tau_max : float
        Torque limit at the joint output in N m.
    """

    name: str
    origin: np.ndarray
    axis: np.ndarray
    link: Inertial
    link_name: str = ""
    rotor_inertia: float = 0.0
    gear_ratio: float = 1.0
    torque_constant: float = 0.0
    q_min: float = -np.inf
    q_max: float = np.inf
    dq_max: float = np.inf
    tau_max: float = np.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", np.asarray(self.origin, dtype=float).reshape(4, 4))
        axis = np.asarray(self.axis, dtype=float).reshape(3)
        norm = np.linalg.norm(axis)
        if not norm > 0:
            raise RobotError(f"joint {self.name}: rotation axis is zero")
        object.__setattr__(self, "axis", axis / norm)


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A serial chain of revolute joints with inertial and drive parameters.

    Attributes
    ----------
    name : str
        Robot name.
    joints : tuple of Joint
        From base to tip.
    base : ndarray, shape (4, 4)
        Pose of the first joint's parent frame in the world frame.
    tool : ndarray, shape (4, 4)
        Flange pose in the last link's frame.
    gravity : ndarray, shape (3,)
        Gravity acceleration in the world frame in m/s^2.
    source : Path, optional
        File the model was loaded from.
    source_format : str
        ``"urdf"`` or ``"dh-toml"``; writers keep the format of the input.
    metadata : dict
        Format-specific extras needed to write the model back (DH rows,
        the URDF document, provenance, ...).
    """

    name: str
    joints: tuple[Joint, ...]
    base: np.ndarray = field(default_factory=lambda: np.eye(4))
    tool: np.ndarray = field(default_factory=lambda: np.eye(4))
    gravity: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, -9.81]))
    source: Path | None = None
    source_format: str = ""
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "joints", tuple(self.joints))
        if not self.joints:
            raise RobotError(f"{self.source or self.name}: the model has no moving joints")
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise RobotError(f"{self.source or self.name}: duplicate joint names {names}")
        object.__setattr__(self, "base", np.asarray(self.base, dtype=float).reshape(4, 4))
        object.__setattr__(self, "tool", np.asarray(self.tool, dtype=float).reshape(4, 4))
        object.__setattr__(self, "gravity", np.asarray(self.gravity, dtype=float).reshape(3))

    # -- plain views as arrays ------------------------------------------------
    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names from base to tip."""
        return tuple(j.name for j in self.joints)

    def _arr(self, attr: str) -> np.ndarray:
        return np.array([getattr(j, attr) for j in self.joints], dtype=float)

    @property
    def rotor_inertia(self) -> np.ndarray:
        """Motor-side rotor inertia per joint in kg m^2, shape (n,)."""
        return self._arr("rotor_inertia")

    @property
    def gear_ratio(self) -> np.ndarray:
        """Gear ratio per joint, shape (n,)."""
        return self._arr("gear_ratio")

    @property
    def torque_constant(self) -> np.ndarray:
        """Motor torque constant per joint in N m/A, shape (n,)."""
        return self._arr("torque_constant")

    @property
    def reflected_inertia(self) -> np.ndarray:
        """Rotor inertia seen at the joint, ``J_m G^2``, in kg m^2, shape (n,)."""
        return self.rotor_inertia * self.gear_ratio**2

    @property
    def q_min(self) -> np.ndarray:
        """Lower position limits in rad, shape (n,)."""
        return self._arr("q_min")

    @property
    def q_max(self) -> np.ndarray:
        """Upper position limits in rad, shape (n,)."""
        return self._arr("q_max")

    @property
    def dq_max(self) -> np.ndarray:
        """Velocity limits in rad/s, shape (n,)."""
        return self._arr("dq_max")

    @property
    def tau_max(self) -> np.ndarray:
        """Torque limits in N m, shape (n,)."""
        return self._arr("tau_max")

    @property
    def masses(self) -> np.ndarray:
        """Link masses in kg, shape (n,)."""
        return np.array([j.link.mass for j in self.joints])

    @property
    def where(self) -> str:
        """The model's file for error messages, or its name."""
        return str(self.source) if self.source is not None else self.name

    # -- derived models ---------------------------------------------------------
    def with_links(self, links: list[Inertial] | tuple[Inertial, ...]) -> RobotModel:
        """A copy with every link's inertial parameters replaced (same frames)."""
        if len(links) != self.n:
            raise RobotError(f"{self.where}: expected {self.n} link inertials, got {len(links)}")
        joints = tuple(replace(j, link=link) for j, link in zip(self.joints, links))
        return replace(self, joints=joints, metadata=dict(self.metadata))

    def with_rotor_inertia(self, rotor_inertia) -> RobotModel:
        """A copy with motor-side rotor inertias (kg m^2, shape (n,)) replaced."""
        values = np.broadcast_to(np.asarray(rotor_inertia, dtype=float), (self.n,))
        joints = tuple(replace(j, rotor_inertia=float(v)) for j, v in zip(self.joints, values))
        return replace(self, joints=joints, metadata=dict(self.metadata))

    def with_payload(self, payload: Inertial) -> RobotModel:
        """A copy with a payload rigidly attached at the flange.

        Parameters
        ----------
        payload : Inertial
            Payload mass (kg), centre of mass (m) and inertia about it
            (kg m^2), expressed in the flange frame.
        """
        last = self.joints[-1]
        in_link = payload.transformed(self.tool)
        links = [j.link for j in self.joints[:-1]] + [last.link.combined(in_link)]
        return self.with_links(links)

    def reordered_indices(self, names) -> np.ndarray:
        """Indices of this model's joints in ``names`` (raises on mismatch)."""
        names = list(names)
        missing = [n for n in self.joint_names if n not in names]
        if missing:
            raise RobotError(f"{self.where}: joints {missing} not among {names}")
        return np.array([names.index(n) for n in self.joint_names])
