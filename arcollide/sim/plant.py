"""Fast rigid-body terms of one robot for the simulator's inner loop.

:mod:`arcollide.robot.dynamics` evaluates long logs in batches and pays a few
hundred microseconds of numpy overhead per call; the closed-loop simulator
calls the dynamics once per 1 ms control step, 600 000 times for a 10-minute
log, where that overhead dominates (measured: ``forward_dynamics`` of a
6-joint arm takes about 2 ms per single sample). :class:`RigidBodyKernel`
computes the same ``M(q)`` and ``C(q, q') q' + g(q)`` with every link handled
at once (arrays over link pairs instead of a Python loop over links), for a
batch of B independent robots (one per simulated log). It is tested against
:mod:`arcollide.robot.dynamics` in ``tests/test_sim_plant.py``.

Conventions are those of :class:`arcollide.robot.model.RobotModel`: link
``i``'s frame is joint ``i``'s frame rotated by ``q_i`` about the joint axis,
reflected rotor inertia ``J_m G^2`` is added to the diagonal of M only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arcollide.robot.model import RobotModel


def _skew(v: np.ndarray) -> np.ndarray:
    """Skew matrices (..., 3, 3) of vectors (..., 3): ``_skew(a) @ b = a x b``."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis, cheaper than np.cross for small arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


@dataclass
class KernelFrames:
    """World-frame kinematics of B robots at one instant.

    Attributes
    ----------
    rot : ndarray, shape (B, n, 3, 3)
        Link orientations.
    origin : ndarray, shape (B, n, 3)
        Joint origins in m (a point on each joint axis, fixed in link i).
    axis : ndarray, shape (B, n, 3)
        Unit joint axes.
    """

    rot: np.ndarray
    origin: np.ndarray
    axis: np.ndarray


