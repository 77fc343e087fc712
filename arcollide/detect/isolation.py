"""Which link was hit: each joint's residual change against its own noise, and the links the data allow.

A contact force ``F`` at a point ``x`` on link k gives the joint torques
``tau_ext = J_x(q)^T F``: zero on the joints beyond k (Haddadin et al. 2017),
and on joint k itself zero for the forces whose line of action meets its
axis, so a joint pattern may be one that several links can produce. This
module weighs every link as a hypothesis against the residual's change over
the event, each joint measured against its own collision-free noise, and
reports the links the data cannot tell apart.

The evidence
------------
For an event, the residual (low-passed by ``1 / (1 + s T_iso)``, which
removes the velocity noise above the contact's own bandwidth) changes by
``y`` (n,) from the sample before the event to the sample in
``[start, fire + horizon]`` where ``sum_j (y_j / sigma_j)^2`` is largest;
``sigma_j`` is the joint's noise level, the RMS of the same residual's change
over ``horizon`` in collision-free time (tune measures it,
:func:`residual_change_noise`). ``y_j / sigma_j`` is the joint's
significance.

The hypothesis "contact on link k" says ``y = J_x^T F + e`` for a point
``x`` on link k's surface and some force, with ``e`` the noise (variance
``sigma_j^2`` plus ``(RELATIVE_ERROR y_j)^2`` for what the model gets wrong
of a real contact: the Jacobian at one instant for a contact that moves the
arm, friction turning where the contact stops a joint). With an isotropic
force ``F ~ N(0, s^2 I)`` and the noise Gaussian, ``y`` is Gaussian with
covariance ``s^2 A A^T + D`` (``A = J_x^T``, ``D`` the noise variances), and
its likelihood is averaged over the points of the link's surface and over
force scales ``s`` log-uniform from :data:`FORCE_SCALES_N`. The average over
``F`` is what penalizes a coincidence: a link beyond the highest joint that
moved explains that joint's silence only through the few force directions
that leave it silent, and so collects the likelihood of those few; joints
beyond k that moved rule link k out. With equal prior odds the link
probabilities are these evidences normalized, and the reported set is the
most probable links whose probabilities add up to ``level`` (0.95 by
default): where one link explains the data far better than the others it is
one link, where the data cannot tell it is several.

Contact points are the link's surface as the model knows it: points on a
cylinder of :data:`arcollide.sim.virtual.SURFACE_RADIUS_M` around the segment from the link's
joint to the next joint origin (on the last link to the tool point), and on
the segment itself (:func:`arcollide.sim.virtual.link_segments`).

The likelihood of every force scale comes from one 3 x 3 eigen-decomposition
per point: with ``M = A^T D^-1 A = V diag(l) V^T`` and ``b = V^T A^T D^-1 y``,
``log det(s^2 A A^T + D) = log det D + sum log(1 + s^2 l_i)`` and
``y^T (s^2 A A^T + D)^-1 y = y^T D^-1 y - sum s^2 b_i^2 / (1 + s^2 l_i)``
(the matrix determinant lemma and the Woodbury identity).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arcollide.detect import filters

SEGMENT_FRACTIONS = np.linspace(0.0, 1.0, 6)
"""Positions along a link's segment (0: its joint, 1: the next joint origin) of the point rings."""
RING_POINTS = 8
"""Points around the segment per ring (plus the point on the segment)."""
FORCE_SCALES_N = np.geomspace(1.0, 1000.0, 31)
"""Force scales s the likelihood is averaged over, log-uniformly, N: from a touch to a hard hit."""
RELATIVE_ERROR = 0.05
"""Share of each joint's residual change taken as model error on top of its noise: the Jacobian of one
instant and the friction of a contact that stops a joint are a few per cent off a real contact's torque."""
ISOLATION_FILTER_S = 0.04
"""Default T_iso of the residual's low-pass for isolation, s. The residual's velocity noise reaches up to the
drives' velocity filter (80 Hz); above a contact's own band (an impact of 10-50 ms) it only adds noise. With
T_iso well above 1/K the filtered residual is the external torque through 1/(1 + s T_iso), whatever K."""
ISOLATION_HORIZON_S = 0.15
"""Default horizon, s: the residual is looked at from the event's start to this long after it fires (the
filtered residual of an impact peaks some T_iso after it; later, a contact that stops a joint changes the
friction the model gives it, which is not the contact's torque)."""
ISOLATION_LEVEL = 0.95
"""Default share of the link probabilities the reported set covers."""


