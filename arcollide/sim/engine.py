"""Closed-loop simulation of one log: controller, true plant, friction, sensors.

Each 1 ms control cycle (the AR10's EtherCAT period):

1. the drives read the encoders (quantized through the gear) and form the
   filtered velocity (:mod:`arcollide.sim.sensors`);
2. the controller commands ``tau = tau_ff + Kp (q_ref - q) + Kd (dq_ref - dq)``
   from the measured state, with ``tau_ff`` the *nominal* model's inverse
   dynamics on the reference (so model error shows up as it does on a real
   arm), clipped to the torque limits, held for the cycle;
3. the true plant ``M(q) q'' + C q' + g + tau_F = tau + tau_ext`` is advanced
   over ``substeps`` sub-steps (default 4, 0.25 ms): the rigid-body terms are
   evaluated once per cycle at the predicted mid-cycle state (second-order
   accurate), friction and velocity are updated every sub-step (LuGre
   bristles exactly, :func:`arcollide.sim.lugre.bristle_step`; velocity and
   position exactly for the acceleration held over the sub-step).

The logged torque is the commanded torque as the drive measures it (current
noise and quantization added afterwards, they do not feed back).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from arcollide.errors import SimError
from arcollide.robot.model import RobotModel
from arcollide.sim.collisions import Collision
from arcollide.sim.lugre import LuGreParams
from arcollide.sim.plant import RigidBodyKernel
from arcollide.sim.sensors import SensorConfig
from arcollide.sim.trajectory import Reference


@dataclass(frozen=True)
class ControllerConfig:
    """Joint PD with nominal feedforward.

    Attributes
    ----------
    bandwidth_hz : float
        Closed-loop bandwidth per joint in Hz: ``Kp = J w^2``, ``Kd = 2 zeta w J``
        with ``w = 2 pi bandwidth`` and J the true diagonal inertia at the
        start pose (the drive is tuned on the real arm).
    damping : float
        Damping ratio zeta.
    dt : float
        Control period in s (1 ms).
    substeps : int
        Plant integration sub-steps per control period.
    """

    bandwidth_hz: float = 8.0
    damping: float = 1.0
    dt: float = 1e-3
    substeps: int = 4

    def __post_init__(self) -> None:
        if self.bandwidth_hz < 0 or self.damping < 0:
            raise SimError("controller bandwidth and damping must not be negative")
        if not 0 < self.dt <= 0.01:
            raise SimError(f"control period must be in (0, 10 ms], got {self.dt} s")
        if not 1 <= int(self.substeps) <= 100:
            raise SimError(f"substeps must be between 1 and 100, got {self.substeps}")


@dataclass
class SimRun:
    """Everything one closed-loop run produced, on the 1 kHz control grid.

    Attributes
    ----------
    t : ndarray (N,)
        Control instants in s.
    q, dq : ndarray (N, n)
        True joint positions (rad) and velocities (rad/s).
    q_meas, dq_meas : ndarray (N, n)
        What the drives reported (quantized position, filtered velocity).
    tau_cmd : ndarray (N, n)
        Commanded (and applied) motor torque in N m, before measurement noise.
    tau_ext : ndarray (N, n)
        External joint torque from collisions in N m (mean over the cycle).
    friction : ndarray (N, n)
        True friction torque in N m at the end of each cycle.
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    q_meas: np.ndarray
    dq_meas: np.ndarray
    tau_cmd: np.ndarray
    tau_ext: np.ndarray
    friction: np.ndarray
    gains: dict = field(default_factory=dict)


