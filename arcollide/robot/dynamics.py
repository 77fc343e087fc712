"""Batched rigid-body kinematics and dynamics of a :class:`RobotModel`.

Every function takes joint arrays of shape (N, n) (a single sample may be
passed as shape (n,) and comes back without the leading axis) and evaluates
all N samples at once, in world-frame spatial vectors:

* twist of joint ``i``: ``S_i = (z_i, o_i x z_i)`` with ``z_i`` the axis and
  ``o_i`` a point on it, both in the world frame;
* body twist ``V_i = sum_{k<=i} S_k q'_k``, body momentum ``h_i = I_i V_i``
  (angular part about the world origin).

From these (Featherstone's formulation, written per link):

* ``p_i = S_i . sum_{j>=i} h_j`` (+ reflected rotor inertia times ``q'_i``);
* ``(C^T q')_i = dT/dq_i = (sum_{j>=i} h_j) . (V_{i-1} x S_i)``: the kinetic
  energy's gradient, which equals ``C^T q'`` for the Christoffel-consistent
  C (docs/method.md, Rigid-body model) and needs no derivative of M;
* ``g_i = -z_i . ((sum_{j>=i} m_j c_j - o_i sum_{j>=i} m_j) x g_vec)``;
* inverse dynamics by the recursive Newton-Euler algorithm in world frame;
  ``M`` from composite inertias.

Reflected rotor inertia ``J_m G^2`` enters M's diagonal (so p and the
inverse dynamics) and nothing else: rotor gyroscopic coupling is neglected,
as pinocchio's ``armature`` does.

Implementation: vectors are triples and rotations 3x3 nested tuples of
per-sample component arrays (N,), so that every operation is one contiguous
elementwise numpy call; products with the model's constant matrices skip
their zero and unit entries (DH frames are full of them). A single sample
runs the same code on Python floats, which is what the simulator's inner
loop needs. Large N is processed in blocks of :data:`BLOCK` samples so the
temporaries stay in cache; with ``workers`` > 1 the blocks of a long log are
shared with forked processes (:mod:`arcollide._rowsplit`).

:func:`observer_terms`, the model terms of every log ``detect`` and ``tune``
read, runs the same recursion compiled where the package was built with a C
compiler (``arcollide/robot/_rigid.c``, optional in ``setup.py``): the same
operations in the same order, every intermediate in registers, two samples
per instruction (four on a CPU with AVX2, bit for bit the same), and its own
sine and cosine (numpy's float64 ones are scalar loops): less than half the
numpy kernel's time (README, Benchmarks). Without the extension the numpy
kernel gives the same terms to rounding; :func:`compiled_kernel` tells which
runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from arcollide.errors import RobotError
from arcollide.robot.model import RobotModel

BLOCK = 8192
"""Samples per block: the per-component temporaries of one block stay in cache (a
block of 16384 samples, 128 KiB per component, was 20 % slower; 4096 pays more
per-call overhead than it saves)."""

MIN_SPLIT_SAMPLES = 32 * BLOCK
"""Fewest samples worth sharing with a forked process (``workers`` > 1): about 4 minutes
at 1 kHz, 0.3 s of model terms; a fork costs 10-30 ms."""


# -- component algebra (works on floats and on (N,) arrays alike) ------------------
def _snap(x: float) -> float:
    for v in (0.0, 1.0, -1.0):
        if abs(x - v) < 1e-15:
            return v
    return float(x)


def _const(matrix) -> tuple:
    return tuple(tuple(_snap(v) for v in row) for row in np.asarray(matrix, dtype=float))


def _lin_comb(terms):
    """Sum of coefficient * component over (coefficient, component), skipping zeros."""
    acc = None
    for coef, comp in terms:
        if coef == 0.0:
            continue
        term = comp if coef == 1.0 else (-comp if coef == -1.0 else coef * comp)
        acc = term if acc is None else acc + term
    return 0.0 if acc is None else acc


def _mat_const(rot, const):
    """``rot @ const`` for a component rotation and a constant 3x3 (nested tuples)."""
    return tuple(
        tuple(_lin_comb((const[k][j], rot[i][k]) for k in range(3)) for j in range(3))
        for i in range(3)
    )


def _mat_vec_const(rot, vec):
    """``rot @ vec`` for a component rotation and a constant 3-vector."""
    return tuple(_lin_comb((vec[k], rot[i][k]) for k in range(3)) for i in range(3))


def _mat_vec(rot, v):
    return tuple(rot[i][0] * v[0] + rot[i][1] * v[1] + rot[i][2] * v[2] for i in range(3))


def _mat_t_vec(rot, v):
    return tuple(rot[0][i] * v[0] + rot[1][i] * v[1] + rot[2][i] * v[2] for i in range(3))


def _const_vec(const, v):
    """``const @ v`` for a constant 3x3 and a component vector."""
    return tuple(_lin_comb((const[i][k], v[k]) for k in range(3)) for i in range(3))


def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _scale(a, s):
    return (a[0] * s, a[1] * s, a[2] * s)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _column(rot, j):
    return (rot[0][j], rot[1][j], rot[2][j])


def _turn_about_z(rot, c, s):
    """``rot @ Rz(angle)`` given the angle's cosine and sine."""
    return tuple(
        (row[0] * c + row[1] * s, row[1] * c - row[0] * s, row[2]) for row in rot
    )


