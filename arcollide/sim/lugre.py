"""LuGre friction per joint: parameters, steady-state curve, stable bristle update.

The LuGre model (Canudas de Wit et al. 1995) gives the friction torque of one
joint from an internal bristle deflection ``z`` (rad):

    g(v, q) = (Fc + (Fs - Fc) exp(-|v / vs|^delta)) * (1 + ripple * sin(k q + phase))
    dz/dt   = v - sigma0 |v| z / g(v, q)
    tau_F   = sigma0 z + sigma1 dz/dt + sigma2 v

``g`` is the Stribeck curve (static Fs falling to Coulomb Fc around the
Stribeck velocity vs), scaled by a small position-dependent ripple (harmonic
drives rub a little harder at some wave-generator angles). At constant speed
``z`` settles at ``sign(v) g / sigma0`` and the friction is the steady-state
curve :func:`steady_state_friction`, the odd curve fit-friction fits
(docs/method.md, Friction models).

The bristle ODE is stiff (its rate ``sigma0 |v| / g`` reaches 10^5 1/s on a
fast stiff joint), so :func:`bristle_step` integrates it exactly for a velocity
held over the step instead of with an explicit Euler step.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from arcollide.errors import SimError


@dataclass(frozen=True)
class LuGreParams:
    """LuGre friction parameters of n joints (each attribute an array (n,)).

    Attributes
    ----------
    sigma0 : bristle stiffness in N m/rad
    sigma1 : bristle damping in N m s/rad
    sigma2 : viscous coefficient in N m s/rad
    fc : Coulomb friction torque in N m
    fs : static (breakaway) friction torque in N m, ``fs >= fc``
    vs : Stribeck velocity in rad/s
    delta : Stribeck exponent (dimensionless, 1 to 2 typical)
    ripple : relative amplitude of the position-dependent ripple of ``g``
    ripple_freq : ripple spatial frequency in 1/rad (cycles of 2 pi per rad)
    ripple_phase : ripple phase in rad
    """

    sigma0: np.ndarray
    sigma1: np.ndarray
    sigma2: np.ndarray
    fc: np.ndarray
    fs: np.ndarray
    vs: np.ndarray
    delta: np.ndarray
    ripple: np.ndarray
    ripple_freq: np.ndarray
    ripple_phase: np.ndarray

    def __post_init__(self) -> None:
        arrays = {f.name: np.atleast_1d(np.asarray(getattr(self, f.name), dtype=float)) for f in fields(self)}
        n = max(a.size for a in arrays.values())
        for name, a in arrays.items():
            if a.size not in (1, n):
                raise SimError(f"LuGre parameter {name} has {a.size} values, expected {n}")
            a = np.broadcast_to(a, (n,)).copy()
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        for name in ("sigma0", "fc", "fs", "vs", "delta", "ripple_freq"):
            if np.any(getattr(self, name) <= 0):
                raise SimError(f"LuGre parameter {name} must be positive, got {getattr(self, name)}")
        for name in ("sigma1", "sigma2", "ripple"):
            if np.any(getattr(self, name) < 0):
                raise SimError(f"LuGre parameter {name} must not be negative, got {getattr(self, name)}")
        if np.any(self.fs < self.fc):
            raise SimError("LuGre static friction fs must be at least the Coulomb friction fc")
        if np.any(self.ripple >= 0.5):
            raise SimError("LuGre ripple must be below 0.5 (relative amplitude)")

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.sigma0.size)

    def as_dict(self) -> dict[str, list[float]]:
        """Plain lists per parameter name (for TOML)."""
        return {f.name: [float(x) for x in getattr(self, f.name)] for f in fields(self)}

    def joint(self, i: int) -> dict[str, float]:
        """Parameters of joint ``i`` as a dict of floats."""
        return {f.name: float(getattr(self, f.name)[i]) for f in fields(self)}


# Defaults for a six-joint cobot of the AR10 class, joint side: big shoulder
# joints with high-ratio harmonic drives (joint_2 with the paper's clear
# Stribeck dip), a nearly linear wrist joint_5 (Coulomb small against viscous,
# as the paper's Fig. 5). sigma1 gives a bristle mode damped at roughly half
# critical for the reflected rotor inertia of each joint.
_DEFAULT_TABLE = {
    #          sigma0  sigma1 sigma2   fc     fs     vs    delta ripple freq  phase
    "joint_1": (4.0e4, 260.0, 8.0,   9.0,  13.0,  0.06, 2.0, 0.03, 3.0, 0.4),
    "joint_2": (6.0e4, 320.0, 12.0,  11.0, 20.0,  0.08, 1.5, 0.03, 3.0, 1.3),
    "joint_3": (3.0e4, 120.0, 6.0,   7.0,  10.0,  0.07, 2.0, 0.03, 4.0, 2.1),
    "joint_4": (1.0e4, 36.0,  2.5,   2.5,  3.3,   0.10, 2.0, 0.03, 4.0, 0.7),
    "joint_5": (1.0e4, 36.0,  5.0,   0.6,  0.7,   0.10, 2.0, 0.02, 4.0, 2.9),
    "joint_6": (6.0e3, 28.0,  1.5,   1.2,  1.6,   0.08, 2.0, 0.03, 5.0, 1.7),
}


def default_lugre(joint_names, tau_max=None) -> LuGreParams:
    """Default true friction of a robot's joints.

    Parameters
    ----------
    joint_names : sequence of str
        Joint names; ``joint_1`` .. ``joint_6`` take the AR10 table above.
    tau_max : array_like, shape (n,), optional
        Torque limits in N m. Joints not in the table get joint_4's row
        scaled by ``tau_max / 56`` (Coulomb, static, viscous and stiffness
        grow with the drive's size).

    Returns
    -------
    LuGreParams
    """
    rows = []
    for i, name in enumerate(joint_names):
        if name in _DEFAULT_TABLE:
            rows.append(_DEFAULT_TABLE[name])
            continue
        base = np.array(_DEFAULT_TABLE["joint_4"], dtype=float)
        scale = 1.0
        if tau_max is not None and np.isfinite(tau_max[i]) and tau_max[i] > 0:
            scale = float(tau_max[i]) / 56.0
        base[[0, 1, 2, 3, 4]] *= scale
        base[9] = (0.7 + 1.1 * i) % (2 * np.pi)
        rows.append(tuple(base))
    table = np.array(rows, dtype=float)
    return LuGreParams(*table.T)


def stribeck(params: LuGreParams, v: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
    """Stribeck level ``g(v, q)`` in N m for velocities v (..., n) in rad/s."""
    v = np.asarray(v, dtype=float)
    level = params.fc + (params.fs - params.fc) * np.exp(-np.abs(v / params.vs) ** params.delta)
    if q is not None:
        level = level * (1.0 + params.ripple * np.sin(params.ripple_freq * np.asarray(q) + params.ripple_phase))
    return level


def steady_state_friction(params: LuGreParams, v, q=None) -> np.ndarray:
    """Friction torque in N m at constant velocity v (..., n) rad/s (position q rad).

    ``sign(v) g(v, q) + sigma2 v``: the curve the bristle state settles to.
    Without ``q`` the ripple is left out (its mean over position).
    """
    v = np.asarray(v, dtype=float)
    return np.sign(v) * stribeck(params, v, q) + params.sigma2 * v


def bristle_step(params: LuGreParams, z, v, q, dt: float):
    """Advance the bristle state over ``dt`` s with velocity v held; exact.

    For constant v, ``dz/dt = v - a z`` with ``a = sigma0 |v| / g`` has the
    solution ``z(dt) = z e^{-a dt} + v (1 - e^{-a dt}) / a``, stable for any
    stiffness and step.

    Parameters
    ----------
    z : ndarray (..., n)
        Bristle deflection in rad.
    v : ndarray (..., n)
        Joint velocity in rad/s over the step.
    q : ndarray (..., n)
        Joint position in rad (for the ripple).
    dt : float
        Step in s.

    Returns
    -------
    z_new : ndarray (..., n)
        Deflection at the end of the step in rad.
    friction : ndarray (..., n)
        ``sigma0 z_new + sigma1 (z_new - z)/dt + sigma2 v`` in N m.
    """
    level = stribeck(params, v, q)
    x = params.sigma0 * np.abs(v) * dt / level
    decay = np.exp(-x)
    # (1 - e^{-x}) / x, with its limit 1 at x -> 0 (standstill).
    gain = np.where(x > 1e-12, -np.expm1(-x) / np.maximum(x, 1e-300), 1.0)
    z_new = z * decay + v * dt * gain
    friction = params.sigma0 * z_new + params.sigma1 * (z_new - z) / dt + params.sigma2 * v
    return z_new, friction
