"""``fit-model``: a less wrong robot model from the robot's own collision-free logs.

Reads logs, leaves out labelled collision windows, builds the momentum-form
equations of :mod:`arcollide.robot.identify` per log, solves them on the
fitting logs and measures the momentum observer's collision-free residual r
before (nominal model) and after (identified model) on the fitting logs and
on held-apart logs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arcollide import __version__
from arcollide._fileio import sha256_file
from arcollide._parallel import active_cluster, grouped_map, parallel_map
from arcollide._storage import as_path
from arcollide.detect.filters import presliding_state
from arcollide.detect.pipeline import presliding_travel
from arcollide.detect.presliding import PreslidingEstimate, estimate_presliding
from arcollide.errors import DetectError, IdentificationError
from arcollide.friction import FrictionSet, load_friction
from arcollide.logs import JointLog, read_labels, read_log, validate_labels
from arcollide.robot import RobotModel, load_robot
from arcollide.robot.identify import (
    IdentificationResult,
    WindowData,
    free_segments,
    identify,
    window_equations,
)
from arcollide.robot.regressor import PARAMS_PER_BODY
from arcollide.robot.write import write_model

RESIDUAL_GAIN = 25.0
"""Observer gain K_O (1/s) of the before/after residual comparison."""
MOVING_RAD_S = 0.01
"""Speed above which a joint counts as moving, rad/s (velocity friction only)."""


@dataclass
class LoadedLog:
    """A log with its label windows (K, 2) in s, or ``None`` when unlabeled."""

    log: JointLog
    windows: np.ndarray | None


def load_logs(paths: Sequence[Path], robot: RobotModel, jobs: int = 1) -> list[LoadedLog]:
    """Read logs in the model's joint order, with their label windows."""
    return parallel_map(_load_one, [(as_path(p), robot) for p in paths], jobs=jobs, progress="reading logs")


def _load_one(args) -> LoadedLog:
    path, robot = args
    log = read_log(path, robot=robot)
    labels = read_labels(path)
    if labels is None:
        return LoadedLog(log, None)
    validate_labels(labels, log)
    return LoadedLog(log, np.column_stack((labels.start, labels.end)) if len(labels) else None)


def residual_with_mask(
    model: RobotModel, friction: FrictionSet, item: LoadedLog, gain: float = RESIDUAL_GAIN,
    presliding: np.ndarray | None = None, settle_s: float = 1.0, margin_s: float = 0.5,
) -> tuple[np.ndarray, np.ndarray]:
    """Momentum-observer residual r of a whole log and the samples fit-model counts.

    Parameters
    ----------
    model : RobotModel
    friction : FrictionSet
    item : LoadedLog
    gain : float
        Observer gain K_O, 1/s.
    presliding : ndarray, shape (n,), optional
        Presliding distance per joint in rad: friction is the ``presliding``
        standstill setting of the detectors (smooth through reversals,
        holding the last direction's level at standstill), and every
        collision-free sample counts. Without it friction is the model of
        the measured velocity and only samples where the joint moves
        (``|q'| >= 0.01`` rad/s) count: at standstill the velocity model
        cannot say what friction holds.
    settle_s : float
        Observer start-up left out, s.
    margin_s : float
        Time left out around label windows, s.

    Returns
    -------
    r : ndarray, shape (N, n)
        Residual in N m.
    counted : ndarray, shape (N, n), bool
        Collision-free samples past start-up (and moving, without ``presliding``).
    """
    from arcollide.detect.filters import momentum_observer, observer_input
    from arcollide.detect.pipeline import prepare_log

    log = item.log
    terms = prepare_log(log, model, friction)
    if presliding is None:
        tau_f = terms.friction_torque("velocity")
    else:
        tau_f = terms.friction_torque("presliding", presliding=np.asarray(presliding, dtype=np.float64))
    u = observer_input(terms.tau_m, tau_f, terms.coriolis_t, terms.gravity)
    r = momentum_observer(log.t, terms.p, u, gain)
    keep = np.zeros(log.n_samples, dtype=bool)
    for seg in free_segments(log, item.windows, margin_s):
        keep[seg] = True
    keep &= log.t >= log.t[0] + settle_s
    counted = np.repeat(keep[:, None], log.n_joints, axis=1)
    if presliding is None:
        counted &= np.abs(log.dq) >= MOVING_RAD_S
    return r, counted


def free_motion_residual(
    model: RobotModel, friction: FrictionSet, item: LoadedLog, gain: float = RESIDUAL_GAIN,
    presliding: np.ndarray | None = None,
) -> np.ndarray:
    """Residual r (N m, (N, n)) of :func:`residual_with_mask`, NaN where not counted."""
    r, counted = residual_with_mask(model, friction, item, gain, presliding)
    return np.where(counted, r, np.nan)