@dataclass(frozen=True)
class _JointConst:
    offset: tuple  # joint origin translation in the previous link frame
    turn_frame: tuple  # origin rotation times a rotation taking z onto the axis
    unalign: tuple | None  # inverse of that axis rotation, None when the axis is z
    mass: float
    com: tuple
    inertia: tuple  # about the COM, link frame
    reflected: float


@lru_cache(maxsize=64)
def _constants(model: RobotModel) -> tuple:
    joints = []
    for joint in model.joints:
        axis = joint.axis
        if np.allclose(axis, (0.0, 0.0, 1.0), atol=1e-15):
            align = np.eye(3)
        else:
            helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            x = np.cross(helper, axis)
            x /= np.linalg.norm(x)
            align = np.column_stack((x, np.cross(axis, x), axis))
        joints.append(
            _JointConst(
                offset=tuple(_snap(v) for v in joint.origin[:3, 3]),
                turn_frame=_const(joint.origin[:3, :3] @ align),
                unalign=None if np.allclose(align, np.eye(3)) else _const(align.T),
                mass=joint.link.mass,
                com=tuple(float(v) for v in joint.link.com),
                inertia=_const(joint.link.inertia),
                reflected=float(joint.rotor_inertia * joint.gear_ratio**2),
            )
        )
    base_rot = _const(model.base[:3, :3])
    base_pos = tuple(float(v) for v in model.base[:3, 3])
    return tuple(joints), base_rot, base_pos, tuple(float(v) for v in model.gravity)


@dataclass
class _Frames:
    """World-frame kinematics of every link for one block of samples."""

    origin: list  # o_i: joint i's origin
    axis: list  # z_i: joint i's axis
    rot: list  # R_i: link i's orientation
    com: list  # c_i: link i's centre of mass
    consts: tuple

    def inertia_times(self, i: int, w):
        """World inertia of link i about its COM applied to w: ``R I_c R^T w``."""
        rot = self.rot[i]
        return _mat_vec(rot, _const_vec(self.consts[i].inertia, _mat_t_vec(rot, w)))