@dataclass(frozen=True)
class ContactPoints:
    """Candidate contact points of every link, in the link frames (m): ``points[k]`` is (P_k, 3)."""

    points: tuple[np.ndarray, ...]

    @classmethod
    def of(cls, model) -> ContactPoints:
        """The points of a robot model's links (module docstring)."""
        # the surface the virtual contacts lie on (an arm's links are 9-15 cm thick)
        from arcollide.sim.virtual import SURFACE_RADIUS_M, link_segments

        out = []
        for a, b in link_segments(model):
            axis = b - a
            u = axis / np.linalg.norm(axis)
            helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
            e1 = np.cross(u, helper)
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(u, e1)
            angles = np.linspace(0.0, 2 * np.pi, RING_POINTS, endpoint=False)
            ring = SURFACE_RADIUS_M * (np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2)
            pts = [a + f * axis + offset for f in SEGMENT_FRACTIONS for offset in (np.zeros(3), *ring)]
            out.append(np.array(pts))
        return cls(tuple(out))


def _point_jacobians(model, q: np.ndarray, points: ContactPoints) -> list[np.ndarray]:
    """Per link, the linear Jacobian of each of its contact points, (P_k, 3, n).

    Column j of a point x's Jacobian is ``z_j x (x - o_j)`` for joints up to
    its link (:func:`arcollide.robot.dynamics.point_jacobian`); the joint axes
    ``z_j`` come from four Jacobians of the last link (``z x r_m`` for the
    three axes ``r_m`` of its frame give ``z = 1/2 sum_m r_m x (z x r_m)``),
    the origins ``o_j`` from the link poses, so every point costs a cross
    product instead of a kinematics pass.
    """
    from arcollide.robot.dynamics import link_poses, point_jacobian

    n = model.n
    poses = link_poses(model, q)
    last = n - 1
    at_origin = point_jacobian(model, q, last, np.zeros(3))
    rot = poses[last, :3, :3]
    axes = 0.5 * sum(np.cross(rot[:, m], (point_jacobian(model, q, last, e) - at_origin).T)
                     for m, e in enumerate(np.eye(3)))  # (n, 3)
    origins = poses[:, :3, 3]
    out = []
    for k, pts in enumerate(points.points):
        x = pts @ poses[k, :3, :3].T + poses[k, :3, 3]  # world points, (P, 3)
        cols = np.cross(axes[None, : k + 1, :], x[:, None, :] - origins[None, : k + 1, :])  # (P, k + 1, 3)
        jac = np.zeros((pts.shape[0], 3, n))
        jac[:, :, : k + 1] = np.transpose(cols, (0, 2, 1))
        out.append(jac)
    return out


def link_log_evidence(y: np.ndarray, q: np.ndarray, noise: np.ndarray, model, points: ContactPoints,
                      relative_error: float = RELATIVE_ERROR) -> np.ndarray:
    """Log evidence of "contact on link k" for every link (module docstring).

    Parameters
    ----------
    y : ndarray, shape (n,)
        Residual change per joint, N m.
    q : ndarray, shape (n,)
        Joint positions at that instant, rad.
    noise : ndarray, shape (n,)
        Noise level per joint, N m, > 0.
    model : RobotModel
        For the point Jacobians.
    points : ContactPoints
        Candidate contact points per link.
    relative_error : float
        Share of ``|y_j|`` added to each joint's noise.

    Returns
    -------
    ndarray, shape (n,)
        Natural log of each link's evidence (up to a common constant).
    """
    y = np.asarray(y, dtype=np.float64)
    var = np.asarray(noise, dtype=np.float64) ** 2 + (relative_error * y) ** 2
    s2 = FORCE_SCALES_N ** 2
    n = y.size
    base = -0.5 * (np.sum(y * y / var) + np.sum(np.log(var)) + n * np.log(2 * np.pi))
    out = np.empty(len(points.points))
    for k, jac in enumerate(_point_jacobians(model, q, points)):
        a = np.transpose(jac, (0, 2, 1))  # (P, n, 3): J^T per point
        aw = a / var[None, :, None]
        m = np.einsum("pni,pnj->pij", a, aw)  # A^T D^-1 A, (P, 3, 3)
        lam, vec = np.linalg.eigh(m)
        lam = np.maximum(lam, 0.0)
        b = np.einsum("pij,pi->pj", vec, np.einsum("pni,n->pi", aw, y))  # V^T A^T D^-1 y
        grow = 1.0 + s2[None, :, None] * lam[:, None, :]  # (P, S, 3)
        ll = base + 0.5 * (np.sum(s2[None, :, None] * b[:, None, :] ** 2 / grow, axis=2)
                           - np.sum(np.log(grow), axis=2))
        top = ll.max()
        out[k] = top + np.log(np.mean(np.exp(ll - top)))
    return out


