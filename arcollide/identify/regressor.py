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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arcollide.robot.model import Inertial, RobotModel
from arcollide.robot.parameters import PARAM_NAMES, PARAMS_PER_BODY, body_parameters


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


# -- what the regressor can and cannot tell apart ------------------------------------
#
# Some parameter directions change no joint torque on any motion: link 1's mass
# (its frame turns about a fixed axis through its origin), a rotor and the link
# inertia its joint turns the same way, a payload and the link it sits on. The
# data then determine only combinations of parameters, the base parameters
# (Gautier 1990; Khalil and Dombre, Modeling, Identification and Control of
# Robots, ch. 12). They are found numerically from the regressor on random
# states, which are generic: every dependency of the dynamics holds there, and
# (with probability one) no other.

STRUCTURE_SAMPLES = 100
"""Random states the structure is computed on: 2 n rows each, far more than the 10 (n + 1) + n columns."""
STRUCTURE_SEED = 20260
"""Seed of those random states (any seed gives the same structure)."""
RANK_TOLERANCE = 1e-6
"""Singular values (column-scaled stacked regressor) below this fraction of the largest are zero.

Exact dependencies come out at 1e-16; the UR5e URDF's pi/2 written to ten
digits leaves its rotor-link dependency at 1.6e-8; the weakest real
combination of either bundled model is at 1.2e-4."""
COEFFICIENT_TOLERANCE = 1e-4
"""Terms of a group whose (scaled, dimensionless) coefficient is below this are dropped, and a combination
counts as determined when its component along the undetermined directions is below this fraction of it:
rounded numbers in a model file leave such traces (up to 4e-5 from the UR5e URDF's ten-digit angles), while
a parameter that is not determined has a component of 1e-2 or more."""
KHALIL_ORDER = (9, 4, 5, 6, 8, 1, 2, 7, 3, 0)
"""A body's parameters in the order Khalil's grouping keeps them (Izz, Ixx, Ixy, Ixz, Iyz, mx, my) before the
ones it folds into the previous link (Iyy, mz, m); indices into :data:`PARAM_NAMES`."""


def stacked_regressor(model: RobotModel, unloaded: bool = False,
                      n_samples: int = STRUCTURE_SAMPLES, seed: int = STRUCTURE_SEED) -> np.ndarray:
    """Momentum and bias regressors on random states, stacked: (2 n n_samples, P), SI units.

    Parameters
    ----------
    model : RobotModel
    unloaded : bool
        Also the same rows with the payload columns zeroed: the structure of
        data that hold logs of the arm with and without its payload.
    n_samples : int
        Random states (joint angles uniform in +-pi rad, velocities in +-1 rad/s).
    seed : int
        Their seed.
    """
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n_samples, model.n))
    dq = rng.uniform(-1.0, 1.0, (n_samples, model.n))
    y_p, y_b = regressors(model, q, dq)
    rows = np.concatenate((y_p.reshape(-1, y_p.shape[-1]), y_b.reshape(-1, y_b.shape[-1])))
    if unloaded:
        bare = rows.copy()
        bare[:, PARAMS_PER_BODY * model.n : PARAMS_PER_BODY * (model.n + 1)] = 0.0
        rows = np.concatenate((rows, bare))
    return rows


@dataclass(frozen=True)
class ParameterGroup:
    """A combination of parameters the joint torques determine: ``sum(coefficients * theta[members])``.

    Attributes
    ----------
    members : tuple of int
        Indices into theta; the first is the parameter the group is named for.
    coefficients : ndarray, shape (len(members),)
        In the units that make every term that parameter's unit (the first is 1).
    """

    members: tuple[int, ...]
    coefficients: np.ndarray

    @property
    def key(self) -> int:
        """Index of the parameter the group is named for."""
        return self.members[0]

    @property
    def alone(self) -> bool:
        """The parameter is determined on its own."""
        return len(self.members) == 1

    def vector(self, n_par: int) -> np.ndarray:
        """The combination as a dense vector over theta, shape (n_par,)."""
        out = np.zeros(n_par)
        out[list(self.members)] = self.coefficients
        return out

    def describe(self, labels: Sequence[str]) -> str:
        """``"joint_2.rotor + link_2.Izz + 0.6127 link_2.my"`` (labels of :func:`parameter_labels`)."""
        parts = []
        for k, (m, c) in enumerate(zip(self.members, self.coefficients)):
            size = "" if np.isclose(abs(c), 1.0, rtol=1e-4) else f"{abs(c):.4g} "
            sign = ("- " if c < 0 else "+ ") if k else ("-" if c < 0 else "")
            parts.append(f"{sign}{size}{labels[m]}")
        return " ".join(parts)