def _frames(model: RobotModel, columns, trig, with_com: bool = True) -> _Frames:
    consts, rot, pos, _ = _constants(model)
    cos, sin = trig
    fr = _Frames([], [], [], [], consts)
    for i, jc in enumerate(consts):
        pos = _add(pos, _mat_vec_const(rot, jc.offset))
        rot_joint = _mat_const(rot, jc.turn_frame)
        fr.origin.append(pos)
        fr.axis.append(_column(rot_joint, 2))
        angle = columns[i]
        rot = _turn_about_z(rot_joint, cos(angle), sin(angle))
        if jc.unalign is not None:
            rot = _mat_const(rot, jc.unalign)
        fr.rot.append(rot)
        if with_com:
            fr.com.append(_add(pos, _mat_vec_const(rot, jc.com)))
    return fr


def _velocities(fr: _Frames, dq):
    """Per link: (omega_prev, v_prev, s_v, omega, v_origin, L, P) in world frame."""
    omega = (0.0, 0.0, 0.0)
    v_origin = (0.0, 0.0, 0.0)
    rows = []
    for i, jc in enumerate(fr.consts):
        z, o = fr.axis[i], fr.origin[i]
        s_v = _cross(o, z)
        omega_prev, v_prev = omega, v_origin
        omega = _add(omega_prev, _scale(z, dq[i]))
        v_origin = _add(v_prev, _scale(s_v, dq[i]))
        c = fr.com[i]
        lin = _scale(_add(v_origin, _cross(omega, c)), jc.mass)
        ang = _add(fr.inertia_times(i, omega), _cross(c, lin))
        rows.append((omega_prev, v_prev, s_v, omega, v_origin, ang, lin))
    return rows


def _suffix_sums(items: list) -> list:
    out = [None] * len(items)
    acc = None
    for i in range(len(items) - 1, -1, -1):
        acc = items[i] if acc is None else _add(acc, items[i])
        out[i] = acc
    return out


def _gravity(fr: _Frames, gravity) -> list:
    mc_sum = _suffix_sums([_scale(c, jc.mass) for jc, c in zip(fr.consts, fr.com)])
    masses = [jc.mass for jc in fr.consts]
    m_sum = np.cumsum(masses[::-1])[::-1].tolist()
    out = []
    for i in range(len(fr.consts)):
        moment = _sub(mc_sum[i], _scale(fr.origin[i], m_sum[i]))
        out.append(-_dot(fr.axis[i], _cross(moment, gravity)))
    return out


def _observer(model, q, dq, trig):
    fr = _frames(model, q, trig)
    rows = _velocities(fr, dq)
    ang_sum = _suffix_sums([r[5] for r in rows])
    lin_sum = _suffix_sums([r[6] for r in rows])
    p, ct = [], []
    for i, (omega_prev, v_prev, s_v, *_rest) in enumerate(rows):
        z, o = fr.axis[i], fr.origin[i]
        p.append(_dot(z, _sub(ang_sum[i], _cross(o, lin_sum[i]))) + fr.consts[i].reflected * dq[i])
        ct.append(
            _dot(ang_sum[i], _cross(omega_prev, z))
            + _dot(lin_sum[i], _add(_cross(omega_prev, s_v), _cross(v_prev, z)))
        )
    return p, _gravity(fr, _constants(model)[3]), ct


def _rnea(model, q, dq, ddq, trig, with_gravity=True):
    fr = _frames(model, q, trig)
    rows = _velocities(fr, dq)
    gravity = _constants(model)[3]
    alpha = (0.0, 0.0, 0.0)
    acc = (-gravity[0], -gravity[1], -gravity[2]) if with_gravity else (0.0, 0.0, 0.0)
    moments, forces = [], []
    for i, jc in enumerate(fr.consts):
        omega_prev, v_prev, s_v, omega, v_origin, ang, lin = rows[i]
        z = fr.axis[i]
        # S_i q''_i + (V_{i-1} x S_i) q'_i: the joint's part of the body's spatial acceleration.
        alpha = _add(alpha, _add(_scale(z, ddq[i]), _scale(_cross(omega_prev, z), dq[i])))
        acc = _add(
            acc,
            _add(_scale(s_v, ddq[i]), _scale(_add(_cross(omega_prev, s_v), _cross(v_prev, z)), dq[i])),
        )
        c = fr.com[i]
        lin_a = _scale(_add(acc, _cross(alpha, c)), jc.mass)
        ang_a = _add(fr.inertia_times(i, alpha), _cross(c, lin_a))
        # f = I A + V x* (I V)
        moments.append(_add(ang_a, _add(_cross(omega, ang), _cross(v_origin, lin))))
        forces.append(_add(lin_a, _cross(omega, lin)))
    moment_sum = _suffix_sums(moments)
    force_sum = _suffix_sums(forces)
    return [
        _dot(fr.axis[i], _sub(moment_sum[i], _cross(fr.origin[i], force_sum[i])))
        + jc.reflected * ddq[i]
        for i, jc in enumerate(fr.consts)
    ]


