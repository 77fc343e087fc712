"""Synthetic friction sweeps with a known steady-state friction curve.

Used by the tests and the benchmark of this package (the full simulator with
dynamic LuGre friction lives in :mod:`arcollide.sim`). One joint moves back
and forth over the same position range at each speed with a trapezoidal
target velocity; the measured velocity follows the target through a first
order lag (a tracking transient after every ramp); the torque is

    tau = g(q) + tau_F(dq) + inertia * ddq + noise

with ``g(q) = gravity_amplitude * cos(q)`` and ``tau_F`` a named model of
:mod:`arcollide.friction.models`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from arcollide.friction.models import evaluate
from arcollide.logs.jointlog import JointLog


def trapezoid_sweep(
    speeds: Sequence[float],
    q_low: float,
    q_high: float,
    accel: float,
    dt: float,
    dwell: float = 0.3,
) -> tuple[np.ndarray, np.ndarray]:
    """Target velocity of a back-and-forth sweep.

    Parameters
    ----------
    speeds : sequence of float
        Plateau speeds in rad/s; each gives one pass up and one pass down.
    q_low, q_high : float
        Position range in rad (starts at ``q_low``).
    accel : float
        Ramp acceleration in rad/s^2.
    dt : float
        Sample period in s.
    dwell : float
        Standstill between passes in s.

    Returns
    -------
    t : ndarray, shape (N,)
        Time in s.
    dq_ref : ndarray, shape (N,)
        Target velocity in rad/s.
    """
    distance = q_high - q_low
    pieces = [np.zeros(int(round(dwell / dt)))]
    for v in speeds:
        v = min(float(v), np.sqrt(accel * distance) * 0.999)
        t_ramp = v / accel
        t_flat = (distance - v * t_ramp) / v
        t_pass = 2 * t_ramp + t_flat
        tt = np.arange(0.0, t_pass, dt)
        prof = np.minimum.reduce([accel * tt, np.full_like(tt, v), accel * (t_pass - tt)])
        # Scale so the pass covers exactly `distance` despite sampling.
        prof *= distance / (prof.sum() * dt)
        for sign in (1.0, -1.0):
            pieces.append(sign * prof)
            pieces.append(np.zeros(int(round(dwell / dt))))
    dq_ref = np.concatenate(pieces)
    t = np.arange(dq_ref.size) * dt
    return t, dq_ref


def sweep_log(
    model: str,
    params: Mapping[str, float],
    joint: int = 0,
    n_joints: int = 1,
    speeds: Sequence[float] | None = None,
    q_range: tuple[float, float] = (-0.5, 0.5),
    accel: float = 8.0,
    dt: float = 0.01,
    gravity_amplitude: float = 20.0,
    inertia: float = 0.5,
    lag: float = 0.02,
    torque_noise: float = 0.2,
    velocity_noise: float = 0.001,
    held: Sequence[float] | None = None,
    with_target: bool = True,
    seed: int = 0,
    joint_names: Sequence[str] | None = None,
    gravity=None,
) -> JointLog:
    """A sweep log of one joint with known friction.

    Parameters
    ----------
    model, params : str, mapping
        True friction (see :mod:`arcollide.friction.models`); N m, rad/s.
    joint : int
        Index of the swept joint among ``n_joints``.
    speeds : sequence of float, optional
        Plateau speeds in rad/s; default 10 log-spaced in 0.01..1.5.
    q_range : (float, float)
        Swept position range in rad.
    accel : float
        Ramp acceleration, rad/s^2.
    dt : float
        Sample period, s.
    gravity_amplitude : float
        ``A`` of ``g(q) = A cos(q)``, N m.
    inertia : float
        Effective inertia of the swept joint, kg m^2.
    lag : float
        Time constant of velocity tracking, s.
    torque_noise, velocity_noise : float
        Standard deviation of white noise on torque [N m] and velocity [rad/s].
    held : sequence of float, optional
        Positions of the other joints in rad (default 0.3 each).
    with_target : bool
        Put the target velocity (``dq_ref``) and position in the log.
    seed : int
        Noise seed.
    joint_names : sequence of str, optional
        Default ``joint_1..joint_n``.
    gravity : callable, optional
        ``gravity(q) -> g`` with ``q``, ``g`` of shape (N, n) [rad, N m]
        (for example a robot model's ``gravity_torque``); replaces
        ``gravity_amplitude * cos(q)`` and also sets the held joints' torque.

    Returns
    -------
    JointLog
        ``metadata["truth"]`` holds the model, parameters and gravity amplitude.
    """
    rng = np.random.default_rng(seed)
    if speeds is None:
        speeds = np.geomspace(0.01, 1.5, 10)
    t, dq_ref_j = trapezoid_sweep(speeds, q_range[0], q_range[1], accel, dt)
    # First-order tracking lag, exact discretization.
    alpha = 1.0 - np.exp(-dt / lag) if lag > 0 else 1.0
    dq_j = np.empty_like(dq_ref_j)
    state = 0.0
    for i, r in enumerate(dq_ref_j):
        state += alpha * (r - state)
        dq_j[i] = state
    q_j = q_range[0] + np.concatenate(([0.0], np.cumsum(0.5 * (dq_j[1:] + dq_j[:-1]) * dt)))
    q_ref_j = q_range[0] + np.concatenate(([0.0], np.cumsum(dq_ref_j[:-1] * dt)))
    ddq_j = np.gradient(dq_j, t)
    n = n_joints
    names = tuple(joint_names) if joint_names is not None else tuple(f"joint_{k + 1}" for k in range(n))
    hold = np.full(n, 0.3) if held is None else np.asarray(held, dtype=float)
    q = np.tile(hold, (t.size, 1))
    q[:, joint] = q_j
    if gravity is None:
        g_all = np.full((t.size, n), 5.0)
        g_all[:, joint] = gravity_amplitude * np.cos(q_j)
    else:
        g_all = np.asarray(gravity(q), dtype=float)
    tau_j = (
        g_all[:, joint]
        + evaluate(model, params, dq_j)
        + inertia * ddq_j
        + torque_noise * rng.standard_normal(t.size)
    )
    dq = velocity_noise * rng.standard_normal((t.size, n))
    # Held joints carry their holding torque plus noise.
    tau = g_all + torque_noise * rng.standard_normal((t.size, n))
    dq[:, joint] = dq_j + velocity_noise * rng.standard_normal(t.size)
    tau[:, joint] = tau_j
    dq_ref = q_ref = None
    if with_target:
        dq_ref = np.zeros((t.size, n))
        dq_ref[:, joint] = dq_ref_j
        q_ref = np.tile(hold, (t.size, 1))
        q_ref[:, joint] = q_ref_j
    return JointLog(
        t=t, q=q, dq=dq, tau=tau, joint_names=names, dq_ref=dq_ref, q_ref=q_ref,
        metadata={"truth": {"model": model, "params": dict(params),
                            "gravity_amplitude": gravity_amplitude, "joint": names[joint]}},
    )


def relative_rms_error(
    model_fit: str,
    params_fit: Mapping[str, float],
    model_true: str,
    params_true: Mapping[str, float],
    v_min: float,
    v_max: float,
    n: int = 200,
) -> float:
    """RMS of (fitted - true) over RMS of true friction on ``[v_min, v_max]``.

    Speeds are log-spaced, like the sweep levels, so the low-speed part (the
    Stribeck dip) weighs as much as the viscous part.
    """
    v = np.geomspace(v_min, v_max, n)
    true = evaluate(model_true, params_true, v)
    fit = evaluate(model_fit, params_fit, v)
    return float(np.sqrt(np.mean((fit - true) ** 2)) / np.sqrt(np.mean(true**2)))
