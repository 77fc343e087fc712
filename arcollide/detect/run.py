"""Detect and evaluate over log files: what ``arcollide detect`` and ``evaluate`` call.

Each log is read, run through :func:`arcollide.detect.pipeline.detect_log`
and (for evaluation) scored against its labels sidecar. With ``jobs > 1``
logs run in worker processes (or on a dask cluster, see
:func:`arcollide._parallel.using_scheduler`); every worker reloads the model,
friction and detector files (cheap) instead of pickling them. A log that
cannot be read or served fails alone: its outcome carries the one-line
error and the other logs go on.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arcollide._parallel import active_cluster, parallel_map, resolve_jobs, runs_elsewhere
from arcollide._storage import as_path
from arcollide.detect.config import DetectorConfig, load_detector
from arcollide.detect.metrics import (
    LogMetrics,
    evaluate_log,
    label_table,
    total_metrics,
)
from arcollide.detect.pipeline import detect_log
from arcollide.detect.saturation import collision_events
from arcollide.errors import ArcollideError, DetectError, LogError


@dataclass
class LogOutcome:
    """Result of one log file.

    Attributes
    ----------
    path : Path
    events : list of dict
        Events in the one event format (drive saturation events included).
    duration_s : float
        Log duration in s.
    metrics : LogMetrics or None
        Evaluation figures (None when not evaluated or unlabeled).
    labeled : bool
        Whether the log has a labels sidecar.
    error : str or None
        Why the log failed (one line naming it); None when it was run.
    exception : ArcollideError or None
        The error itself (what :func:`run_files` raises without ``keep_going``).
    """

    path: Path
    events: list[dict]
    duration_s: float
    metrics: LogMetrics | None = None
    labeled: bool = False
    error: str | None = None
    exception: ArcollideError | None = field(default=None, repr=False, compare=False)


def _load_inputs(robot_path, friction_path, detector_path):
    from arcollide.friction import load_friction
    from arcollide.robot import load_robot

    return load_robot(robot_path), load_friction(friction_path), load_detector(detector_path)


def run_one(path: Path, model, friction, config: DetectorConfig, evaluate: bool = False,
            tolerance: float = 0.1, time_base: str | None = None, workers: int = 1) -> LogOutcome:
    """Detect (and optionally evaluate) one log file.

    ``time_base`` (None: the detector's ``[observer] time_base``) and ``workers`` are those of
    :func:`arcollide.detect.pipeline.prepare_log`; events are timed on that time base.

    Raises
    ------
    ArcollideError
        Unreadable log, joints that do not match, a config the log cannot
        serve, labels outside the log.
    """
    from arcollide.logs import read_labels, read_log

    path = as_path(path)
    log = read_log(path, robot=model)
    labels = read_labels(path) if evaluate else None
    table = None
    if labels is not None:
        table = label_table(labels)
        table.check_within(float(log.t[0]), float(log.t[-1]), str(path))
    # nothing here reads g(q) or C^T dq after the observer input: let them go (pipeline.for_one_detector)
    result = detect_log(log, model, friction, config, time_base, workers=workers, keep_model_torques=False)
    outcome = LogOutcome(path=path, events=result.events, duration_s=log.duration, labeled=labels is not None)
    if table is not None:
        # saturation events are neither detections nor false alarms
        found = collision_events(result.events)
        t = result.terms.t
        outcome.metrics = evaluate_log([e["t"] for e in found], table, float(t[0]), float(t[-1]), tolerance,
                                       events=found, suppressed=result.signals.suppressed,
                                       saturated=result.signals.saturated)
    return outcome


def run_one_or_error(path, model, friction, config: DetectorConfig, evaluate: bool = False,
                     tolerance: float = 0.1, time_base: str | None = None, workers: int = 1) -> LogOutcome:
    """:func:`run_one`, with a user error (unreadable log, ...) as the outcome's ``error`` instead."""
    try:
        return run_one(path, model, friction, config, evaluate, tolerance, time_base, workers)
    except ArcollideError as exc:
        return LogOutcome(path=as_path(path), events=[], duration_s=0.0, error=str(exc), exception=exc)
    except OSError as exc:  # storage behind a URL: no such object, no access, connection lost
        error = LogError(f"{path}: cannot read ({exc.strerror or exc})")
        return LogOutcome(path=as_path(path), events=[], duration_s=0.0, error=str(error), exception=error)


def _worker(args) -> LogOutcome:
    path, robot_path, friction_path, detector_path, evaluate, tolerance, time_base, workers = args
    model, friction, config = _load_inputs(robot_path, friction_path, detector_path)
    return run_one_or_error(path, model, friction, config, evaluate, tolerance, time_base, workers)


def run_files(
    paths: Sequence[Path],
    robot_path: str | Path,
    friction_path: str | Path,
    detector_path: str | Path,
    evaluate: bool = False,
    tolerance: float = 0.1,
    jobs: int = 1,
    time_base: str | None = None,
    keep_going: bool = False,
) -> list[LogOutcome]:
    """Run detection (and evaluation) on every log, in input order.

    Model, friction and detector files are loaded (and validated) once up
    front so a bad file fails before any log is read. ``time_base``:
    ``stamps``, ``nominal`` or ``auto`` (see
    :func:`arcollide.detect.pipeline.prepare_log`); None: the detector's
    ``[observer] time_base``, the one it was tuned on. With ``keep_going`` a
    log that fails comes back with its ``error`` set and the others are
    run; without, the first failure is raised once every log has run.
    With fewer logs than ``jobs`` (on one machine), each log's model terms
    are shared between the spare processes (:mod:`arcollide._rowsplit`):
    one long log uses every job, with the same result.
    """
    from arcollide.logs.timebase import TIME_BASES

    if time_base is not None and time_base not in TIME_BASES:
        raise DetectError(f"unknown time base '{time_base}' (choose {', '.join(TIME_BASES)})")
    model, friction, config = _load_inputs(robot_path, friction_path, detector_path)
    missing = [j for j in model.joint_names if j not in friction.joints]
    if missing:
        raise DetectError(
            f"{friction_path}: friction file is for joints {list(friction.joints)}, "
            f"the robot {robot_path} has {list(model.joint_names)} (no friction for {missing})"
        )
    config.check_joints(model.joint_names, f"the logs (joints of robot {robot_path})")
    paths = [as_path(p) for p in paths]
    # a cluster's workers have their own cores to fill; here, spare jobs go to a log's model terms
    workers = 1 if active_cluster() is not None else max(1, resolve_jobs(jobs) // max(1, len(paths)))
    if not runs_elsewhere(jobs) or len(paths) <= 1:
        outcomes = [run_one_or_error(p, model, friction, config, evaluate, tolerance, time_base, workers)
                    for p in paths]
    else:
        args = [(p, robot_path, friction_path, detector_path, evaluate, tolerance, time_base, workers)
                for p in paths]
        outcomes = parallel_map(_worker, args, jobs=jobs, progress="detect")
    failed = next((o for o in outcomes if o.exception is not None), None)
    if failed is not None and not keep_going:
        raise failed.exception
    return outcomes


@dataclass
class Evaluation:
    """Totals, per-log figures and CI gate results of an evaluation."""

    outcomes: list[LogOutcome]
    totals: LogMetrics
    gates: list[dict[str, Any]] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """Whether every CI gate passed."""
        return all(g["passed"] for g in self.gates)

    def as_dict(self) -> dict[str, Any]:
        """JSON document of ``evaluate --json``."""
        logs = []
        for o in self.outcomes:
            if o.metrics is None:
                continue
            entry = {"path": str(o.path), "events": len(collision_events(o.events))}
            entry.update(o.metrics.as_dict(with_labels=True))
            logs.append(entry)
        return {
            "totals": self.totals.as_dict(with_labels=False),
            "logs": logs,
            "unlabeled": [str(o.path) for o in self.outcomes if o.metrics is None and o.error is None],
            "failed": [{"path": str(o.path), "error": o.error} for o in self.outcomes if o.error is not None],
            "gates": self.gates,
            "passed": self.passed,
        }


def evaluate_outcomes(
    outcomes: Sequence[LogOutcome],
    min_recall: float | None = None,
    max_false_alarms_per_hour: float | None = None,
) -> Evaluation:
    """Totals over labeled logs and the CI gates.

    Raises
    ------
    DetectError
        No input log has a labels sidecar.
    """
    labeled = [o for o in outcomes if o.metrics is not None]
    if not labeled:
        outcomes = [o for o in outcomes if o.error is None] or outcomes
        names = ", ".join(str(o.path) for o in outcomes[:3])
        raise DetectError(f"no labeled log among the inputs ({names}{', ...' if len(outcomes) > 3 else ''}): "
                          "evaluate needs <log stem>.labels.csv sidecars")
    totals = total_metrics([o.metrics for o in labeled])
    gates = []
    if min_recall is not None:
        recall = totals.recall
        gates.append({
            "name": "min_recall", "limit": min_recall, "value": recall,
            "passed": recall is not None and recall >= min_recall,
        })
    if max_false_alarms_per_hour is not None:
        rate = totals.false_alarms_per_hour
        # no free motion at all: only zero false alarms can pass
        value = rate if rate is not None else (0.0 if totals.false_alarms == 0 else None)
        gates.append({
            "name": "max_false_alarms_per_hour", "limit": max_false_alarms_per_hour, "value": value,
            "passed": value is not None and value <= max_false_alarms_per_hour,
        })
    return Evaluation(list(outcomes), totals, gates)


def format_event_table(events: list[dict]) -> str:
    """Events as an aligned text table (for people; JSON is for machines)."""
    lines = [f"  {'t [s]':>10}  {'signal':<9} {'peak':>10}  {'link':>4}  joints"]
    for e in events:
        link = "-" if e["link"] is None else str(e["link"])
        lines.append(f"  {e['t']:10.3f}  {e['signal']:<9} {e['peak']:10.3g}  {link:>4}  {', '.join(e['joints'])}")
    return "\n".join(lines)
