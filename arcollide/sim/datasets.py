"""Simulated logs end to end: true robot, reference, closed loop, sensors, truth.

The functions here are the library behind ``arcollide simulate``:

* :func:`make_true_robot` builds the perturbed "true" robot and its friction
  from a nominal model and a robot seed (one physical arm: sweeps and
  collision logs made with the same robot seed describe the same robot);
* :func:`simulate_sweep_log` and :func:`simulate_collision_log` produce one
  :class:`SimulatedLog` (log, labels, truth) in memory;
* :func:`simulate_sweeps` and :func:`simulate_collisions` write sets of them
  (log, ``<stem>.labels.csv``, ``<stem>.truth.toml``) to a directory.

Every random draw of a log comes from ``numpy.random.SeedSequence([seed,
kind, index])``: the same options give the same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arcollide import __version__
from arcollide.errors import SimError
from arcollide.logs.jointlog import JointLog
from arcollide.logs.phases import PHASES, motion_phases
from arcollide.robot.model import RobotModel
from arcollide.sim.collisions import Collision, schedule_collisions
from arcollide.sim.engine import ControllerConfig, SimRun, run_closed_loop
from arcollide.sim.lugre import LuGreParams, default_lugre
from arcollide.sim.perturb import Perturbation, perturb_model
from arcollide.sim.plant import RigidBodyKernel
from arcollide.sim.sensors import SensorConfig, late_stamps, measured_torque, stamps_and_keep, velocity_noise
from arcollide.sim.trajectory import (
    Reference,
    default_sweep_speeds,
    random_point_to_point,
    sample_moves,
    sweep_moves,
)

FORMATS = ("mcap", "csv", "parquet")
_KIND_SWEEP, _KIND_COLLISION, _KIND_FREE = 1, 2, 3


@dataclass(frozen=True)
class TrueRobot:
    """The simulated physical arm.

    Attributes
    ----------
    nominal : RobotModel
        The user's model (feedforward, what the tools are given).
    true_model : RobotModel
        Perturbed links, payload, true rotor inertia.
    friction : LuGreParams
        True joint friction.
    truth : dict
        Perturbation record from :func:`arcollide.sim.perturb.perturb_model`.
    robot_seed : int
    """

    nominal: RobotModel
    true_model: RobotModel
    friction: LuGreParams
    truth: dict
    robot_seed: int


@dataclass(frozen=True)
class SimSettings:
    """Options shared by every simulated log (defaults documented per field type).

    Attributes
    ----------
    sensors : SensorConfig
    controller : ControllerConfig
    log_rate : float
        Rate in Hz at which samples are recorded (1000 = every control
        cycle; a divisor of the control rate).
    home : ndarray (n,), optional
        Pose the trajectories start from and sweeps hold; default
        :func:`default_home`.
    """

    sensors: SensorConfig = field(default_factory=SensorConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    log_rate: float = 1000.0
    home: tuple | None = None

    def decimation(self) -> int:
        """Control cycles per recorded sample; SimError when the log rate or the recorder cannot work."""
        ratio = 1.0 / (self.controller.dt * self.log_rate)
        step = int(round(ratio))
        if step < 1 or abs(ratio - step) > 1e-9:
            raise SimError(
                f"log rate {self.log_rate} Hz must divide the control rate {1.0 / self.controller.dt:.0f} Hz"
            )
        if self.sensors.late_prob > 0 and not self.sensors.catch_up_step < step * self.controller.dt:
            raise SimError(f"the recorder's catch-up step ({self.sensors.catch_up_step} s) must be shorter "
                           f"than the log's period ({step * self.controller.dt} s)")
        return step


@dataclass
class SimulatedLog:
    """One simulated recording in memory.

    Attributes
    ----------
    log : JointLog
        What a recorder would store (measured state and the target).
    labels : list of dict
        Label rows (``start``, ``end``, ``kind``, ``link``, ``peak_force``,
        ``peak_tau_ext``, ``site``, ``phase``); empty for collision-free logs.
    truth : dict
        The truth file's content.
    run : SimRun
        The raw closed-loop result (true states, applied and external torque).
    reference : Reference
    """

    log: JointLog
    labels: list
    truth: dict
    run: SimRun
    reference: Reference


def default_home(model: RobotModel) -> np.ndarray:
    """Start/hold pose in rad: elbow bent, wrist tilted, inside the limits."""
    home = np.zeros(model.n)
    pattern = [0.0, -0.5, 1.0, -0.5, 0.6, 0.0]
    home[: min(6, model.n)] = pattern[: min(6, model.n)]
    return np.clip(home, model.q_min + 0.2, model.q_max - 0.2)


def make_true_robot(
    nominal: RobotModel,
    perturbation: Perturbation | None = None,
    robot_seed: int = 0,
    friction: LuGreParams | None = None,
) -> TrueRobot:
    """Perturb the nominal model and attach the true friction (see :class:`TrueRobot`)."""
    true_model, truth = perturb_model(nominal, perturbation, seed=robot_seed)
    fr = friction if friction is not None else default_lugre(nominal.joint_names, nominal.tau_max)
    if fr.n != nominal.n:
        raise SimError(f"friction has {fr.n} joints, the robot {nominal.n}")
    return TrueRobot(nominal, true_model, fr, truth, int(robot_seed))


def _rng(seed: int, kind: int, index: int, stream: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), kind, int(index), stream]))


def _feedforward(nominal: RobotModel, ref: Reference) -> np.ndarray:
    from arcollide.robot.dynamics import inverse_dynamics

    return inverse_dynamics(nominal, ref.q, ref.dq, ref.ddq)


def _ee_path_length(model: RobotModel):
    kernel = RigidBodyKernel(model)
    tool = model.tool[:3, 3]
    s = np.linspace(0.0, 1.0, 17)[:, None]

    def length(q_from, q_to):
        fr = kernel.frames(q_from + s * (q_to - q_from))
        pos = fr.rot[:, -1] @ tool + fr.origin[:, -1]
        return float(np.linalg.norm(np.diff(pos, axis=0), axis=1).sum())

    return length


def _to_log(robot: TrueRobot, run: SimRun, ref: Reference, settings: SimSettings, rng, meta: dict) -> JointLog:
    """Measured torque, velocity noise, time stamps, drops and decimation -> JointLog.

    The realistic parts (velocity noise, late stamps) draw from ``rng`` after
    the clean ones, so a clean model's log does not depend on them.
    """
    sensors = settings.sensors
    dt = settings.controller.dt
    tau_meas = measured_torque(run.tau_cmd, sensors, robot.true_model, rng)
    stamps, keep = stamps_and_keep(run.t.size, dt, sensors, rng)
    dq_meas = run.dq_meas
    if sensors.velocity_noise > 0:
        dq_meas = dq_meas + velocity_noise(run.t.size, dq_meas.shape[1], dt, sensors, rng)
    step = settings.decimation()
    take = np.zeros(run.t.size, dtype=bool)
    take[::step] = True
    take &= keep
    meta = dict(meta)
    meta["dropped_samples"] = int((~keep[::step]).sum())
    t = stamps[take]
    if sensors.late_prob > 0:
        t = late_stamps(t, dt * step, sensors, rng)
    return JointLog(
        t=t, q=run.q_meas[take], dq=dq_meas[take], tau=tau_meas[take],
        joint_names=robot.nominal.joint_names, dq_ref=ref.dq[take], q_ref=ref.q[take],
        metadata=meta,
    )


def _common_truth(robot: TrueRobot, settings: SimSettings, seed: int, kind: str, run: SimRun) -> dict:
    from arcollide._fileio import sha256_file

    nominal = robot.nominal
    src = nominal.source
    sens = settings.sensors
    ctl = settings.controller
    truth = {
        "simulator": {
            "version": __version__,
            "kind": kind,
            "seed": int(seed),
            "robot_seed": robot.robot_seed,
            "nominal_robot": str(src.name) if src else nominal.name,
            "nominal_robot_sha256": sha256_file(src) if src and Path(src).is_file() else "",
            "control_period": ctl.dt,
            "substeps": int(ctl.substeps),
            "log_rate": float(settings.log_rate),
            "duration": float(run.t[-1]),
        },
        "joint_names": list(nominal.joint_names),
        "friction": {
            "model": "lugre",
            "formula": "g = (fc + (fs - fc) exp(-|v/vs|^delta)) (1 + ripple sin(ripple_freq q + ripple_phase)); "
            "dz/dt = v - sigma0 |v| z / g; tau_F = sigma0 z + sigma1 dz/dt + sigma2 v",
            "units": "sigma0 N m/rad, sigma1 and sigma2 N m s/rad, fc and fs N m, vs rad/s",
        },
        "model": {k: robot.truth[k] for k in ("seed", "mass_error", "inertia_error", "com_shift")},
        "links": robot.truth["links"],
        "payload": robot.truth["payload"],
        "rotor": robot.truth["rotor"],
        "controller": {
            "kind": "joint PD + nominal inverse-dynamics feedforward",
            "bandwidth_hz": ctl.bandwidth_hz,
            "damping": ctl.damping,
            "kp": [float(x) for x in run.gains["kp"]],
            "kd": [float(x) for x in run.gains["kd"]],
        },
        "sensors": {
            "encoder_bits": int(sens.encoder_bits),
            "position_step": [float(x) for x in sens.position_step(nominal.gear_ratio)],
            "velocity_tau": sens.velocity_tau,
            "torque_noise": [float(x) for x in sens.torque_sigma(nominal.tau_max)],
            "torque_step": [
                float(x) for x in sens.torque_step(nominal.torque_constant, nominal.gear_ratio, nominal.tau_max)
            ],
            "jitter": sens.jitter,
            "drop_prob": sens.drop_prob,
        },
    }
    if sens.realistic_parts:  # clean truth files keep their bytes
        truth["sensors"].update({
            "velocity_noise": sens.velocity_noise,
            "late_prob": sens.late_prob,
            "late_min": sens.late_min,
            "late_shape": sens.late_shape,
            "late_max": sens.late_max,
            "catch_up_step": sens.catch_up_step,
        })
    for i, name in enumerate(nominal.joint_names):
        truth["friction"][name] = robot.friction.joint(i)
    return truth


def simulate_sweep_log(
    robot: TrueRobot,
    joint: int | str,
    speeds=None,
    seed: int = 0,
    settings: SimSettings | None = None,
    accel: float = 3.0,
    plateau: float = 2.5,
    progress: str | None = None,
) -> SimulatedLog:
    """Back-and-forth sweep of one joint at constant speeds, the others held.

    Parameters
    ----------
    robot : TrueRobot
    joint : int or str
        Joint index or name.
    speeds : array_like, optional
        Speeds in rad/s (default :func:`default_sweep_speeds`: 10 levels,
        0.01 to 1.5 rad/s). Each covers ``clip(speed * plateau, 0.04, 1.0)``
        rad at constant speed in both directions (see
        :func:`arcollide.sim.trajectory.sweep_range`).
    seed : int
        Noise seed.
    accel : float
        Ramp acceleration in rad/s^2.
    plateau : float
        Target duration in s of one constant-speed pass.
    """
    settings = settings or SimSettings()
    model = robot.nominal
    j = _joint_index(model, joint)
    speeds = default_sweep_speeds() if speeds is None else np.asarray(speeds, dtype=float)
    if speeds.size == 0 or np.any(~(speeds > 0)):
        raise SimError(f"sweep speeds must be positive numbers, got {speeds.tolist()}")
    if np.any(speeds > model.dq_max[j]):
        raise SimError(
            f"sweep speed {speeds.max():g} rad/s exceeds the velocity limit {model.dq_max[j]:g} rad/s "
            f"of {model.joint_names[j]}"
        )
    if plateau <= 0 or accel <= 0:
        raise SimError(f"plateau ({plateau} s) and acceleration ({accel} rad/s^2) must be positive")
    home = np.asarray(settings.home, dtype=float) if settings.home is not None else default_home(model)
    moves, plateaus = sweep_moves(j, float(home[j]), speeds, accel=accel, plateau=plateau, n=model.n)
    dt = settings.controller.dt
    ref = sample_moves(home, moves, dt)
    lo = ref.q[:, j].min()
    hi = ref.q[:, j].max()
    if lo < model.q_min[j] or hi > model.q_max[j]:
        raise SimError(
            f"sweep of {model.joint_names[j]} spans {lo:.2f}..{hi:.2f} rad, outside its limits "
            f"{model.q_min[j]:.2f}..{model.q_max[j]:.2f}; choose lower speeds or another home pose"
        )
    run = run_closed_loop(
        robot.true_model, ref, _feedforward(model, ref), robot.friction, settings.sensors,
        controller=settings.controller, progress=progress,
    )
    rng = _rng(seed, _KIND_SWEEP, j, 1)
    meta = {"simulated": True, "kind": "sweep", "joint": model.joint_names[j]}
    log = _to_log(robot, run, ref, settings, rng, meta)
    truth = _common_truth(robot, settings, seed, "sweep", run)
    truth["sweep"] = {"joint": model.joint_names[j], "home": [float(x) for x in home], "plateaus": plateaus}
    truth["collisions"] = []
    return SimulatedLog(log, [], truth, run, ref)


def _joint_index(model: RobotModel, joint) -> int:
    if isinstance(joint, (int, np.integer)):
        if not 0 <= int(joint) < model.n:
            raise SimError(f"joint index {joint} out of range for {model.n} joints")
        return int(joint)
    if joint not in model.joint_names:
        raise SimError(f"unknown joint '{joint}' (robot has {', '.join(model.joint_names)})")
    return model.joint_names.index(joint)


def simulate_collision_log(
    robot: TrueRobot,
    duration: float = 60.0,
    n_collisions: int = 5,
    seed: int = 0,
    index: int = 0,
    settings: SimSettings | None = None,
    ee_speed: float = 0.4,
    force_range: tuple[float, float] = (5.0, 150.0),
    progress: str | None = None,
) -> SimulatedLog:
    """Random point-to-point motion with ``n_collisions`` contacts (0: collision-free).

    Parameters
    ----------
    duration : float
        Log length in s.
    n_collisions : int
        Number of contact events.
    seed, index : int
        Seed of the set and index of this log in it.
    ee_speed : float
        Typical peak end-effector speed in m/s (the paper's 0.4).
    force_range : (float, float)
        Peak contact forces in N, drawn log-uniformly.
    """
    settings = settings or SimSettings()
    if duration < 5.0:
        raise SimError(f"duration must be at least 5 s, got {duration}")
    if n_collisions < 0:
        raise SimError(f"number of collisions must not be negative, got {n_collisions}")
    if not 0 < ee_speed <= 2.0:
        raise SimError(f"end-effector speed must be in (0, 2] m/s, got {ee_speed}")
    model = robot.nominal
    kind = _KIND_COLLISION if n_collisions else _KIND_FREE
    home = np.asarray(settings.home, dtype=float) if settings.home is not None else default_home(model)
    half = np.array([1.5, 0.6, 0.8, 1.2, 1.2, 1.8][: model.n] + [1.0] * max(0, model.n - 6))
    moves = random_point_to_point(
        _rng(seed, kind, index, 0), duration, home, half, model.q_min, model.q_max, model.dq_max,
        _ee_path_length(model), ee_speed=ee_speed,
    )
    dt = settings.controller.dt
    ref = sample_moves(home, moves, dt, tail=0.0)
    n_target = int(round(duration / dt))
    if ref.t.size < n_target:
        pad = n_target - ref.t.size
        ref = Reference(
            np.arange(n_target) * dt,
            np.vstack([ref.q, np.tile(ref.q[-1], (pad, 1))]),
            np.vstack([ref.dq, np.zeros((pad, model.n))]),
            np.vstack([ref.ddq, np.zeros((pad, model.n))]),
        )
    else:
        ref = Reference(ref.t[:n_target], ref.q[:n_target], ref.dq[:n_target], ref.ddq[:n_target])
    phases = motion_phases(ref.t, ref.dq, ref.ddq)
    events = schedule_collisions(
        _rng(seed, kind, index, 1), model, ref, phases, n_collisions, force_range=force_range
    )
    run = run_closed_loop(
        robot.true_model, ref, _feedforward(model, ref), robot.friction, settings.sensors,
        collisions=events, controller=settings.controller, progress=progress,
    )
    meta = {"simulated": True, "kind": "collisions" if n_collisions else "collision-free"}
    log = _to_log(robot, run, ref, settings, _rng(seed, kind, index, 2), meta)
    truth = _common_truth(robot, settings, seed, "collisions" if n_collisions else "collision-free", run)
    truth["trajectory"] = {"ee_speed": ee_speed, "home": [float(x) for x in home], "moves": len(moves)}
    counts = np.bincount(phases, minlength=len(PHASES)) * dt
    truth["phase_time"] = {name: float(counts[i]) for i, name in enumerate(PHASES)}
    labels, rows = [], []
    for c in events:
        row = _collision_truth(model, c, run, phases)
        rows.append(row)
        labels.append({
            "start": c.start, "end": c.end, "kind": c.kind, "link": c.link,
            "peak_force": round(c.peak_force, 3), "peak_tau_ext": round(row["peak_tau_ext_max"], 3),
            "site": c.site, "phase": row["phase"],
        })
    truth["collisions"] = rows
    return SimulatedLog(log, labels, truth, run, ref)


def _collision_truth(model: RobotModel, c: Collision, run: SimRun, phases: np.ndarray) -> dict:
    dt = float(run.t[1] - run.t[0])
    k0 = max(0, int(np.floor(c.start / dt)))
    k1 = min(run.t.size, int(np.ceil(c.end / dt)) + 1)
    peak = np.abs(run.tau_ext[k0:k1]).max(axis=0)
    j = int(np.argmax(peak))
    return {
        "start": c.start,
        "end": c.end,
        "kind": c.kind,
        "link": c.link,
        "link_name": model.joints[c.link].link_name or model.joint_names[c.link],
        "site": c.site,
        "point": [float(x) for x in c.point],
        "direction": [float(x) for x in c.direction],
        "peak_force": c.peak_force,
        "peak_tau_ext": [float(x) for x in peak],
        "peak_tau_ext_max": float(peak[j]),
        "peak_tau_ext_joint": model.joint_names[j],
        "phase": PHASES[int(phases[k0])],
    }