def _mass(model, q, trig):
    fr = _frames(model, q, trig)
    n = len(fr.consts)
    # Composite rotational inertia about the world origin, first moment and mass
    # of the subtree from link j outwards, applied to each joint's unit twist.
    masses = [jc.mass for jc in fr.consts]
    mc_sum = _suffix_sums([_scale(c, m) for m, c in zip(masses, fr.com)])
    m_sum = np.cumsum(masses[::-1])[::-1].tolist()
    out = [[None] * n for _ in range(n)]
    for j in range(n):
        z, o = fr.axis[j], fr.origin[j]
        s_v = _cross(o, z)
        ang = (0.0, 0.0, 0.0)
        for k in range(j, n):
            c = fr.com[k]
            lin_k = _scale(_add(s_v, _cross(z, c)), masses[k])
            ang = _add(ang, _add(fr.inertia_times(k, z), _cross(c, lin_k)))
        lin = _sub(_scale(s_v, m_sum[j]), _cross(mc_sum[j], z))
        for i in range(j + 1):
            value = _dot(fr.axis[i], _sub(ang, _cross(fr.origin[i], lin)))
            out[i][j] = value
            out[j][i] = value
        out[j][j] = out[j][j] + fr.consts[j].reflected
    return out


# -- array plumbing -------------------------------------------------------------------
_NP_TRIG = (np.cos, np.sin)
_MATH_TRIG = (math.cos, math.sin)


def _evaluate(model: RobotModel, kernel, arrays, shape: str, workers: int = 1, **kwargs):
    """Run ``kernel`` on blocks of samples and assemble its per-joint outputs.

    ``shape`` names the kernel's output: "vec" (list of n components),
    "vecs" (tuple of such lists) or "mat" (n x n nested lists). With
    ``workers`` > 1 and enough samples, the blocks are shared between this
    process and forked children (:func:`arcollide._rowsplit.split_rows`);
    the result is the same.
    """
    arrays = [np.asarray(a, dtype=float) for a in arrays]
    single = arrays[0].ndim == 1
    n = model.n
    for a in arrays:
        expected = (n,) if single else (arrays[0].shape[0], n)
        if a.shape != expected:
            raise RobotError(f"{model.where}: joint arrays must have shape (N, {n}), got {a.shape}")
    if single:
        out = kernel(model, *[a.tolist() for a in arrays], trig=_MATH_TRIG, **kwargs)
        return _assemble(out, shape, None, n)
    n_samples = arrays[0].shape[0]
    split = workers > 1 and n_samples >= MIN_SPLIT_SAMPLES

    def block(start: int, stop: int):
        columns = [np.ascontiguousarray(a[start:stop].T) for a in arrays]
        return kernel(model, *columns, trig=_NP_TRIG, **kwargs)

    rows = slice(0, min(BLOCK, n_samples))
    out = block(rows.start, rows.stop)  # the first block (or the empty log) tells the output's structure
    # the whole result at once, each block written into its rows: no
    # per-block arrays to concatenate (an hour of samples is 170 MB an array)
    result = _assemble(out, shape, n_samples, n, fill=False, shared=split)
    _store(result, out, shape, rows)

    def fill(start: int, stop: int) -> None:
        for s in range(start, stop, BLOCK):
            rows = slice(s, min(s + BLOCK, stop))
            _store(result, block(rows.start, rows.stop), shape, rows)

    if split:
        from arcollide._rowsplit import split_rows

        split_rows(lambda a, b: fill(a + BLOCK, b + BLOCK), n_samples - BLOCK, workers, align=BLOCK)
    else:
        fill(BLOCK, n_samples)
    return result


