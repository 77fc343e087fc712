"""The dynamics as linear functions of the inertial parameters (regressor form).

Every body ``k`` has ten standard inertial parameters in its own frame,

    pi_k = [m, m c_x, m c_y, m c_z, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]

(kg, kg m, kg m^2; rotational inertia about the frame *origin*, not the
COM), and each joint adds its reflected rotor inertia ``J_m G^2`` (kg m^2).
The bodies are the n links (link frames of :mod:`arcollide.robot.model`) and
a payload in the flange frame, rigidly attached to the last link. With the
parameter vector ``theta = [pi_0, ..., pi_{n-1}, pi_payload, rotor_0..rotor_{n-1}]``

    p(q, q')                 = Y_p(q, q') theta
    C(q, q')^T q' - g(q)     = Y_b(q, q') theta

which is what the momentum-form identification needs (no acceleration):
``p(t2) - p(t1) - integral Y_b dt`` times theta equals the integral of
``tau_m - tau_F`` over the window.

Derivation: the momentum of body j paired with a twist T (both about the
body frame origin in body axes, ``T = (w_t, v_t)``, ``V = (w_b, v_b)``) is

    h . T = m (v_t . v_b) + m c . (v_b x w_t + v_t x w_b) + w_t^T I_O w_b,

bilinear and symmetric in T and V. ``p_i`` pairs ``h_j`` (j >= i) with the
joint twist ``S_i``; ``(C^T q')_i`` pairs it with ``V_{i-1} x S_i``
(see :mod:`arcollide.robot.dynamics`).
"""

from __future__ import annotations

import numpy as np

from arcollide.robot.model import Inertial, RobotModel

PARAMS_PER_BODY = 10
PARAM_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")


def body_parameters(inertial: Inertial) -> np.ndarray:
    """The ten standard parameters of a body (inertia about its frame origin)."""
    m, c = inertial.mass, inertial.com
    i_o = inertial.inertia + m * (c @ c * np.eye(3) - np.outer(c, c))
    return np.array([m, *(m * c), i_o[0, 0], i_o[0, 1], i_o[0, 2], i_o[1, 1], i_o[1, 2], i_o[2, 2]])


def inertial_from_parameters(pi: np.ndarray) -> Inertial:
    """Mass, COM and COM inertia from ten standard parameters (mass must be > 0)."""
    m = float(pi[0])
    c = np.asarray(pi[1:4], dtype=float) / m
    i_o = np.array([[pi[4], pi[5], pi[6]], [pi[5], pi[7], pi[8]], [pi[6], pi[8], pi[9]]])
    return Inertial(m, c, i_o - m * (c @ c * np.eye(3) - np.outer(c, c)))


def pseudo_inertia(pi) -> np.ndarray:
    """4x4 pseudo-inertia matrix of ten parameters (PSD iff physically consistent).

    Wensing, Kim and Slotine (2017): ``[[Sigma, h], [h^T, m]]`` with
    ``Sigma = tr(I_O)/2 * 1 - I_O`` and ``h = m c``.
    """
    i_o = np.array([[pi[4], pi[5], pi[6]], [pi[5], pi[7], pi[8]], [pi[6], pi[8], pi[9]]])
    out = np.zeros((4, 4))
    out[:3, :3] = 0.5 * np.trace(i_o) * np.eye(3) - i_o
    out[:3, 3] = out[3, :3] = pi[1:4]
    out[3, 3] = pi[0]
    return out


def n_parameters(model: RobotModel) -> int:
    """Length of theta: ten per link, ten for the payload, one rotor inertia per joint."""
    return PARAMS_PER_BODY * (model.n + 1) + model.n


def parameter_labels(model: RobotModel) -> list[str]:
    """Human-readable name of every entry of theta."""
    labels = []
    for j in model.joints:
        labels += [f"{j.link_name or j.name}.{p}" for p in PARAM_NAMES]
    labels += [f"payload.{p}" for p in PARAM_NAMES]
    labels += [f"{j.name}.rotor" for j in model.joints]
    return labels


def nominal_parameters(model: RobotModel, payload: Inertial | None = None) -> np.ndarray:
    """theta of a model: its links, a payload (default none) and reflected rotor inertia."""
    parts = [body_parameters(j.link) for j in model.joints]
    parts.append(body_parameters(payload) if payload is not None else np.zeros(PARAMS_PER_BODY))
    parts.append(model.reflected_inertia)
    return np.concatenate(parts)


def _cross(a, b):
    return np.stack(
        (a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
         a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), axis=1,
    )