class RigidBodyKernel:
    """Mass matrix and bias torque of one robot model for B samples at once.

    Parameters
    ----------
    model : RobotModel
        The robot whose dynamics to evaluate (for the simulator: the true,
        perturbed model with payload and rotor inertia).
    """

    def __init__(self, model: RobotModel) -> None:
        n = model.n
        self.n = n
        self.model = model
        axes = np.array([j.axis for j in model.joints])
        origins = np.array([j.origin for j in model.joints])
        skew = _skew(axes)
        # Joint transform at angle q: origin[:3,:3] @ Rot(axis, q), Rodrigues
        # split into constant parts so all joints are built in three array ops.
        self._a0 = origins[:, :3, :3].copy()
        self._a1 = origins[:, :3, :3] @ skew
        self._a2 = origins[:, :3, :3] @ skew @ skew
        self._p0 = origins[:, :3, 3].copy()
        self._axes = axes
        self._base = model.base.copy()
        self.mass = np.array([j.link.mass for j in model.joints])
        self._com = np.array([j.link.com for j in model.joints])
        self._inertia = np.array([j.link.inertia for j in model.joints])
        self.reflected = model.reflected_inertia.copy()
        self.gravity = model.gravity.copy()
        # lower[i, j]: joint j moves link i.
        self._lower = np.tril(np.ones((n, n)))
        self._upper_mask = np.triu(np.ones((n, n), dtype=bool))

    # -- kinematics -------------------------------------------------------------
    def frames(self, q: np.ndarray) -> KernelFrames:
        """World frames of every link, for positions ``q`` (B, n) in rad."""
        b = q.shape[0]
        s = np.sin(q)[..., None, None]
        c = np.cos(q)[..., None, None]
        local = np.zeros((b, self.n, 4, 4))
        local[..., :3, :3] = self._a0 + s * self._a1 + (1.0 - c) * self._a2
        local[..., :3, 3] = self._p0
        local[..., 3, 3] = 1.0
        poses = np.empty((b, self.n, 4, 4))
        pose = np.broadcast_to(self._base, (b, 4, 4))
        for i in range(self.n):
            pose = pose @ local[:, i]
            poses[:, i] = pose
        rot = poses[..., :3, :3]
        origin = poses[..., :3, 3]
        axis = (rot @ self._axes[:, :, None])[..., 0]
        return KernelFrames(rot, origin, axis)

    def point_jacobian(self, fr: KernelFrames, link: int, point: np.ndarray) -> np.ndarray:
        """Linear Jacobian (B, 3, n) of a point (m, link frame) fixed on ``link``."""
        x = fr.rot[:, link] @ point + fr.origin[:, link]
        jac = _cross(fr.axis, x[:, None, :] - fr.origin)  # (B, n, 3)
        jac[:, link + 1 :] = 0.0
        return np.swapaxes(jac, 1, 2)

    def point_position(self, fr: KernelFrames, link: int, point: np.ndarray) -> np.ndarray:
        """World position (B, 3) in m of a point fixed on ``link``."""
        return fr.rot[:, link] @ point + fr.origin[:, link]

    # -- dynamics ---------------------------------------------------------------
    def terms(self, q: np.ndarray, dq: np.ndarray):
        """``M(q)`` (B, n, n) in kg m^2 and ``C(q,q') q' + g(q)`` (B, n) in N m.

        Parameters
        ----------
        q, dq : ndarray, shape (B, n)
            Positions in rad and velocities in rad/s.

        Returns
        -------
        mass_matrix : ndarray, shape (B, n, n)
        bias : ndarray, shape (B, n)
        frames : KernelFrames
        """
        fr = self.frames(q)
        rot, o, z = fr.rot, fr.origin, fr.axis
        com = o + np.einsum("bnij,nj->bni", rot, self._com)
        iw = rot @ self._inertia @ np.swapaxes(rot, -1, -2)  # (B, n, 3, 3)
        lower = self._lower
        # Pairs (i, j): link i, joint j.
        d = com[:, :, None, :] - o[:, None, :, :]  # (B, i, j, 3)
        z_skew = _skew(z)  # cross products over link pairs as one einsum each
        jv = np.einsum("bjkl,bijl->bijk", z_skew, d) * lower[None, :, :, None]
        mass = np.einsum("i,bijd,bikd->bjk", self.mass, jv, jv)
        composite = np.cumsum(iw[:, ::-1], axis=1)[:, ::-1]  # sum over links i >= k
        rotational = np.einsum("bjd,bkde,bke->bjk", z, composite, z)  # valid for j <= k
        rotational = np.where(self._upper_mask, rotational, np.swapaxes(rotational, 1, 2))
        mass = mass + rotational
        idx = np.arange(self.n)
        mass[:, idx, idx] += self.reflected

        # Velocity-product accelerations (q'' = 0) of every COM.
        zdq = z * dq[..., None]
        omega = np.cumsum(zdq, axis=1)
        dz = _cross(omega, z)  # joint axis rate; omega_i x z_i = omega_{i-1} x z_i
        alpha = np.cumsum(dz * dq[..., None], axis=1)
        v_com = np.einsum("bijd,bj->bid", jv, dq)
        # Velocity of each joint origin o_j (fixed in link j).
        do = o[:, :, None, :] - o[:, None, :, :]  # (B, j, k, 3)
        jo = np.einsum("bkld,bjkd->bjkl", z_skew, do) * lower[None, :, :, None]
        v_org = np.einsum("bjkd,bk->bjd", jo, dq)
        rel_v = v_com[:, :, None, :] - v_org[:, None, :, :]
        weights = lower * dq[:, None, :]  # (B, i, j)
        a_com = np.einsum("bjkl,bijl,bij->bik", _skew(dz), d, weights) + np.einsum(
            "bjkl,bijl,bij->bik", z_skew, rel_v, weights
        )
        force = self.mass[None, :, None] * (a_com - self.gravity)
        bias = np.einsum("bijd,bid->bj", jv, force)
        iw_w = np.einsum("bnij,bnj->bni", iw, omega)
        moment = np.einsum("bnij,bnj->bni", iw, alpha) + _cross(omega, iw_w)
        moment_sum = np.cumsum(moment[:, ::-1], axis=1)[:, ::-1]
        bias = bias + np.einsum("bjd,bjd->bj", z, moment_sum)
        return mass, bias, fr

    def energy(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Kinetic plus potential energy (B,) in J (potential zero at the base)."""
        mass, _bias, fr = self.terms(q, dq)
        com = fr.origin + np.einsum("bnij,nj->bni", fr.rot, self._com)
        kinetic = 0.5 * np.einsum("bj,bjk,bk->b", dq, mass, dq)
        potential = -np.einsum("n,bnd,d->b", self.mass, com, self.gravity)
        return kinetic + potential