def _assemble(out, shape, n_samples, n, fill=True, shared=False):
    """Arrays of the kernel's output ``out`` (``n_samples`` None: one sample); empty unless ``fill``.

    ``shared``: in memory that forked children write into (:func:`arcollide._rowsplit.shared_empty`).
    """
    lead = () if n_samples is None else (n_samples,)
    if shared:
        from arcollide._rowsplit import shared_empty as empty
    else:
        empty = np.empty
    if shape == "vecs":
        arr = tuple(empty(lead + (n,)) for _ in out)
    else:
        arr = empty(lead + ((n,) if shape == "vec" else (n, n)))
    if fill:
        _store(arr, out, shape, ...)
    return arr


def _store(arr, out, shape, rows) -> None:
    """Write the kernel's per-joint components ``out`` into ``arr[rows]``."""
    if shape == "vecs":
        for a, o in zip(arr, out):
            _store(a, o, "vec", rows)
        return
    dest = arr[rows]
    if shape == "vec":
        for i, comp in enumerate(out):
            dest[..., i] = comp
        return
    n = len(out)
    for i in range(n):
        for j in range(n):
            dest[..., i, j] = out[i][j]


# -- public functions -----------------------------------------------------------------
@dataclass(frozen=True)
class ObserverTerms:
    """Model terms of the momentum observer for N samples (arrays (N, n)).

    Attributes
    ----------
    p : ndarray
        Generalized momentum ``M(q) q'`` in N m s (kg m^2/s).
    g : ndarray
        Gravity torque ``g(q)`` in N m.
    coriolis_t : ndarray
        ``C(q, q')^T q'`` in N m.
    """

    p: np.ndarray
    g: np.ndarray
    coriolis_t: np.ndarray


def observer_terms(model: RobotModel, q, dq, workers: int = 1) -> ObserverTerms:
    """Momentum, gravity and ``C^T q'`` in one pass over the kinematics.

    Parameters
    ----------
    model : RobotModel
    q : ndarray, shape (N, n)
        Joint positions in rad.
    dq : ndarray, shape (N, n)
        Joint velocities in rad/s.
    workers : int
        Processes (the numpy kernel, :mod:`arcollide._rowsplit`) or threads
        (the compiled kernel) to share the samples of a long log with, this
        one included: the same result, sooner.

    Returns
    -------
    ObserverTerms
        ``p`` in kg m^2/s, ``g`` and ``coriolis_t`` in N m, each (N, n).
    """
    kernel = compiled_kernel()
    q_arr, dq_arr = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    if kernel is None or q_arr.ndim != 2 or model.n > kernel.MAX_JOINTS:
        p, g, ct = _evaluate(model, _observer, (q_arr, dq_arr), "vecs", workers=workers)
    else:
        p, g, ct = _observer_compiled(kernel, model, q_arr, dq_arr, workers)
    return ObserverTerms(p=p, g=g, coriolis_t=ct)


# -- the compiled observer kernel (arcollide/robot/_rigid.c) --------------------------
def compiled_kernel():
    """The compiled observer kernel, or None where it was not built (the numpy kernel is used then).

    See :mod:`arcollide._compiled`; it reads :func:`_packed_constants`.
    """
    from arcollide import _compiled

    return _compiled.rigid()