@dataclass
class Structure:
    """Which parameter combinations any motion of a model can determine.

    Attributes
    ----------
    scale : ndarray, shape (P,)
        Physical scale of each parameter (kg, kg m, kg m^2); the bases below
        are in scaled coordinates ``theta / scale``.
    rank : int
        Number of base parameters.
    row_basis : ndarray, shape (P, rank)
        Orthonormal basis of the determined directions (scaled coordinates).
    null_basis : ndarray, shape (P, P - rank)
        Orthonormal basis of the directions no motion changes a torque along.
    regressor : ndarray, shape (P, P)
        The column-scaled stacked regressor the bases come from, its rows
        compressed to P (``S V^T`` of its SVD: the same relations between columns).
    largest_singular_value : float
        Its largest singular value.
    """

    scale: np.ndarray
    rank: int
    row_basis: np.ndarray
    null_basis: np.ndarray
    regressor: np.ndarray
    largest_singular_value: float

    def determined(self, combination: np.ndarray) -> bool:
        """Whether the data can determine ``combination @ theta`` (a (P,) vector in physical units)."""
        scaled = np.asarray(combination, dtype=float) * self.scale
        norm = np.linalg.norm(scaled)
        return bool(norm > 0 and np.linalg.norm(self.null_basis.T @ scaled) <= COEFFICIENT_TOLERANCE * norm)

    def _base_columns(self, order: Sequence[int]) -> list[int]:
        # Householder QR without pivoting: |R_kk| is the distance of column k
        # from the span of the columns before it in the order.
        cols = self.regressor[:, list(order)]
        r_diag = np.abs(np.diag(np.linalg.qr(cols, mode="r")))
        tol = RANK_TOLERANCE * self.largest_singular_value
        return [order[k] for k in range(len(order)) if r_diag[k] > tol]

    def group_in_order(self, order: Sequence[int]) -> ParameterGroup | None:
        """The base parameter of ``order[0]`` when the columns are taken in ``order``.

        Gautier's numerical method: a column in the span of the columns before
        it is dependent, and its parameter folds into the base parameters of
        the columns it is a combination of. None when ``order[0]`` changes no
        torque at all (a zero column).
        """
        key = order[0]
        base = self._base_columns(order)
        if not base or base[0] != key:
            return None
        dependent = [k for k in order if k not in set(base)]
        if not dependent:
            return ParameterGroup((key,), np.ones(1))
        beta, *_ = np.linalg.lstsq(self.regressor[:, base], self.regressor[:, dependent], rcond=None)
        # Scaled coefficients are dimensionless; ones below COEFFICIENT_TOLERANCE
        # are rounding (or a model file's rounded angles), not structure.
        scaled = beta[0]
        physical = scaled * self.scale[key] / self.scale[np.array(dependent)]
        for keep in (np.abs(scaled) > COEFFICIENT_TOLERANCE, np.ones(scaled.size, dtype=bool)):
            grp = ParameterGroup((key, *(int(d) for d, k in zip(dependent, keep) if k)),
                                 np.concatenate(([1.0], physical[keep])))
            if self.determined(grp.vector(self.scale.size)):
                break
        return grp

    def group(self, key: int, preferred: Sequence[int] = ()) -> ParameterGroup | None:
        """The shortest determined combination found that holds parameter ``key`` with coefficient 1.

        Groups are not unique (any combination of base parameters is
        determined too); this tries eight column orders, bodies from the
        base out and from the tip in, each body's parameters in
        :data:`KHALIL_ORDER` and reversed, and the ``preferred`` parameters
        (for example the other rotors and masses) right after ``key`` or
        last, and keeps the group with the fewest members (the first of
        equals). None when the parameter changes no torque at all.

        Parameters
        ----------
        key : int
            Index into theta.
        preferred : sequence of int
            Parameters to keep as base parameters of their own where they can be.
        """
        n_par = self.scale.size
        n_bodies = (n_par - PARAMS_PER_BODY) // (PARAMS_PER_BODY + 1) + 1  # the links and the payload
        first = [key] + [p for p in preferred if p != key]
        best = None
        for bodies in (range(n_bodies), range(n_bodies - 1, -1, -1)):
            for inner in (KHALIL_ORDER, KHALIL_ORDER[::-1]):
                rest = [PARAMS_PER_BODY * b + i for b in bodies for i in inner]
                rest += list(range(PARAMS_PER_BODY * n_bodies, n_par))  # rotors
                rest = [p for p in rest if p not in set(first)]
                for order in (first + rest, [key] + rest + first[1:]):
                    grp = self.group_in_order(order)
                    if grp is not None and (best is None or len(grp.members) < len(best.members)):
                        best = grp
        return best


def structure(model: RobotModel, scale: np.ndarray | None = None, unloaded: bool = False) -> Structure:
    """Base-parameter structure of a model's regressor (see :class:`Structure`).

    Parameters
    ----------
    model : RobotModel
    scale : ndarray, shape (P,), optional
        Physical scale per parameter (the identification's prior scale);
        default 1 kg, 1 kg m, 1 kg m^2.
    unloaded : bool
        The data hold logs of the arm without its payload too (the payload is
        then told apart from the last link).
    """
    n_par = n_parameters(model)
    scale = np.ones(n_par) if scale is None else np.asarray(scale, dtype=float)
    scaled = stacked_regressor(model, unloaded=unloaded) * scale[None, :]
    _, s, vt = np.linalg.svd(scaled, full_matrices=False)  # more rows than columns: vt is (P, P)
    rank = int(np.sum(s > RANK_TOLERANCE * s[0]))
    return Structure(scale=scale, rank=rank, row_basis=vt[:rank].T, null_basis=vt[rank:].T,
                     regressor=s[:, None] * vt, largest_singular_value=float(s[0]))
