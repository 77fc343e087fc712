"""Pinocchio models built independently of arcollide's dynamics, for cross-checks."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from arcollide.robot import RobotModel


def pinocchio_from_model(model: RobotModel) -> pin.Model:
    """A pinocchio model with the same joint frames and inertials as ``model``.

    Only the frames and inertial parameters are taken from ``model``; every
    dynamic quantity is then pinocchio's own computation.
    """
    pm = pin.Model()
    parent = 0
    for i, joint in enumerate(model.joints):
        placement = (model.base @ joint.origin) if i == 0 else joint.origin
        jid = pm.addJoint(
            parent,
            pin.JointModelRevoluteUnaligned(joint.axis),
            pin.SE3(placement[:3, :3].copy(), placement[:3, 3].copy()),
            joint.name,
        )
        pm.appendBodyToJoint(
            jid, pin.Inertia(joint.link.mass, joint.link.com.copy(), joint.link.inertia.copy()),
            pin.SE3.Identity(),
        )
        parent = jid
    pm.gravity = pin.Motion(np.asarray(model.gravity, dtype=float), np.zeros(3))
    return _with_armature(pm, model)


def _with_armature(pm: pin.Model, model: RobotModel) -> pin.Model:
    """Keep the drives' reflected inertia beside the model, added by :func:`reference_terms`.

    Pinocchio 3 adds ``model.armature`` to the mass matrix, 2.7 does not; added
    by hand (a diagonal in M and ``armature * q''`` in the torque) the
    reference is the same on every pinocchio.
    """
    pm.armature = np.zeros(pm.nv)
    pm.reflected = model.reflected_inertia.copy()  # plain attribute: read back by reference_terms
    return pm


def pinocchio_from_urdf(path, model: RobotModel) -> pin.Model:
    """Pinocchio's own URDF parse, with the drives' reflected inertia as armature."""
    pm = pin.buildModelFromUrdf(str(path))
    assert [pm.names[i] for i in range(1, pm.njoints)] == list(model.joint_names)
    pm.gravity = pin.Motion(np.asarray(model.gravity, dtype=float), np.zeros(3))
    return _with_armature(pm, model)


def reference_terms(pm: pin.Model, q, dq, ddq):
    """Per-sample pinocchio quantities: M, g, C, rnea, aba, joint poses."""
    data = pm.createData()
    reflected = np.asarray(getattr(pm, "reflected", np.zeros(pm.nv)))
    out = {k: [] for k in ("M", "g", "C", "tau", "ddq_fd", "poses")}
    for qi, dqi, ddqi in zip(q, dq, ddq):
        mass = pin.crba(pm, data, qi).copy()
        mass = np.triu(mass) + np.triu(mass, 1).T + np.diag(reflected)
        out["M"].append(mass)
        out["g"].append(pin.computeGeneralizedGravity(pm, data, qi).copy())
        out["C"].append(pin.computeCoriolisMatrix(pm, data, qi, dqi).copy())
        tau = pin.rnea(pm, data, qi, dqi, ddqi).copy() + reflected * ddqi
        out["tau"].append(tau)
        # forward dynamics of the same torque: pinocchio's bias term, the mass matrix with the rotors
        bias = pin.rnea(pm, data, qi, dqi, np.zeros(pm.nv)).copy()
        out["ddq_fd"].append(np.linalg.solve(mass, tau - bias))
        pin.forwardKinematics(pm, data, qi)
        out["poses"].append(np.stack([data.oMi[j].homogeneous.copy() for j in range(1, pm.njoints)]))
    return {k: np.array(v) for k, v in out.items()}


def reference_point_jacobian(pm: pin.Model, q, link: int, point):
    """Linear Jacobian (3, n) of a point fixed on joint ``link + 1``'s body."""
    data = pm.createData()
    jid = link + 1
    pin.computeJointJacobians(pm, data, q)
    pin.updateFramePlacements(pm, data)
    jac6 = pin.getJointJacobian(pm, data, jid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    pose = data.oMi[jid]
    offset = pose.rotation @ np.asarray(point) 
    skew = np.array([[0, -offset[2], offset[1]], [offset[2], 0, -offset[0]], [-offset[1], offset[0], 0]])
    return jac6[:3] - skew @ jac6[3:]