def _equations(args) -> WindowData:
    model, friction, item, window_s, regressor_step, presliding, unloaded = args
    log = item.log
    names = log.joint_names
    if presliding is None:
        tau_f = friction.torque(names, log.dq)
    else:
        tau_f = friction.presliding_torque(names, log.dq, presliding_state(presliding_travel(log.q), presliding))
    data = window_equations(model, log, tau_f, item.windows, window_s=window_s, regressor_step=regressor_step)
    if unloaded:
        # The arm without its payload: the same link and rotor parameters, no payload term.
        data.a[:, PARAMS_PER_BODY * model.n : PARAMS_PER_BODY * (model.n + 1)] = 0.0
    return data


EQUATION_MARGIN_S = 0.5
"""Time left out around label windows by the equations, s (``window_equations``' default)."""
MAX_BATCHES_PER_LOG = 16
"""Most window batches a log's equations are cut into on a cluster."""


def _log_friction(args) -> tuple[JointLog, np.ndarray]:
    """A log and its friction torque (N, n) in N m: what its window batches share on a worker."""
    item, friction, presliding = args
    log = item.log
    if presliding is None:
        return log, friction.torque(log.joint_names, log.dq)
    return log, friction.presliding_torque(log.joint_names, log.dq,
                                           presliding_state(presliding_travel(log.q), presliding))


def _batch_equations(shared, args) -> list[WindowData]:
    """The equations of a batch of collision-free segments of one log, one WindowData per segment.

    Windows start at each segment's start, so a segment's equations are the
    same alone as inside its whole log.
    """
    log, tau_f = shared
    model, segments, window_s, regressor_step, unloaded = args
    out = []
    for seg in segments:
        data = window_equations(model, log.take(seg), tau_f[seg], None, window_s=window_s,
                                margin_s=EQUATION_MARGIN_S, regressor_step=regressor_step)
        if unloaded:
            data.a[:, PARAMS_PER_BODY * model.n : PARAMS_PER_BODY * (model.n + 1)] = 0.0
        out.append(data)
    return out