def links_at_level(probability, level: float = ISOLATION_LEVEL) -> list[int]:
    """The most probable links whose probabilities add up to ``level``, sorted (0-based)."""
    p = np.asarray(probability, dtype=np.float64)
    order = np.argsort(-p, kind="stable")
    count = min(p.size, int(np.searchsorted(np.cumsum(p[order]), level - 1e-12)) + 1)
    return sorted(int(k) for k in order[:count])


def credible_links(log_evidence: np.ndarray, level: float = ISOLATION_LEVEL) -> tuple[list[int], np.ndarray]:
    """The most probable links whose probabilities add up to ``level``, sorted, and every link's probability."""
    p = np.exp(log_evidence - log_evidence.max())
    p /= p.sum()
    return links_at_level(p, level), p


def isolation_residual(t: np.ndarray, residual: np.ndarray, filter_s: float = ISOLATION_FILTER_S) -> np.ndarray:
    """The residual as isolation sees it: low-passed by ``1 / (1 + s T_iso)`` from its first value, N m (N, n)."""
    return filters.lowpass_or_same(t, residual, filter_s)


def residual_change_noise(t: np.ndarray, residual: np.ndarray, quiet: np.ndarray,
                          horizon_s: float = ISOLATION_HORIZON_S, filter_s: float = ISOLATION_FILTER_S
                          ) -> tuple[np.ndarray, int]:
    """Sum of squares and count of the isolation residual's change over ``horizon_s`` in quiet time.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    residual : ndarray, shape (N, n)
        Observer residual, N m.
    quiet : ndarray of bool, shape (N,)
        Collision-free samples (outside label windows, past start-up, no drive at its limit).
    horizon_s, filter_s : float
        s.

    Returns
    -------
    sum_sq : ndarray, shape (n,)
        Sum over quiet pairs (both ends quiet) of the squared change, N m^2.
    count : int
        Pairs; the noise level is ``sqrt(sum_sq / count)`` pooled over logs.
    """
    r = isolation_residual(t, residual, filter_s)
    lag = np.searchsorted(t, t + horizon_s, side="left")
    ok = lag < t.size
    idx = np.flatnonzero(ok)
    both = quiet[idx] & quiet[lag[idx]]
    idx = idx[both]
    d = r[lag[idx]] - r[idx]
    return np.sum(d * d, axis=0), int(idx.size)


def isolate_events(t: np.ndarray, residual: np.ndarray, q: np.ndarray, starts: Sequence[int], fires: Sequence[int],
                   noise: np.ndarray, model, horizon_s: float = ISOLATION_HORIZON_S,
                   filter_s: float = ISOLATION_FILTER_S, level: float = ISOLATION_LEVEL,
                   points: ContactPoints | None = None) -> list[dict]:
    """Link set, most distal link of it, significance and link probabilities of each event.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    residual : ndarray, shape (N, n)
        Observer residual r, N m.
    q : ndarray, shape (N, n)
        Joint positions, rad (model order).
    starts, fires : sequence of int
        Each event's first sample over threshold and the sample it fired at.
    noise : ndarray, shape (n,)
        Noise level per joint, N m (the detector file's ``[isolation] noise``).
    model : RobotModel
    horizon_s, filter_s, level : float
        See the module docstring.
    points : ContactPoints, optional
        Default: the model's (:meth:`ContactPoints.of`).

    Returns
    -------
    list of dict
        Per event ``links`` (sorted 0-based link indices), ``link`` (the most
        distal of them), ``significance`` (n,) ``|y_j| / sigma_j`` and
        ``probability`` (n,) per link.
    """
    noise = np.asarray(noise, dtype=np.float64)
    points = points or ContactPoints.of(model)
    r = isolation_residual(t, residual, filter_s)
    out = []
    for start, fire in zip(starts, fires):
        stop = int(np.searchsorted(t, t[fire] + horizon_s, side="right"))
        window = r[start:max(stop, start + 1)] - r[max(start - 1, 0)]
        k = int(np.argmax(np.sum((window / noise) ** 2, axis=1)))
        y = window[k]
        links, prob = credible_links(link_log_evidence(y, q[start + k], noise, model, points), level)
        out.append({"links": links, "link": links[-1], "significance": np.abs(y) / noise, "probability": prob})
    return out