def _body(rot, origin, w, v_world_origin):
    """A world twist (w, v at the world origin) about a body origin, in body axes."""
    v_point = v_world_origin + _cross(w, origin)
    return np.einsum("nji,nj->ni", rot, w), np.einsum("nji,nj->ni", rot, v_point)


def _pairing(w_t, v_t, w_b, v_b):
    """Coefficients (N, 10) of h . T in the ten body parameters."""
    out = np.empty((w_t.shape[0], PARAMS_PER_BODY))
    out[:, 0] = np.einsum("ni,ni->n", v_t, v_b)
    out[:, 1:4] = _cross(v_b, w_t) + _cross(v_t, w_b)
    out[:, 4] = w_t[:, 0] * w_b[:, 0]
    out[:, 5] = w_t[:, 0] * w_b[:, 1] + w_t[:, 1] * w_b[:, 0]
    out[:, 6] = w_t[:, 0] * w_b[:, 2] + w_t[:, 2] * w_b[:, 0]
    out[:, 7] = w_t[:, 1] * w_b[:, 1]
    out[:, 8] = w_t[:, 1] * w_b[:, 2] + w_t[:, 2] * w_b[:, 1]
    out[:, 9] = w_t[:, 2] * w_b[:, 2]
    return out


def regressors(model: RobotModel, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Momentum and bias regressors.

    Parameters
    ----------
    model : RobotModel
    q, dq : ndarray, shape (N, n)
        Joint positions (rad) and velocities (rad/s).

    Returns
    -------
    y_p : ndarray, shape (N, n, P)
        ``p = y_p @ theta`` in kg m^2/s.
    y_b : ndarray, shape (N, n, P)
        ``C^T q' - g = y_b @ theta`` in N m.
    """
    from arcollide.robot.dynamics import link_poses

    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    n_samples, n = q.shape
    poses = link_poses(model, q)
    # Joint axes and origins in world: the link frame before its own turn has the
    # same origin and the same axis direction (the turn is about that axis).
    n_par = n_parameters(model)
    y_p = np.zeros((n_samples, n, n_par))
    y_b = np.zeros((n_samples, n, n_par))
    axes, origins = [], []
    for i, joint in enumerate(model.joints):
        rot = poses[:, i, :3, :3]
        axes.append(rot @ joint.axis)
        origins.append(poses[:, i, :3, 3])
    # Body frames: the n links and the payload (flange frame on the last link).
    flange = poses[:, -1] @ model.tool
    body_rot = [poses[:, j, :3, :3] for j in range(n)] + [flange[:, :3, :3]]
    body_org = [poses[:, j, :3, 3] for j in range(n)] + [flange[:, :3, 3]]
    body_joint = list(range(n)) + [n - 1]
    # Twists at the world origin: joint twists S_i, body twists V_j, W_i = V_{i-1} x S_i.
    s_w = axes
    s_v = [_cross(o, z) for o, z in zip(origins, axes)]
    v_w, v_v = [], []
    w_acc = np.zeros((n_samples, 3))
    v_acc = np.zeros((n_samples, 3))
    ww, wv = [], []
    for i in range(n):
        ww.append(_cross(w_acc, s_w[i]))
        wv.append(_cross(w_acc, s_v[i]) + _cross(v_acc, s_w[i]))
        w_acc = w_acc + s_w[i] * dq[:, i : i + 1]
        v_acc = v_acc + s_v[i] * dq[:, i : i + 1]
        v_w.append(w_acc)
        v_v.append(v_acc)
    gravity = np.broadcast_to(model.gravity, (n_samples, 3))
    for b, (rot, org, j) in enumerate(zip(body_rot, body_org, body_joint)):
        cols = slice(PARAMS_PER_BODY * b, PARAMS_PER_BODY * (b + 1))
        w_b, v_b = _body(rot, org, v_w[j], v_v[j])
        for i in range(j + 1):
            w_t, v_t = _body(rot, org, s_w[i], s_v[i])
            y_p[:, i, cols] = _pairing(w_t, v_t, w_b, v_b)
            w_t, v_t = _body(rot, org, ww[i], wv[i])
            y_b[:, i, cols] = _pairing(w_t, v_t, w_b, v_b)
            # -g_i = z_i . ((m (o_b - o_i) + R mc) x g)
            lever = org - origins[i]
            y_b[:, i, cols.start] += np.einsum("ni,ni->n", axes[i], _cross(lever, gravity))
            y_b[:, i, cols.start + 1 : cols.start + 4] += np.einsum(
                "nji,nj->ni", rot, _cross(gravity, axes[i])
            )
    rotor = PARAMS_PER_BODY * (n + 1)
    y_p[:, np.arange(n), rotor + np.arange(n)] = dq
    return y_p, y_b