def _equations_on_cluster(cluster, model, friction, items: Sequence[LoadedLog], unloaded: Sequence[bool],
                          window_s: float, regressor_step: int, presliding) -> list[WindowData]:
    """Per log, what :func:`_equations` gives, built per batch of segments on the cluster."""
    batches_per_log = min(MAX_BATCHES_PER_LOG, -(-2 * cluster.workers // max(1, len(items))))
    work = []
    for item, bare in zip(items, unloaded):
        segments = free_segments(item.log, item.windows, EQUATION_MARGIN_S)
        size = -(-len(segments) // batches_per_log) if segments else 1
        work.append([(model, segments[i:i + size], window_s, regressor_step, bare)
                     for i in range(0, len(segments), size)])
    parts = grouped_map(_log_friction, [(it, friction, presliding) for it in items], _batch_equations, work,
                        progress="building equations: log x window batch")
    out = []
    for item, per_log in zip(items, parts):
        if per_log:
            # per log first, in segment order: the rows and the summed duration of one pass over the log
            out.append(WindowData.concatenate([d for batch in per_log for d in batch]))
        else:  # no collision-free segment: the log's (empty) equations, as one pass gives them
            out.append(window_equations(model, item.log, np.zeros_like(item.log.tau), item.windows,
                                        window_s=window_s, margin_s=EQUATION_MARGIN_S, regressor_step=regressor_step))
    return out


def _stats(model, friction, items: Sequence[LoadedLog], presliding=None) -> dict[str, list[float]] | None:
    """RMS and maximum |r| per joint (N m) over the counted samples (:func:`residual_with_mask`)."""
    if not items:
        return None
    r = np.concatenate([free_motion_residual(model, friction, it, presliding=presliding) for it in items])
    counted = np.isfinite(r)
    if not counted.any():
        return None
    r0 = np.where(counted, r, 0.0)
    n = np.maximum(counted.sum(axis=0), 1)
    return {
        "rms": np.sqrt((r0**2).sum(axis=0) / n).tolist(),
        "max": np.abs(r0).max(axis=0).tolist(),
        "samples": counted.sum(axis=0).tolist(),
    }


def estimate_log_presliding(model: RobotModel, friction: FrictionSet, items: Sequence[LoadedLog],
                            settle_s: float = 1.0, margin_s: float = 0.5) -> PreslidingEstimate:
    """Presliding distances (rad) from the collision-free parts of logs (:mod:`arcollide.detect.presliding`)."""
    from arcollide.detect.pipeline import prepare_log

    def pairs():
        for it in items:  # prepared on demand: the estimate stops at its sample budget
            log = it.log
            keep = np.zeros(log.n_samples, dtype=bool)
            for seg in free_segments(log, it.windows, margin_s):
                keep[seg] = True
            yield prepare_log(log, model, friction), keep & (log.t >= log.t[0] + settle_s)

    try:
        return estimate_presliding(pairs())
    except DetectError as exc:
        raise IdentificationError(f"fit-model: {exc}") from None


_HINTS = {
    "payload.m": "move joints 2 and 3 through large angles so the payload's weight changes its lever",
    "rotor": "accelerate and decelerate {joint} briskly (its rotor inertia shows only in acceleration)",
}


def _unidentified_key_parameters(result: IdentificationResult, model: RobotModel) -> list[str]:
    ok = result.identified()
    missing = []
    payload_m = PARAMS_PER_BODY * model.n
    if not ok[payload_m]:
        missing.append(f"payload mass ({_HINTS['payload.m']})")
    rotor0 = PARAMS_PER_BODY * (model.n + 1)
    for i, joint in enumerate(model.joints):
        if not ok[rotor0 + i]:
            missing.append(f"rotor inertia of {joint.name} ({_HINTS['rotor'].format(joint=joint.name)})")
    return missing


@dataclass
class FitModelReport:
    """Result of :func:`fit_model`: identification plus before/after residuals."""

    result: IdentificationResult
    nominal: RobotModel
    fit_paths: list[Path]
    holdout_paths: list[Path]
    residual: dict[str, Any]
    unidentified: list[str]
    unloaded_paths: list[Path] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the ``--json`` output)."""
        res, nominal = self.result, self.nominal
        ok = res.identified()
        return {
            "robot": str(nominal.source) if nominal.source else nominal.name,
            "joints": list(nominal.joint_names),
            "payload": {
                "mass": res.payload.mass,
                "mass_std": float(res.std[PARAMS_PER_BODY * nominal.n]),
                "com": res.payload.com.tolist(),
                "inertia": res.payload.inertia_vector().tolist(),
            },
            "rotor_inertia": {
                j.name: {
                    "identified": float(res.rotor_inertia[i]),
                    "nominal": float(nominal.rotor_inertia[i]),
                    "reflected": float(res.rotor_inertia[i] * nominal.gear_ratio[i] ** 2),
                }
                for i, j in enumerate(nominal.joints)
            },
            "link_mass": {
                (j.link_name or j.name): {"identified": float(res.model.masses[i]), "nominal": float(nominal.masses[i])}
                for i, j in enumerate(nominal.joints)
            },
            "identified_parameters": int(ok.sum()),
            "parameters": len(ok),
            "unidentified_key_parameters": self.unidentified,
            "condition_number": res.condition,
            "equations": res.rows,
            "moving_time_s": res.duration_s,
            "residual": self.residual,
            "payload_mass_source": (
                "the difference between the logs with the payload and the --unloaded logs of the same arm"
                if self.unloaded_paths else
                "the prior only, in part: without logs of the arm without its payload (--unloaded), joint "
                "torques cannot tell the payload's mass from the wrist links' (each link's mass enters only "
                "grouped with its neighbour's first moment), so link mass errors move into the payload"),
            "fit_logs": [str(p) for p in self.fit_paths],
            "unloaded_logs": [str(p) for p in self.unloaded_paths],
            "holdout_logs": [str(p) for p in self.holdout_paths],
        }


def split_holdout(paths: Sequence[Path], holdout: Sequence[Path] | None) -> tuple[list[Path], list[Path]]:
    """Fitting and held-apart logs: every fourth log is held apart unless given."""
    paths = [Path(p) for p in paths]
    if holdout is not None:
        held = [Path(p) for p in holdout]
        return [p for p in paths if p not in held], held
    if len(paths) < 2:
        return paths, []
    held = paths[len(paths) - 1 :: -4][: max(1, len(paths) // 4)]
    return [p for p in paths if p not in held], sorted(held)


def fit_model(
    paths: Sequence[Path],
    robot_path: Path,
    friction_path: Path,
    holdout: Sequence[Path] | None = None,
    robust: bool = False,
    window_s: float = 0.25,
    regularization: float = 3.0,
    jobs: int = 1,
    regressor_step: int = 5,
    use_presliding: bool = True,
    unloaded: Sequence[Path] = (),
) -> FitModelReport:
    """Identify payload, rotor inertia and link corrections from logs.

    Parameters
    ----------
    paths : sequence of Path
        Logs (collision-free, or labelled: label windows are left out).
    robot_path, friction_path : Path
        Nominal robot model and friction file.
    holdout : sequence of Path, optional
        Logs to hold apart for validation; default every fourth log.
    robust : bool
        Huber loss.
    window_s : float
        Integration window of the momentum form, seconds.
    regularization : float
        Strength of the pull toward the nominal model.
    jobs : int
        Worker processes for reading logs and building equations.
    regressor_step : int
        Evaluate the regressor on every ``regressor_step``-th sample (see
        :func:`arcollide.robot.identify.window_equations`).
    unloaded : sequence of Path
        Logs of the same arm without its payload (collision-free, or
        labelled): they share every link and rotor parameter, so the
        payload is the difference and its mass becomes identifiable.
    use_presliding : bool
        Estimate presliding distances from the fitting logs and use the
        ``presliding`` friction setting in the equations and the residual
        figures (default); else the friction of the measured velocity.
    """
    nominal = load_robot(robot_path)
    friction = load_friction(friction_path)
    friction.torque(nominal.joint_names, np.zeros((1, nominal.n)))  # names must match: fail early
    fit_paths, held_paths = split_holdout(paths, holdout)
    if not fit_paths:
        raise IdentificationError("fit-model: every log is held apart; nothing left to fit on")
    fit_logs = load_logs(fit_paths, nominal, jobs)
    held_logs = load_logs(held_paths, nominal, jobs) if held_paths else []
    unloaded_paths = [as_path(p) for p in unloaded]
    overlap = sorted(set(unloaded_paths) & (set(fit_paths) | set(held_paths)))
    if overlap:
        raise IdentificationError(f"{overlap[0]}: given both as a log with the payload and as --unloaded")
    unloaded_logs = load_logs(unloaded_paths, nominal, jobs) if unloaded_paths else []
    presliding = estimate_log_presliding(nominal, friction, fit_logs) if use_presliding else None
    distance = presliding.distance if presliding is not None else None
    jobs_args = [(nominal, friction, it, window_s, regressor_step, distance, False) for it in fit_logs]
    jobs_args += [(nominal, friction, it, window_s, regressor_step, distance, True) for it in unloaded_logs]
    cluster = active_cluster()
    if cluster is None:
        parts = parallel_map(_equations, jobs_args, jobs=jobs, progress="building equations")
    else:
        parts = _equations_on_cluster(cluster, nominal, friction, fit_logs + unloaded_logs,
                                      [False] * len(fit_logs) + [True] * len(unloaded_logs), window_s,
                                      regressor_step, distance)
    data = WindowData.concatenate(parts)
    result = identify(nominal, data, robust=robust, regularization=regularization)
    unidentified = _unidentified_key_parameters(result, nominal)
    if len(unidentified) == nominal.n + 1:
        names = ", ".join(str(p) for p in fit_paths)
        raise IdentificationError(
            f"{names}: too little motion to identify anything: " + "; ".join(unidentified)
        )
    residual = {
        "gain_per_s": RESIDUAL_GAIN,
        "friction": "presliding" if presliding is not None else "velocity",
        "presliding": presliding.summary() if presliding is not None else None,
        "counted": ("every collision-free sample after the observer's start-up" if presliding is not None
                    else f"collision-free samples where the joint moves (|dq| >= {MOVING_RAD_S} rad/s)"),
        "fit": {"nominal": _stats(nominal, friction, fit_logs, distance),
                "identified": _stats(result.model, friction, fit_logs, distance)},
        "holdout": {
            "nominal": _stats(nominal, friction, held_logs, distance),
            "identified": _stats(result.model, friction, held_logs, distance),
        },
    }
    if unloaded_logs:
        bare = nominal.with_links(result.links).with_rotor_inertia(result.rotor_inertia)
        residual["unloaded"] = {"nominal": _stats(nominal, friction, unloaded_logs, distance),
                                "identified": _stats(bare, friction, unloaded_logs, distance)}
    return FitModelReport(result, nominal, fit_paths, held_paths, residual, unidentified, unloaded_paths)


def write_fitted_model(report: FitModelReport, out: Path, friction_path: Path) -> Path:
    """Write the identified model next to its provenance, in the nominal's format."""
    res, nominal = report.result, report.nominal
    provenance = {
        "tool": f"arcollide {__version__} fit-model",
        "nominal": {"path": str(nominal.source), "sha256": sha256_file(nominal.source)},
        "friction": {"path": str(friction_path), "sha256": sha256_file(friction_path)},
        "inputs": [{"path": str(p), "sha256": sha256_file(p)} for p in report.fit_paths],
        "holdout": [{"path": str(p), "sha256": sha256_file(p)} for p in report.holdout_paths],
        "unloaded": [{"path": str(p), "sha256": sha256_file(p)} for p in report.unloaded_paths],
        "payload_mass_kg": float(res.payload.mass),
        "identified_parameters": int(res.identified().sum()),
    }
    return write_model(nominal, res.links, res.rotor_inertia, res.payload, out, provenance)