@lru_cache(maxsize=64)
def _packed_constants(model: RobotModel) -> np.ndarray:
    """:func:`_constants` as the flat float64 words ``_rigid.c`` unpacks (its header gives the layout)."""
    joints, base_rot, base_pos, gravity = _constants(model)
    words = [v for row in base_rot for v in row] + list(base_pos) + list(gravity)
    for jc in joints:
        words += list(jc.offset) + [v for row in jc.turn_frame for v in row]
        unalign = jc.unalign if jc.unalign is not None else ((0.0,) * 3,) * 3
        words += [0.0 if jc.unalign is None else 1.0] + [v for row in unalign for v in row]
        words += [jc.mass] + list(jc.com) + [v for row in jc.inertia for v in row] + [jc.reflected]
    packed = np.array(words, dtype=float)
    packed.flags.writeable = False
    return packed


def _observer_compiled(kernel, model: RobotModel, q, dq, workers: int):
    """:func:`observer_terms` by the compiled kernel (its own cos and sin; nothing kept between samples).

    The kernel releases the GIL, so ``workers`` > 1 share a long log's rows
    between threads of this process: no fork, nothing copied.
    """
    q, dq = np.ascontiguousarray(q), np.ascontiguousarray(dq)
    n_samples, n = q.shape
    if dq.shape != q.shape or n != model.n:
        raise RobotError(f"{model.where}: joint arrays must have shape (N, {model.n}), got {q.shape} and {dq.shape}")
    constants = _packed_constants(model)
    out = tuple(np.empty((n_samples, n)) for _ in range(3))

    def fill(rows: tuple[int, int]) -> None:
        part = slice(*rows)
        kernel.observer(constants, n, q[part], dq[part], *(a[part] for a in out))

    if workers > 1 and n_samples >= MIN_SPLIT_SAMPLES:
        from concurrent.futures import ThreadPoolExecutor

        from arcollide._rowsplit import row_ranges

        ranges = row_ranges(n_samples, workers, align=BLOCK)
        with ThreadPoolExecutor(len(ranges) - 1, thread_name_prefix="observer-terms") as pool:
            others = [pool.submit(fill, rows) for rows in ranges[1:]]
            fill(ranges[0])
            for done in others:
                done.result()
    elif n_samples:
        fill((0, n_samples))
    return out


def momentum(model: RobotModel, q, dq) -> np.ndarray:
    """Generalized momentum ``p = M(q) q'`` in kg m^2/s, shape (N, n).

    Includes the reflected rotor inertia ``J_m G^2`` on the diagonal of M.
    """
    return observer_terms(model, q, dq).p


def coriolis_transpose_term(model: RobotModel, q, dq) -> np.ndarray:
    """``C(q, q')^T q'`` in N m, shape (N, n), for the Christoffel-consistent C."""
    return observer_terms(model, q, dq).coriolis_t


def _gravity_kernel(model, q, trig):
    return _gravity(_frames(model, q, trig), _constants(model)[3])


def gravity_torque(model: RobotModel, q) -> np.ndarray:
    """Gravity torque ``g(q)`` in N m, shape (N, n): the torque that holds the arm still."""
    return _evaluate(model, _gravity_kernel, (q,), "vec")


def inverse_dynamics(model: RobotModel, q, dq, ddq) -> np.ndarray:
    """Joint torque ``M(q) q'' + C(q,q') q' + g(q)`` in N m, shape (N, n).

    Parameters
    ----------
    q, dq, ddq : ndarray, shape (N, n)
        Positions (rad), velocities (rad/s), accelerations (rad/s^2).
    """
    return _evaluate(model, _rnea, (q, dq, ddq), "vec")


def bias_torque(model: RobotModel, q, dq) -> np.ndarray:
    """``C(q, q') q' + g(q)`` in N m, shape (N, n): inverse dynamics at zero acceleration."""
    dq = np.asarray(dq, dtype=float)
    return _evaluate(model, _rnea, (q, dq, np.zeros_like(dq)), "vec")


