"""Friction identification from sweep logs, end to end (paper section 4).

:func:`fit_friction` takes sweep logs (several joints in one log, one log per
joint, or several logs of one joint -- all pooled per joint), finds the
constant-velocity plateaus of each swept joint, pairs positive and negative
passes per speed level, measures friction by the symmetric difference, fits
every model and chooses one per joint, and compares the half-sum with the
model's gravity when a gravity function is given. The result holds everything
the CLI, the JSON summary and the figures need.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arcollide._fileio import file_record, provenance
from arcollide._serialize import json_ready
from arcollide._parallel import parallel_map
from arcollide.errors import FrictionError
from arcollide.friction.fit import CRITERIA, ModelFit, fit_candidates, min_points
from arcollide.friction.io import FrictionSet, JointFriction
from arcollide.friction.models import MODELS, get_model
from arcollide.friction.segment import (
    Plateau,
    SegmentOptions,
    SegmentReport,
    find_plateaus,
    read_segments_csv,
)
from arcollide.friction.symmetric import SpeedLevel, normalize_positions, pair_levels
from arcollide.logs.jointlog import JointLog

# gravity(joint_names, q) -> g: q and g of shape (m, n), columns named by
# joint_names; N m for rad.
GravityFn = Callable[[Sequence[str], np.ndarray], np.ndarray]
# (log file name or None for every log, joint) -> [(start, end)] seconds.
Segments = Mapping[tuple[str | None, str], Sequence[tuple[float, float]]]


@dataclass
class GravityCheck:
    """Half-sum of paired passes against the model's gravity torque.

    Attributes
    ----------
    q : ndarray, shape (m,)
        Swept joint position of each bin, rad (all speed levels).
    speed : ndarray, shape (m,)
        Speed level of each bin, rad/s.
    measured : ndarray, shape (m,)
        Half-sum ``(tau+ + tau-)/2``, N m.
    model : ndarray, shape (m,)
        Model gravity ``g(q)`` of the joint at the bin configuration, N m.
    rms, max_abs, mean_offset : float
        RMS and largest difference measured - model, and its mean, N m. A
        consistent offset or a scaled profile hints at an unmodelled payload.
    q_curve, model_curve : ndarray, shape (k,)
        The model's ``g`` on a dense grid over the covered positions [rad,
        N m], the other joints at the configuration of the largest speed
        level (for drawing a smooth curve).
    """

    q: np.ndarray
    speed: np.ndarray
    measured: np.ndarray
    model: np.ndarray
    rms: float
    max_abs: float
    mean_offset: float
    q_curve: np.ndarray
    model_curve: np.ndarray


@dataclass
class SweepTrace:
    """Position of the swept joint over time in one log (paper Fig. 3)."""

    source: str
    t: np.ndarray
    q: np.ndarray
    spans: list[tuple[float, float, int]]  # (start, end, direction) of used plateaus


@dataclass
class JointAnalysis:
    """Everything identified for one joint.

    Attributes
    ----------
    joint : str
        Joint name.
    plateaus : list of Plateau
        Usable plateaus over all logs.
    levels : list of SpeedLevel
        Speed levels with symmetric-difference friction, sorted by speed.
    fits : dict
        ``model name -> ModelFit`` for every candidate that could be fitted.
    chosen : str
        Model used for the friction file.
    criterion : str
        ``"bic"``, ``"aic"`` or ``"user"`` (``--model``).
    traces : list of SweepTrace
        Position over time per log, for Fig. 3.
    gravity : GravityCheck or None
        Half-sum against the model (when a gravity function was given).
    """

    joint: str
    plateaus: list[Plateau]
    levels: list[SpeedLevel]
    fits: dict[str, ModelFit]
    chosen: str
    criterion: str
    traces: list[SweepTrace]
    gravity: GravityCheck | None = None

    @property
    def fit(self) -> ModelFit:
        """The chosen model's fit."""
        return self.fits[self.chosen]

    @property
    def speeds(self) -> np.ndarray:
        """Speed of each level, rad/s."""
        return np.array([lv.speed for lv in self.levels])

    @property
    def measured(self) -> np.ndarray:
        """Symmetric-difference friction of each level, N m."""
        return np.array([lv.friction for lv in self.levels])

    @property
    def spread(self) -> np.ndarray:
        """Spread (standard deviation over positions) of each level, N m."""
        return np.array([lv.spread for lv in self.levels])

    @property
    def n_plateaus(self) -> int:
        """Plateaus that entered a speed level."""
        return int(sum(lv.n_plateaus for lv in self.levels))

    def points(self) -> list[dict[str, float]]:
        """``[{v, measured, spread, fitted, raw}]`` per speed level (rad/s, N m).

        ``measured`` is the friction that was fitted; ``raw`` the plain mean
        symmetric difference before position normalization (equal to
        ``measured`` for levels that cover the reference range).
        """
        fitted = self.fit.torque(self.speeds)
        return [
            {"v": float(lv.speed), "measured": float(lv.friction),
             "spread": float(lv.spread), "fitted": float(y), "raw": float(lv.raw_friction)}
            for lv, y in zip(self.levels, fitted)
        ]

    def friction(self) -> JointFriction:
        """The chosen model as a :class:`JointFriction` for the friction file."""
        fit = self.fit
        return JointFriction(
            joint=self.joint, model=self.chosen, params=dict(fit.params),
            rms=fit.rms, r2=fit.r2, n_plateaus=self.n_plateaus,
            v_min=float(self.speeds.min()), v_max=float(self.speeds.max()),
            uncertainty=dict(fit.uncertainty), n_levels=len(self.levels),
            criterion=self.criterion,
            candidates={n: f.summary() for n, f in self.fits.items() if n != self.chosen},
            gravity_check={} if self.gravity is None else {
                "rms": self.gravity.rms, "max_abs": self.gravity.max_abs,
                "mean_offset": self.gravity.mean_offset,
            },
        )

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary of this joint (``--json``)."""
        fit = self.fit
        out: dict[str, Any] = {
            "model": self.chosen,
            "criterion": self.criterion,
            "params": dict(fit.params),
            "uncertainty": {k: (v if np.isfinite(v) else None) for k, v in fit.uncertainty.items()},
            "rms": fit.rms,
            "r2": fit.r2,
            "n_plateaus": self.n_plateaus,
            "n_levels": len(self.levels),
            "v_min": float(self.speeds.min()),
            "v_max": float(self.speeds.max()),
            "points": self.points(),
            "candidates": {n: f.summary() for n, f in self.fits.items()},
            "gravity": None,
        }
        if self.gravity is not None:
            g = self.gravity
            out["gravity"] = {"rms": g.rms, "max_abs": g.max_abs, "mean_offset": g.mean_offset}
        return out


@dataclass
class FrictionAnalysis:
    """Result of :func:`fit_friction`: per-joint analyses and the friction set."""

    joints: dict[str, JointAnalysis]
    friction_set: FrictionSet

    def summary(self) -> dict[str, Any]:
        """JSON-ready ``{"joints": {name: {...}}}`` (NaN and inf become None)."""
        return json_ready({"joints": {n: a.summary() for n, a in self.joints.items()}})


@dataclass(frozen=True)
class FitSettings:
    """Settings of :func:`fit_friction` that apply to every joint."""

    model: str | None = None
    robust: bool = False
    criterion: str = "bic"
    segment: SegmentOptions = field(default_factory=SegmentOptions)
    speed_gap: float = 0.15
    bin_width: float = 0.01
    min_overlap: float = 0.02
    normalize_positions: bool = True


def _friction(levels: Sequence[SpeedLevel]) -> np.ndarray:
    return np.array([lv.friction for lv in levels])


def _names(logs: Sequence[JointLog]) -> str:
    names = [lg.name for lg in logs]
    return names[0] if len(names) == 1 else f"{names[0]} (+{len(names) - 1} more logs)"


def _analyse_joint(
    joint: str,
    logs: Sequence[JointLog],
    settings: FitSettings,
    segments: Segments | None,
    gravity: GravityFn | None,
) -> JointAnalysis:
    where = _names([lg for lg in logs if joint in lg.joint_names] or logs)
    reports: list[SegmentReport] = []
    traces: list[SweepTrace] = []
    for i, log in enumerate(logs):
        if joint not in log.joint_names:
            continue
        manual = None
        if segments is not None:
            manual = list(segments.get((log.name, joint), [])) + list(segments.get((None, joint), []))
            manual = manual or None
        rep = find_plateaus(log, joint, i, settings.segment, manual)
        reports.append(rep)
        if rep.plateaus:
            j = log.joint_names.index(joint)
            traces.append(SweepTrace(
                log.name, log.t, log.q[:, j],
                [(p.t_start, p.t_end, p.direction) for p in rep.plateaus],
            ))
    if not reports:
        have = sorted({n for lg in logs for n in lg.joint_names})
        raise FrictionError(f"{where}: joint {joint} is in none of the logs (they have {have})")
    if not any(r.moves for r in reports):
        rng = max(r.position_range for r in reports)
        raise FrictionError(
            f"{where}: joint {joint} does not move (position range {rng:.4g} rad, "
            f"needs at least {settings.segment.min_range:g} rad)"
        )
    directions = set().union(*(r.candidate_directions for r in reports))
    if not directions:
        raise FrictionError(f"{where}: joint {joint} moves but has no constant-velocity plateau")
    if len(directions) == 1:
        word = "+" if 1 in directions else "-"
        raise FrictionError(
            f"{where}: joint {joint} never reverses (every constant-velocity pass is in the "
            f"{word} direction); a sweep needs passes both ways"
        )
    plateaus = [p for r in reports for p in r.plateaus]
    if not plateaus:
        n = sum(r.n_too_short for r in reports)
        longest = max(r.longest_short for r in reports)
        raise FrictionError(
            f"{where}: plateaus too short: all {n} constant-velocity passes of {joint} last less "
            f"than {settings.segment.min_duration:g} s after dropping transients "
            f"(longest {longest:.3g} s)"
        )
    if {p.direction for p in plateaus} != {1, -1}:
        word = "+" if plateaus[0].direction > 0 else "-"
        raise FrictionError(
            f"{where}: plateaus too short: only {word} passes of {joint} last at least "
            f"{settings.segment.min_duration:g} s after dropping transients"
        )
    pairing = pair_levels(
        plateaus, speed_gap=settings.speed_gap, bin_width=settings.bin_width,
        min_overlap=settings.min_overlap,
    )
    levels = pairing.levels
    if not levels:
        if pairing.no_overlap:
            speed, pos, neg = pairing.no_overlap[0]
            raise FrictionError(
                f"{where}: positive and negative passes of {joint} do not overlap in position "
                f"(at {speed:.3g} rad/s: + covers {pos[0]:.3f}..{pos[1]:.3f} rad, "
                f"- covers {neg[0]:.3f}..{neg[1]:.3f} rad)"
            )
        raise FrictionError(
            f"{where}: no speed of {joint} has passes in both directions "
            f"(speeds with one direction only: {', '.join(f'{s:.3g}' for s in pairing.unpaired_levels)} rad/s)"
        )
    n_found = len(levels)
    n_plat = sum(lv.n_plateaus for lv in levels)
    if settings.model is not None:
        need = min_points(settings.model)
        who = f"model {settings.model!r}"
    else:
        need = min(min_points(m) for m in MODELS)
        who = f"the simplest model ({min(MODELS, key=min_points)!r})"
    if n_found < need:
        raise FrictionError(
            f"{where}: too few plateaus for {joint}: found {n_found} speed levels with passes "
            f"both ways ({n_plat} plateaus), {who} needs at least {need} speed levels "
            f"({2 * need} plateaus, one each way per speed)"
        )
    v = np.array([lv.speed for lv in levels])
    try:
        fits, chosen = fit_candidates(v, _friction(levels), robust=settings.robust,
                                      criterion=settings.criterion)
        if settings.normalize_positions:
            pick = settings.model or chosen
            viscous = fits[pick].params[get_model(pick).viscous]
            if normalize_positions(levels, viscous):
                fits, chosen = fit_candidates(v, _friction(levels), robust=settings.robust,
                                              criterion=settings.criterion)
    except FrictionError as exc:
        raise FrictionError(f"{where}: joint {joint}: {exc}") from None
    criterion = settings.criterion
    if settings.model is not None:
        chosen, criterion = settings.model, "user"
    analysis = JointAnalysis(joint, plateaus, levels, fits, chosen, criterion, traces)
    if gravity is not None:
        analysis.gravity = gravity_check(analysis, gravity)
    return analysis


def gravity_check(analysis: JointAnalysis, gravity: GravityFn) -> GravityCheck:
    """Compare the half-sum of every speed level with the model's ``g(q)``.

    Parameters
    ----------
    analysis : JointAnalysis
        A joint with speed levels.
    gravity : callable
        ``gravity(joint_names, q)`` with ``q`` of shape (m, n) in rad (columns
        named by ``joint_names``) returning the gravity torque (m, n) in N m.

    Returns
    -------
    GravityCheck
    """
    names = analysis.plateaus[0].joint_names
    j = names.index(analysis.joint)
    cfg = np.concatenate([lv.config for lv in analysis.levels])
    measured = np.concatenate([lv.half_sum for lv in analysis.levels])
    speed = np.concatenate([np.full(lv.q.size, lv.speed) for lv in analysis.levels])
    model = np.asarray(gravity(names, cfg))[:, j]
    diff = measured - model
    widest = max(analysis.levels, key=lambda lv: lv.q.size)
    q_curve = np.linspace(cfg[:, j].min(), cfg[:, j].max(), 200)
    cfg_curve = np.tile(widest.config[0], (q_curve.size, 1))
    cfg_curve[:, j] = q_curve
    model_curve = np.asarray(gravity(names, cfg_curve))[:, j]
    return GravityCheck(
        q=cfg[:, j], speed=speed, measured=measured, model=model,
        rms=float(np.sqrt(np.mean(diff**2))), max_abs=float(np.max(np.abs(diff))),
        mean_offset=float(np.mean(diff)), q_curve=q_curve, model_curve=model_curve,
    )


class RobotGravity:
    """Gravity function of a robot model, picklable for worker processes.

    ``RobotGravity(robot)(joint_names, q)`` is ``gravity_torque`` of the
    model with columns matched by joint name; robot joints that are not in
    ``joint_names`` are held at zero, columns that are not robot joints are NaN.
    """

    def __init__(self, robot):
        self.robot = robot

    def __call__(self, joint_names: Sequence[str], q: np.ndarray) -> np.ndarray:
        from arcollide.robot.dynamics import gravity_torque

        names = list(self.robot.joint_names)
        index = {n: i for i, n in enumerate(names)}
        full = np.zeros((q.shape[0], len(names)))
        for c, n in enumerate(joint_names):
            if n in index:
                full[:, index[n]] = q[:, c]
        g = np.asarray(gravity_torque(self.robot, full))
        out = np.full(q.shape, np.nan)
        for c, n in enumerate(joint_names):
            if n in index:
                out[:, c] = g[:, index[n]]
        return out


def robot_gravity(robot) -> GravityFn:
    """Gravity function of a robot model for :func:`fit_friction` (see :class:`RobotGravity`)."""
    return RobotGravity(robot)


def _swept_joints(logs: Sequence[JointLog], options: SegmentOptions) -> tuple[list[str], list[str]]:
    """Joints with usable constant-velocity passes in some log, in first-seen order.

    Also returns the joints that move with constant-velocity passes that are
    all unusable (too short, one direction): they name the problem when no
    joint is usable.
    """
    usable: list[str] = []
    unusable: list[str] = []
    for i, log in enumerate(logs):
        for name in log.joint_names:
            if name in usable:
                continue
            rep = find_plateaus(log, name, i, options)
            if rep.moves and rep.plateaus:
                usable.append(name)
                if name in unusable:
                    unusable.remove(name)
            elif rep.moves and rep.n_candidates and name not in unusable:
                unusable.append(name)
    return usable, unusable


def _provenance(logs: Sequence[JointLog], extra: Mapping[str, Any] | None) -> dict[str, Any]:
    inputs = [file_record(log.source) if log.source is not None and Path(log.source).is_file()
              else {"path": str(log.source) if log.source else log.name} for log in logs]
    return provenance("arcollide fit-friction", inputs=inputs, **(extra or {}))


def _analyse_job(args):
    return _analyse_joint(*args)


def fit_friction(
    logs: Sequence[JointLog] | JointLog,
    joints: Sequence[str] | None = None,
    model: str | None = None,
    robust: bool = False,
    criterion: str = "bic",
    segments: Segments | None = None,
    gravity: GravityFn | None = None,
    settings: FitSettings | None = None,
    provenance: Mapping[str, Any] | None = None,
    jobs: int = 1,
) -> FrictionAnalysis:
    """Identify joint friction from sweep logs.

    Parameters
    ----------
    logs : JointLog or sequence of JointLog
        Sweep recordings; every log is searched for every joint, and a joint's
        passes in several logs are pooled.
    joints : sequence of str, optional
        Joints to identify. Default: every joint that has constant-velocity
        passes in some log.
    model : str, optional
        Use this model for every joint instead of choosing by ``criterion``
        (the other models are still fitted and reported).
    robust : bool
        Huber loss instead of least squares.
    criterion : {"bic", "aic"}
        Information criterion for the model choice.
    segments : mapping, optional
        Manual plateau spans, ``(log name or None, joint) -> [(start, end)]``
        in s; they replace detection for that joint (and log).
    gravity : callable, optional
        ``gravity(joint_names, q) -> g`` (see :func:`gravity_check`);
        :func:`robot_gravity` makes one from a robot model.
    settings : FitSettings, optional
        Detection and pairing settings; ``model``, ``robust`` and ``criterion``
        arguments override its fields.
    provenance : mapping, optional
        Extra provenance (for example ``robot = {path, sha256}``).
    jobs : int
        Worker processes over joints (1: in this process).

    Returns
    -------
    FrictionAnalysis

    Raises
    ------
    FrictionError
        One line naming the log and joint: never reverses, too few plateaus,
        plateaus too short, passes that do not overlap, joint does not move,
        unknown model or criterion.
    """
    if isinstance(logs, JointLog):
        logs = [logs]
    logs = list(logs)
    if not logs:
        raise FrictionError("fit-friction: no logs given")
    base = settings or FitSettings()
    if model is not None:
        get_model(model)
    if criterion not in CRITERIA:
        raise FrictionError(f"unknown information criterion {criterion!r} (use one of {CRITERIA})")
    st = FitSettings(
        model=model if model is not None else base.model,
        robust=robust or base.robust,
        criterion=criterion,
        segment=base.segment, speed_gap=base.speed_gap, bin_width=base.bin_width,
        min_overlap=base.min_overlap, normalize_positions=base.normalize_positions,
    )
    if joints is None:
        selected, unusable = _swept_joints(logs, st.segment)
        if segments:
            selected += [j for (_, j) in segments if j not in selected]
        if not selected:
            if unusable:
                # Raises the specific reason (never reverses, too short, ...).
                _analyse_joint(unusable[0], logs, st, segments, gravity)
            raise FrictionError(
                f"{_names(logs)}: no joint moves back and forth at constant velocity"
            )
    else:
        selected = list(dict.fromkeys(joints))
    # Each joint gets the logs it appears in and moves in (or has manual
    # spans in), so worker processes are not sent every log.
    def relevant(j: str) -> list[JointLog]:
        keep = []
        for log in logs:
            if j not in log.joint_names:
                continue
            k = log.joint_names.index(j)
            manual = segments is not None and (
                (log.name, j) in segments or (None, j) in segments
            )
            if manual or np.ptp(log.q[:, k]) >= st.segment.min_range:
                keep.append(log)
        return keep or logs

    tasks = [(j, relevant(j), st, segments, gravity) for j in selected]
    if jobs == 1 or len(tasks) == 1:
        results = [_analyse_joint(*task) for task in tasks]
    else:
        results = parallel_map(_analyse_job, tasks, jobs=jobs, progress="fit-friction")
    analyses = {a.joint: a for a in results}
    fs = FrictionSet(
        joints={n: a.friction() for n, a in analyses.items()},
        provenance=_provenance(logs, provenance),
    )
    return FrictionAnalysis(joints=analyses, friction_set=fs)


def fit_friction_files(
    paths: Sequence[str | Path],
    robot_path: str | Path,
    joints: Sequence[str] | None = None,
    model: str | None = None,
    robust: bool = False,
    criterion: str = "bic",
    segments_path: str | Path | None = None,
    settings: FitSettings | None = None,
    jobs: int = 1,
) -> FrictionAnalysis:
    """:func:`fit_friction` on log files: read the robot and the logs, check the joints, fit.

    Parameters
    ----------
    paths : sequence of path
        Sweep log files (already expanded).
    robot_path : path
        Robot model (URDF or DH TOML): joint names and gravity for the half-sum check.
    joints, model, robust, criterion, settings, jobs
        As for :func:`fit_friction`; logs are read in ``jobs`` processes.
    segments_path : path, optional
        CSV of manual plateau spans
        (:func:`arcollide.friction.segment.read_segments_csv`).

    Raises
    ------
    FrictionError
        A requested joint, or a swept joint, that the robot does not have (one
        line naming the robot file), and everything :func:`fit_friction` raises.
    """
    from arcollide.logs import read_log
    from arcollide.robot import load_robot

    robot = load_robot(robot_path)
    if joints is not None:
        unknown = [j for j in joints if j not in robot.joint_names]
        if unknown:
            raise FrictionError(f"--joints: {unknown} are not joints of {robot_path} (it has {list(robot.joint_names)})")
    if len(paths) > 1 and jobs != 1:
        logs = parallel_map(_read_one, [(p, robot_path) for p in paths], jobs=jobs, progress="reading logs")
    else:
        logs = [read_log(p, robot=robot) for p in paths]
    segments = read_segments_csv(segments_path) if segments_path else None
    result = fit_friction(
        logs, joints=joints, model=model, robust=robust, criterion=criterion, segments=segments,
        gravity=robot_gravity(robot), settings=settings,
        provenance={"robot": file_record(robot_path)}, jobs=jobs,
    )
    if joints is None:
        outside = [j for j in result.joints if j not in robot.joint_names]
        if outside:
            raise FrictionError(f"{paths[0]}: swept joints {outside} are not joints of {robot_path}")
    return result


def _read_one(args):
    from arcollide.logs import read_log
    from arcollide.robot import load_robot

    path, robot_path = args
    return read_log(path, robot=load_robot(robot_path))