def run_closed_loop(
    true_model: RobotModel,
    ref: Reference,
    feedforward: np.ndarray,
    friction: LuGreParams | None,
    sensors: SensorConfig,
    collisions: list[Collision] = (),
    controller: ControllerConfig | None = None,
    q0: np.ndarray | None = None,
    dq0: np.ndarray | None = None,
    gains: tuple[np.ndarray, np.ndarray] | None = None,
    progress: str | None = None,
) -> SimRun:
    """Simulate the controlled true robot along a reference.

    Parameters
    ----------
    true_model : RobotModel
        The plant (perturbed links, payload, true rotor inertia).
    ref : Reference
        Reference on the control grid (``ref.t[k] = k dt``).
    feedforward : ndarray (N, n)
        Feedforward torque in N m (the nominal inverse dynamics of ``ref``).
    friction : LuGreParams or None
        True joint friction; None for a frictionless plant.
    sensors : SensorConfig
        Encoder resolution and velocity filter (used in the loop).
    collisions : list of Collision
        Contact events, non-overlapping.
    controller : ControllerConfig, optional
    q0, dq0 : ndarray (n,), optional
        Initial true state; default the reference's first sample.
    gains : (Kp, Kd), optional
        Override the PD gains (N m/rad, N m s/rad); zeros give an open loop.
    progress : str, optional
        Progress-bar label (shown on a terminal).

    Returns
    -------
    SimRun
    """
    ctl = controller or ControllerConfig()
    dt = ctl.dt
    n = true_model.n
    n_steps = ref.t.size
    if feedforward.shape != (n_steps, n):
        raise SimError(f"feedforward has shape {feedforward.shape}, expected {(n_steps, n)}")
    kernel = RigidBodyKernel(true_model)
    q = np.array(ref.q[0] if q0 is None else q0, dtype=float)
    dq = np.array(np.zeros(n) if dq0 is None else dq0, dtype=float)
    if gains is None:
        mass0, _, _ = kernel.terms(q[None], np.zeros((1, n)))
        inertia = np.diag(mass0[0])
        w = 2.0 * np.pi * ctl.bandwidth_hz
        kp = inertia * w**2
        kd = 2.0 * ctl.damping * w * inertia
    else:
        kp, kd = (np.broadcast_to(np.asarray(g, dtype=float), (n,)).copy() for g in gains)
    tau_lim = np.where(np.isfinite(true_model.tau_max), true_model.tau_max, 1e9)

    enc_step = sensors.position_step(true_model.gear_ratio)
    inv_enc = 1.0 / enc_step
    beta = dt / (sensors.velocity_tau + dt)

    sub = int(ctl.substeps)
    h = dt / sub
    half_h2 = 0.5 * h * h
    use_friction = friction is not None
    if use_friction:
        s0, s1, s2 = friction.sigma0, friction.sigma1, friction.sigma2
        fc, dfs = friction.fc, friction.fs - friction.fc
        inv_vs, delta = 1.0 / friction.vs, friction.delta
        rip, rip_k, rip_ph = friction.ripple, friction.ripple_freq, friction.ripple_phase
        s0h = s0 * h
        s1_over_h = s1 / h
    z = np.zeros(n)

    # Per-step external force: collisions do not overlap, so one index each.
    active = np.full(n_steps, -1)
    for idx, c in enumerate(collisions):
        k0 = max(0, int(np.floor(c.start / dt)))
        k1 = min(n_steps, int(np.ceil(c.end / dt)) + 1)
        active[k0:k1] = idx
    mid_times = ref.t + 0.5 * dt
    force_mag = np.zeros(n_steps)
    for idx, c in enumerate(collisions):
        sel = active == idx
        force_mag[sel] = c.magnitude(mid_times[sel])

    out_q = np.empty((n_steps, n))
    out_dq = np.empty((n_steps, n))
    out_qm = np.empty((n_steps, n))
    out_dqm = np.empty((n_steps, n))
    out_u = np.empty((n_steps, n))
    out_ext = np.zeros((n_steps, n))
    out_fr = np.zeros((n_steps, n))

    q_meas_prev = np.round(q * inv_enc) * enc_step
    dq_meas = dq.copy()
    acc = np.zeros(n)
    friction_now = np.zeros(n)
    q_ref, dq_ref = ref.q, ref.dq
    bar = tqdm(total=n_steps, desc=progress, disable=progress is None or None, leave=False, mininterval=0.5)
    for k in range(n_steps):
        q_meas = np.round(q * inv_enc) * enc_step
        dq_meas = dq_meas + beta * ((q_meas - q_meas_prev) / dt - dq_meas)
        q_meas_prev = q_meas
        u = feedforward[k] + kp * (q_ref[k] - q_meas) + kd * (dq_ref[k] - dq_meas)
        u = np.clip(u, -tau_lim, tau_lim)
        out_q[k] = q
        out_dq[k] = dq
        out_qm[k] = q_meas
        out_dqm[k] = dq_meas
        out_u[k] = u

        q_mid = q + (0.5 * dt) * dq
        dq_mid = dq + (0.5 * dt) * acc
        mass, bias, frames = kernel.terms(q_mid[None], dq_mid[None])
        inv_mass = np.linalg.inv(mass[0])
        rhs = u - bias[0]
        if active[k] >= 0:
            c = collisions[active[k]]
            jac = kernel.point_jacobian(frames, c.link, c.point)[0]
            ext = jac.T @ (force_mag[k] * c.direction)
            out_ext[k] = ext
            rhs = rhs + ext
        if use_friction:
            ripple_factor = 1.0 + rip * np.sin(rip_k * q_mid + rip_ph)
            fc_k = fc * ripple_factor
            dfs_k = dfs * ripple_factor
            for _ in range(sub):
                speed = np.abs(dq)
                level = fc_k + dfs_k * np.exp(-((speed * inv_vs) ** delta))
                x = np.maximum(s0h * speed / level, 1e-15)
                em1 = np.expm1(-x)
                z_new = z * (1.0 + em1) - dq * h * em1 / x
                friction_now = s0 * z_new + s1_over_h * (z_new - z) + s2 * dq
                z = z_new
                acc = inv_mass @ (rhs - friction_now)
                # exact for the held acceleration: keeps the scheme second order
                q = q + h * dq + half_h2 * acc
                dq = dq + h * acc
        else:
            acc = inv_mass @ rhs
            q = q + dt * dq + (0.5 * dt * dt) * acc
            dq = dq + dt * acc
        out_fr[k] = friction_now
        if not np.all(np.isfinite(q)):
            raise SimError(f"simulation diverged at t = {ref.t[k]:.3f} s (step too large for the friction stiffness?)")
        if k % 1000 == 999:
            bar.update(1000)
    bar.close()
    return SimRun(
        t=ref.t.copy(), q=out_q, dq=out_dq, q_meas=out_qm, dq_meas=out_dqm,
        tau_cmd=out_u, tau_ext=out_ext, friction=out_fr, gains={"kp": kp, "kd": kd},
    )
