"""``fit-model``: a less wrong robot model from the robot's own collision-free logs.

Reads logs, leaves out labelled collision windows, builds the momentum-form
equations of :mod:`arcollide.identify.fit` per log, solves them on the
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

from arcollide._fileio import file_record, provenance
from arcollide._parallel import active_cluster, grouped_map, parallel_map
from arcollide._storage import as_path
from arcollide.detect.filters import presliding_state
from arcollide.friction.standstill import presliding_travel
from arcollide.detect.presliding import PreslidingEstimate, estimate_presliding
from arcollide.errors import DetectError, IdentificationError
from arcollide.friction import FrictionSet, load_friction
from arcollide.identify.fit import (
    MIN_DURATION_S,
    IdentificationResult,
    KeyParameter,
    WindowData,
    free_segments,
    identify,
    window_equations,
)
from arcollide.logs import JointLog, Reading, read_labels, read_log, validate_labels
from arcollide.robot import RobotModel, load_robot
from arcollide.robot.write import write_model

RESIDUAL_GAIN = 25.0
"""Observer gain K_O (1/s) of the before/after residual comparison."""
MOVING_RAD_S = 0.01
"""Speed above which a joint counts as moving, rad/s (velocity friction only)."""
SETTLE_S = 1.0
"""Start of every log left out of the residual figures and the presliding estimate (observer start-up), s."""
LABEL_MARGIN_S = 0.5
"""Time left out before and after every label window, s: by the equations (in this process and in the
cluster's window batches alike), the residual figures and the presliding estimate."""
STANDARD_ERROR_METHOD = (
    "least squares, errors shared by neighbouring windows allowed: for a combination c of the parameters, "
    "sqrt(c^T G^-1 Omega G^-1 c) "
    "with G = A^T A of the equations A (weighted by each joint's noise floor, restricted to the combinations any "
    "motion determines) and Omega from the residuals, allowing errors shared by windows up to 1 s apart; a bias "
    "that every window shares (friction that is off) is not in it")


@dataclass
class LoadedLog:
    """A log with its label windows (K, 2) in s, or ``None`` when unlabeled."""

    log: JointLog
    windows: np.ndarray | None


def load_logs(paths: Sequence[Path], robot: RobotModel, jobs: int = 1,
              reading: Reading | None = None) -> list[LoadedLog]:
    """Read logs in the model's joint order, with their label windows, on ``reading`` (time base and
    velocity, :class:`~arcollide.logs.Reading`; default the logs' own)."""
    return parallel_map(_load_one, [(as_path(p), robot, reading) for p in paths], jobs=jobs,
                        progress="reading logs")


def _load_one(args) -> LoadedLog:
    path, robot, reading = args
    log = read_log(path, robot=robot, reading=reading)
    labels = read_labels(path)
    if labels is None:
        return LoadedLog(log, None)
    validate_labels(labels, log)
    return LoadedLog(log, np.column_stack((labels.start, labels.end)) if len(labels) else None)


def residual_with_mask(
    model: RobotModel, friction: FrictionSet, item: LoadedLog, gain: float = RESIDUAL_GAIN,
    presliding: np.ndarray | None = None, settle_s: float = SETTLE_S, margin_s: float = LABEL_MARGIN_S,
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
    data = window_equations(model, log, tau_f, item.windows, window_s=window_s, margin_s=LABEL_MARGIN_S,
                            regressor_step=regressor_step)
    return data.without_payload() if unloaded else data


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
                                margin_s=LABEL_MARGIN_S, regressor_step=regressor_step)
        out.append(data.without_payload() if unloaded else data)
    return out


def _equations_on_cluster(cluster, model, friction, items: Sequence[LoadedLog], unloaded: Sequence[bool],
                          window_s: float, regressor_step: int, presliding) -> list[WindowData]:
    """Per log, what :func:`_equations` gives, built per batch of segments on the cluster."""
    batches_per_log = min(MAX_BATCHES_PER_LOG, -(-2 * cluster.workers // max(1, len(items))))
    work = []
    for item, bare in zip(items, unloaded):
        segments = free_segments(item.log, item.windows, LABEL_MARGIN_S)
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
                                        window_s=window_s, margin_s=LABEL_MARGIN_S, regressor_step=regressor_step))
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


def _names(items: Sequence[LoadedLog] | Sequence[Path]) -> str:
    """The logs, for messages: their paths, comma-separated."""
    paths = [str(it.log.source or "<in-memory log>") if isinstance(it, LoadedLog) else str(it) for it in items]
    return ", ".join(paths)


def collision_free_time(items: Sequence[LoadedLog], margin_s: float = LABEL_MARGIN_S) -> float:
    """Time outside label windows (widened by ``margin_s``) over all logs, seconds."""
    total = 0.0
    for it in items:
        t = it.log.t
        for seg in free_segments(it.log, it.windows, margin_s):
            total += float(t[seg.stop - 1] - t[seg.start])
    return total


def check_log_time(items: Sequence[LoadedLog], names: str, window_s: float,
                   min_duration_s: float = MIN_DURATION_S, settle_s: float = SETTLE_S,
                   margin_s: float = LABEL_MARGIN_S) -> None:
    """Raise IdentificationError naming the logs when they are too short for fit-model.

    fit-model needs ``min_duration_s`` of collision-free motion in all (cut
    into windows of ``window_s``; ``margin_s`` left out around every label
    window). The message also says that the presliding estimate leaves out
    the first ``settle_s`` of every log (the observer's start-up); that it
    has a sample left is checked by :func:`estimate_log_presliding`.

    Parameters
    ----------
    items : sequence of LoadedLog
    names : str
        The logs' names for the message.
    window_s : float
        Integration window, s.
    min_duration_s, settle_s, margin_s : float
        Seconds, as above.
    """
    free = collision_free_time(items, margin_s)
    logged = float(sum(it.log.t[-1] - it.log.t[0] for it in items if it.log.n_samples))
    needs = (f"fit-model needs at least {min_duration_s:g} s of collision-free moving time in all (cut into "
             f"{window_s:g} s windows; {margin_s:g} s around every label window left out), in logs longer "
             f"than {settle_s:g} s (the first {settle_s:g} s of each, the observer's start-up, is left out "
             "of the presliding estimate)")
    if free < min_duration_s:
        raise IdentificationError(f"{names}: too short: {free:.1f} s of collision-free time in {logged:.1f} s of "
                                  f"log; {needs}")


def estimate_log_presliding(model: RobotModel, friction: FrictionSet, items: Sequence[LoadedLog],
                            settle_s: float = SETTLE_S, margin_s: float = LABEL_MARGIN_S) -> PreslidingEstimate:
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
    except DetectError:
        raise IdentificationError(
            f"{_names(items)}: no collision-free sample for the presliding estimate: it leaves out the first "
            f"{settle_s:g} s of every log (the observer's start-up) and {margin_s:g} s around every label "
            f"window; give logs with collision-free motion after their first {settle_s:g} s") from None


_HINTS = {
    "payload.m": "move joints 2 and 3 through large angles so the payload's weight changes its lever",
    "rotor": "accelerate and decelerate {joint} briskly (its rotor inertia shows only in acceleration)",
    "payload.m grouped": "logs of the arm without its payload (--unloaded) separate it",
    "grouped": "no motion separates the terms: with the others from CAD, it follows from the group",
}


def _key_parameter_note(kp: KeyParameter) -> str:
    """The "not identified" line of a key parameter, with what would help."""
    if kp.status == "not excited":
        if kp.label == "payload.m":
            hint = _HINTS["payload.m"]
        else:
            joint = kp.label.rsplit(".", 1)[0]
            hint = _HINTS["rotor"].format(joint=joint)
        return f"{kp.describe()} ({hint})"
    if kp.status == "grouped":
        return f"{kp.describe()} ({_HINTS['payload.m grouped' if kp.label == 'payload.m' else 'grouped']})"
    return kp.describe()


def _reported(result: IdentificationResult, model: RobotModel) -> list[KeyParameter]:
    """The payload mass and the reflected rotor inertias, payload first."""
    keys = {kp.label: kp for kp in result.key_parameters}
    return [keys["payload.m"]] + [keys[f"{j.name}.rotor"] for j in model.joints]


def _unidentified_key_parameters(result: IdentificationResult, model: RobotModel) -> list[str]:
    """One line per payload mass or rotor inertia that these logs do not determine on its own."""
    return [_key_parameter_note(kp) for kp in _reported(result, model) if not kp.identified]


def _determined(kp: KeyParameter) -> dict[str, Any] | None:
    """What the logs determine about a key parameter: the parameter itself or its group (JSON)."""
    if kp.status == "no effect":
        return None
    if kp.group is None:
        return {"combination": kp.label, "terms": {kp.label: 1.0}, "value": kp.value, "nominal": kp.nominal,
                "std": _finite(kp.standard_error), "unit": kp.unit}
    return {"combination": kp.group_text, "terms": kp.group_terms(), "value": kp.group_value,
            "nominal": kp.group_nominal, "std": _finite(kp.group_standard_error), "unit": kp.unit}


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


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
    warnings: list[str] = field(default_factory=list)
    reading: Reading = field(default_factory=Reading)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (the ``--json`` output)."""
        res, nominal = self.result, self.nominal
        ok = res.identified()
        mass = res.key_parameter("payload.m")
        labels = res.labels
        first_moments = [labels.index(f"payload.{p}") for p in ("mx", "my", "mz")]
        second_moments = [labels.index(f"payload.{p}") for p in ("Ixx", "Ixy", "Ixz", "Iyy", "Iyz", "Izz")]
        rotor = {j.name: res.key_parameter(f"{j.name}.rotor") for j in nominal.joints}
        link = {j.name: res.key_parameter(f"{j.link_name or j.name}.m") for j in nominal.joints}
        return {
            "robot": str(nominal.source) if nominal.source else nominal.name,
            "joints": list(nominal.joint_names),
            "payload": {
                "mass": res.payload.mass,
                "mass_std": float(mass.standard_error) if mass.identified else None,
                "mass_status": mass.status,
                "mass_determined": _determined(mass),
                "com": res.payload.com.tolist(),
                "com_identified": bool(mass.identified and all(ok[k] for k in first_moments)),
                "inertia": res.payload.inertia_vector().tolist(),
                "inertia_identified": bool(mass.identified and all(ok[k] for k in first_moments + second_moments)),
            },
            "rotor_inertia": {
                j.name: {
                    "value": float(res.rotor_inertia[i]),
                    "nominal": float(nominal.rotor_inertia[i]),
                    "reflected": float(res.rotor_inertia[i] * nominal.gear_ratio[i] ** 2),
                    "reflected_nominal": float(nominal.reflected_inertia[i]),
                    "reflected_std": float(rotor[j.name].standard_error) if rotor[j.name].identified else None,
                    "status": rotor[j.name].status,
                    "determined": _determined(rotor[j.name]),
                }
                for i, j in enumerate(nominal.joints)
            },
            "link_mass": {
                (j.link_name or j.name): {
                    "value": float(res.links[i].mass),
                    "nominal": float(nominal.masses[i]),
                    "status": link[j.name].status,
                    "determined": _determined(link[j.name]),
                }
                for i, j in enumerate(nominal.joints)
            },
            "identified_parameters": int(ok.sum()),
            "parameters": len(ok),
            "base_parameters": res.structure.rank if res.structure is not None else None,
            "standard_error": STANDARD_ERROR_METHOD,
            "unidentified_key_parameters": self.unidentified,
            "warnings": list(self.warnings),
            "condition_number": res.condition,
            "equations": res.rows,
            "moving_time_s": res.duration_s,
            "time_base": self.reading.time_base,
            "velocity": self.reading.velocity,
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


def format_key_parameters(report: FitModelReport) -> list[str]:
    """Text lines: payload mass and reflected rotor inertias as identified (+/- standard error) or
    only in a group (the group is in the "not identified" lines), and the parameter count."""
    res, nominal = report.result, report.nominal
    mass = res.key_parameter("payload.m")
    if mass.identified:
        lines = [f"payload {mass.value:.3f} +/- {mass.standard_error:.2g} kg"]
    else:
        lines = [f"payload {mass.value:.3f} kg: not identified on its own (below)"]
    lines.append("reflected rotor inertia [kg m^2]: identified +/- standard error (nominal)")
    for joint in nominal.joints:
        kp = res.key_parameter(f"{joint.name}.rotor")
        if kp.identified:
            lines.append(f"  {joint.name:>12}: {kp.value:.4g} +/- {kp.standard_error:.2g} ({kp.nominal:.4g})")
        else:
            lines.append(f"  {joint.name:>12}: {kp.value:.4g} ({kp.nominal:.4g}), not identified on its own (below)")
    summary_rank = res.structure.rank if res.structure is not None else 0
    lines.append(f"{summary_rank} combinations of the {len(res.theta)} parameters are determined by joint torques "
                 f"(base parameters), {int(res.identified().sum())} parameters on their own; standard errors "
                 "allow for errors shared by neighbouring windows, not for a bias all windows share")
    return lines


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
    reading: Reading = Reading("auto", "auto"),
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
        :func:`arcollide.identify.fit.window_equations`).
    unloaded : sequence of Path
        Logs of the same arm without its payload (collision-free, or
        labelled): they share every link and rotor parameter, so the
        payload is the difference and its mass becomes identifiable.
    use_presliding : bool
        Estimate presliding distances from the fitting logs and use the
        ``presliding`` friction setting in the equations and the residual
        figures (default); else the friction of the measured velocity.
    reading : Reading
        The time base the equations integrate on and the velocity they take
        (:class:`~arcollide.logs.Reading`). The default, as the command's
        and ``tune``'s, ``Reading("auto", "auto")``, puts uniform samples
        with late stamps on the nominal period and takes the encoder's
        difference where the drive's velocity is the noisier; ``Reading()``
        takes the logs' own stamps and velocity.
    """
    nominal = load_robot(robot_path)
    friction = load_friction(friction_path)
    friction.torque(nominal.joint_names, np.zeros((1, nominal.n)))  # names must match: fail early
    fit_paths, held_paths = split_holdout(paths, holdout)
    if not fit_paths:
        raise IdentificationError("fit-model: every log is held apart; nothing left to fit on")
    fit_logs = load_logs(fit_paths, nominal, jobs, reading)
    held_logs = load_logs(held_paths, nominal, jobs, reading) if held_paths else []
    unloaded_paths = [as_path(p) for p in unloaded]
    overlap = sorted(set(unloaded_paths) & (set(fit_paths) | set(held_paths)))
    if overlap:
        raise IdentificationError(f"{overlap[0]}: given both as a log with the payload and as --unloaded")
    unloaded_logs = load_logs(unloaded_paths, nominal, jobs, reading) if unloaded_paths else []
    names = _names([*fit_paths, *unloaded_paths])
    check_log_time([*fit_logs, *unloaded_logs], names, window_s)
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
    result = identify(nominal, data, robust=robust, regularization=regularization, source=names)
    unidentified = _unidentified_key_parameters(result, nominal)
    if all(kp.status == "not excited" for kp in _reported(result, nominal)):
        raise IdentificationError(
            f"{names}: too little motion to identify anything: " + "; ".join(unidentified)
        )
    warnings = presliding.warnings() if presliding is not None else []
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
    return FitModelReport(result, nominal, fit_paths, held_paths, residual, unidentified, unloaded_paths, warnings,
                          reading)


def write_fitted_model(report: FitModelReport, out: Path, friction_path: Path) -> Path:
    """Write the identified model next to its provenance, in the nominal's format."""
    res, nominal = report.result, report.nominal
    record = provenance(
        "arcollide fit-model",
        nominal=file_record(nominal.source),
        friction=file_record(friction_path),
        inputs=[file_record(p) for p in report.fit_paths],
        holdout=[file_record(p) for p in report.holdout_paths],
        unloaded=[file_record(p) for p in report.unloaded_paths],
        payload_mass_kg=float(res.payload.mass),
        identified_parameters=int(res.identified().sum()),
        base_parameters=int(res.structure.rank) if res.structure is not None else 0,
        # Where a parameter is determined only in a group, the file holds the fit's split of the group: any
        # split gives the same joint torques.
        key_parameters={kp.label: kp.as_dict() for kp in res.key_parameters},
        standard_error=STANDARD_ERROR_METHOD,
    )
    return write_model(nominal, res.links, res.rotor_inertia, res.payload, out, record)