def coriolis_term(model: RobotModel, q, dq) -> np.ndarray:
    """``C(q, q') q'`` in N m, shape (N, n) (centrifugal and Coriolis torque)."""
    dq = np.asarray(dq, dtype=float)
    return _evaluate(model, _rnea, (q, dq, np.zeros_like(dq)), "vec", with_gravity=False)


def mass_matrix(model: RobotModel, q) -> np.ndarray:
    """Joint-space inertia matrix ``M(q)`` in kg m^2, shape (N, n, n).

    Includes the reflected rotor inertia ``J_m G^2`` on the diagonal.
    """
    return _evaluate(model, _mass, (q,), "mat")


def forward_dynamics(model: RobotModel, q, dq, tau) -> np.ndarray:
    """Joint acceleration in rad/s^2 from torque, shape (N, n).

    Solves ``M(q) q'' = tau - C(q,q') q' - g(q)``; ``tau`` (N m) is the total
    joint torque (motor torque plus external minus friction).
    """
    rhs = np.asarray(tau, dtype=float) - bias_torque(model, q, dq)
    return np.linalg.solve(mass_matrix(model, q), rhs[..., None])[..., 0]


def link_poses(model: RobotModel, q) -> np.ndarray:
    """World pose of every link frame, shape (N, n, 4, 4) (link i moves with joint i)."""
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    q2 = q[None] if single else q
    fr = _frames(model, np.ascontiguousarray(q2.T), _NP_TRIG, with_com=False)
    poses = np.zeros((q2.shape[0], model.n, 4, 4))
    for i in range(model.n):
        for r in range(3):
            for c in range(3):
                poses[:, i, r, c] = fr.rot[i][r][c]
            poses[:, i, r, 3] = fr.origin[i][r]
    poses[:, :, 3, 3] = 1.0
    return poses[0] if single else poses


def flange_pose(model: RobotModel, q) -> np.ndarray:
    """World pose of the flange, shape (N, 4, 4)."""
    return link_poses(model, q)[..., -1, :, :] @ model.tool


def _check_link(model: RobotModel, link: int) -> int:
    if not -model.n <= link < model.n:
        raise RobotError(f"{model.where}: link index {link} out of range for {model.n} links")
    return link % model.n


def point_position(model: RobotModel, q, link: int, point) -> np.ndarray:
    """World position in m of a point fixed on a link, shape (N, 3).

    Parameters
    ----------
    link : int
        0-based index of the link (the body moved by joint ``link``).
    point : array_like, shape (3,)
        The point in that link's frame, in m.
    """
    link = _check_link(model, link)
    pose = link_poses(model, q)[..., link, :, :]
    return pose[..., :3, :3] @ np.asarray(point, dtype=float) + pose[..., :3, 3]


def point_jacobian(model: RobotModel, q, link: int, point) -> np.ndarray:
    """Linear-velocity Jacobian of a point fixed on a link, shape (N, 3, n).

    Column k is ``z_k x (x - o_k)`` for joints up to ``link`` and zero beyond:
    ``v = J q'`` in m/s, and a force F (N) at the point gives joint torque
    ``J^T F`` (N m).
    """
    link = _check_link(model, link)
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    q2 = q[None] if single else q
    fr = _frames(model, np.ascontiguousarray(q2.T), _NP_TRIG, with_com=False)
    point = tuple(float(v) for v in np.asarray(point, dtype=float).reshape(3))
    x = _add(fr.origin[link], _mat_vec_const(fr.rot[link], point))
    jac = np.zeros((q2.shape[0], 3, model.n))
    for k in range(link + 1):
        col = _cross(fr.axis[k], _sub(x, fr.origin[k]))
        for r in range(3):
            jac[:, r, k] = col[r]
    return jac[0] if single else jac
