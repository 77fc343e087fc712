"""Tuning end to end: logs -> search -> exact figures -> detector TOML and summary.

:func:`tune_logs` works on in-memory :class:`~arcollide.tune.data.TuneLog`
objects (the library entry point); :func:`tune_files` reads log files
(what ``arcollide tune`` calls) and with ``jobs > 1`` runs the per-log work
in worker processes (:class:`~arcollide._parallel.ResidentGroups`): each
training log is read, planned, injected and given its model terms by the
worker that keeps it for the whole run (the virtual collision plan, the
presliding estimate, every search pass and the exact rounds), so the arrays
are never pickled, and made once unless a worker runs short of memory. The
search scores every drawn candidate on every training log, or races them
(``race``, :mod:`arcollide.tune.race`).

The selected detector is the best-ranked candidate of the whole search. The
ablation repeats the selection within the ``torque`` and ``residual``
families and within ``rate`` without a gate (and, for comparison, gated
``rate`` and ``rate+residual``); each is scored with the same exact
evaluation on the same held-out logs (``--holdout``) and by leave-one-log-out.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from arcollide import __version__
from arcollide._fileio import file_record, provenance, sha256_file
from arcollide._parallel import ResidentGroups, active_cluster, grouped_map, parallel_map, runs_elsewhere
from arcollide._serialize import toml_ready
from arcollide._storage import as_path
from arcollide.detect.config import PRESLIDING_MODES, DetectorConfig, SaturationSettings, write_detector
from arcollide.detect.isolation import ISOLATION_LEVEL
from arcollide.detect.metrics import LogMetrics
from arcollide.detect.pipeline import saturation_for
from arcollide.detect.presliding import (
    MAX_SAMPLES,
    PreslidingEstimate,
    budgeted,
    estimate_presliding,
    search_presliding,
    sum_squares,
)
from arcollide.errors import DetectError, TuneError
from arcollide.logs.readwrite import Reading
from arcollide.tune.blocks import MAX_BLOCKS_PER_LOG, candidate_blocks, merge_statistics, select_statistics
from arcollide.tune.data import TORQUE_BIN_NAMES, TuneLog, make_tune_log, read_tune_log, torque_bin
from arcollide.tune.isolation import calibrated_level, isolation_figures, relabel_links
from arcollide.tune.perjoint import compose_per_joint, filter_variants, per_joint_seeds
from arcollide.tune import race as racing
from arcollide.tune.race import kept_indices, race_plan, spread_over_workers
from arcollide.tune.detector import candidate_config, needs_target
from arcollide.tune.scoring import CandidateScore, exact_metrics, score_candidates, totals
from arcollide.tune.statistics import LogStatistics, isolation_noise, log_statistics
from arcollide.tune.thresholds import loo_thresholds
from arcollide.tune.space import SearchSpace, enumerate_candidates
from arcollide.tune.summary import gain_text
from arcollide.tune.virtual import (
    GATES_NOT_SEARCHED,
    InjectedLog,
    LogSurvey,
    PlannedLogs,
    injected_tune_log,
    load_tune_log,
    parse_count,
    place_log,
    plan_training,
    read_for_plan,
    settle_margin_s,
    survey_log,
    without_virtual_gates,
)

ABLATION_FAMILIES = ("torque", "residual", "rate-ungated", "rate-gated", "rate+residual")
RATE_FILTER_CHOICES = (("first_order", False, "one K and T, first order"),
                       ("first_order", True, "K, T per joint, first order"),
                       ("second_order", False, "one K and T, second order"),
                       ("second_order", True, "K, T per joint, second order"))
"""(rate estimate, gain and filter per joint, label) of the rate filter ablation: within the selected family,
the best candidate of each choice."""
MAX_FA_FIX_STEPS = 60
FA_FIX_EXTRA = 1e-3
"""A threshold raised to clear a training false alarm goes this fraction past the factor that just
clears it (:func:`arcollide.tune.scoring.quiet_alarm_factor`): rounding and the event rules (refractory
merging, a run crossing a window's edge) then cannot leave the alarm in place."""
NO_QUIET_TIME = ("no collision-free time to set thresholds on: every training log is covered by its "
                 "label windows (plus the tolerance); add collision-free logs")
NO_COLLISION = ("the training logs hold no collision (no label window, no virtual collision): the thresholds come "
                "from quiet time alone and nothing ranked the candidates by what they detect; tune_files injects "
                "virtual collisions into collision-free logs (arcollide.tune.virtual)")
"""Warning of an in-memory tuning without any collision (``tune_files`` never gets there: it injects virtual
collisions when no log labels one)."""
PRESLIDING_SETTLE_S = 1.0
"""Start of each log left out of the presliding estimate (observer start-up), s."""


@dataclass
class TuneOptions:
    """Settings of a tuning run that are not searched.

    Attributes
    ----------
    tolerance : float
        An event matches a label when ``start <= t <= end + tolerance``, s.
    refractory_s : float
        Crossings closer than this merge into one event, s.
    settle_s : float
        Start-up time of each log without alarms (observer at rest, arm
        settling), s; written to the detector.
    max_candidates : int or None
        Budget of candidates (families share it equally).
    seed : int
        Seed of the candidate sampling.
    jobs : int
        Worker processes over logs (0: one per core).
    progress : bool
        Progress bars on stderr.
    prune : bool
        Switch off each joint's criterion that no training collision reaches
        (threshold ``inf``): it can only raise false alarms. False watches
        every joint.
    saturation : SaturationSettings
        The drive saturation condition, written to the detector; its samples
        set no threshold (nor the presliding distance).
    candidate_blocks : int or None
        Blocks each log's candidates are cut into on a dask cluster (each a
        task beside the log's model terms); None: enough for two tasks per
        worker. Results do not depend on it.
    virtual : int or None
        Virtual collisions to inject into the collision-free time of the
        training logs, in all (:mod:`arcollide.tune.virtual`); logs without
        a labels sidecar then count as collision-free. None: only when no
        training log labels a collision, then the default number.
    virtual_velocity_error : bool
        Search velocity-error gates on virtual collisions too (they overstate
        those gates' recall: for measuring that).
    time_base : str
        Times the observer steps on in every log (``stamps``, ``nominal`` or
        ``auto``, :func:`arcollide.logs.timebase.on_time_base`); written to
        the detector, which ``detect`` and ``evaluate`` then run on by default.
    velocity : str
        The velocity the observer takes in every log, on that time base
        (``log``, ``positions`` or ``auto``, :func:`arcollide.logs.velocity.on_velocity`);
        written to the detector.
    race : bool
        Race the drawn candidates (:mod:`arcollide.tune.race`: every one on a
        third of the training logs, the best of them on all); False scores
        every drawn candidate on every training log.
    """

    tolerance: float = 0.1
    refractory_s: float = 0.2
    settle_s: float = 0.5
    max_candidates: int | None = 1000
    seed: int = 0
    jobs: int = 1
    progress: bool = True
    prune: bool = True
    saturation: SaturationSettings = field(default_factory=SaturationSettings)
    candidate_blocks: int | None = None
    virtual: int | None = None
    virtual_velocity_error: bool = False
    time_base: str = "auto"
    velocity: str = "auto"
    race: bool = False

    @property
    def reading(self) -> Reading:
        """How every log is taken: time base and velocity."""
        return Reading(self.time_base, self.velocity)


@dataclass
class TuneResult:
    """Outcome of a tuning run.

    Attributes
    ----------
    config : DetectorConfig
        The selected detector, with ``provenance`` and ``training`` filled in.
    summary : dict
        The ``--json`` summary (also the source of ``config.training``).
    scores : list of CandidateScore
        Every scored candidate, best first.
    """

    config: DetectorConfig
    summary: dict
    scores: list = field(default_factory=list)


# -- per-log work, in this process or in a worker ----------------------------


@contextlib.contextmanager
def _one_pass(tlog: TuneLog):
    """A log kept loaded for later passes, its terms' cache dropped once this pass is over.

    The cache (friction per standstill setting, observer inputs, inverse
    dynamics, target acceleration) serves every candidate of one pass and
    grows to 3x the log's own terms: 0.29 GB beside 0.09 GB for 10 minutes
    of log. Kept for every resident log of an 8-hour tuning set it would
    be 14 GB; rebuilt in the next pass it costs 0-2 s per 10 minutes of
    log against the pass's 10-15 s over 1000 candidates.
    """
    try:
        yield tlog
    finally:
        tlog.terms.clear_cache()


def _load_models(robot_path, friction_path):
    from arcollide.friction import load_friction
    from arcollide.robot import load_robot

    return load_robot(robot_path), load_friction(friction_path)


def _load_tune_log(args) -> TuneLog:
    path, robot_path, friction_path, reading = args
    model, friction = _load_models(robot_path, friction_path)
    return load_tune_log(path, model, friction, reading)


def _block_worker(tlog: TuneLog, args) -> LogStatistics:
    block, tolerance, settle_s, after_s, saturation = args
    return log_statistics(tlog, block, tolerance, settle_s, after_s, saturation)


def _check_worker(args) -> dict:
    """:func:`_checked` of a log read on the run's reading, as the tuning reads it (on a worker)."""
    from arcollide.logs import read_log
    from arcollide.robot import load_robot

    path, robot_path, reading = args
    return _checked(read_log(path, robot=load_robot(robot_path), reading=reading), path)


def _checked(log, path) -> dict:
    """A labelled log's labels checked against it; whether it has a target, and the file hashes."""
    from arcollide.detect.metrics import label_table
    from arcollide.logs import read_labels
    from arcollide.tune.data import check_labels

    check_labels(label_table(read_labels(path), source=str(path)), log.t, str(path))
    return {"has_target": log.dq_ref is not None, "entry": _log_entry(path)}


def _exact_worker(args) -> list[LogMetrics]:
    path, robot_path, friction_path, reading, configs, tolerance = args
    model, friction = _load_models(robot_path, friction_path)
    tlog = load_tune_log(path, model, friction, reading)
    return [exact_metrics(tlog, c, tolerance) for c in configs]


class _ResidentLog:
    """A training log as a worker of the run's pool keeps it: the file as read, until its TuneLog
    (read, injected with the planned contacts, model terms made) is what every later pass uses."""

    def __init__(self, path, robot_path, friction_path, reading: Reading) -> None:
        self.path, self.reading = path, reading
        self.model, self.friction = _load_models(robot_path, friction_path)
        self._read = None  # (JointLog, motion phase codes)
        self._tune: TuneLog | None = None

    def log(self):
        """The log as read on the run's reading, and its motion phases
        (:func:`~arcollide.tune.virtual.read_for_plan`)."""
        if self._read is None:
            self._read = read_for_plan(self.path, self.model, self.reading)
        return self._read

    def tune_log(self, source) -> TuneLog:
        """The TuneLog of ``source`` (this log's path, or its :class:`~arcollide.tune.virtual.InjectedLog`)."""
        if self._tune is None:
            if isinstance(source, InjectedLog):
                self._tune = injected_tune_log(source, self.log()[0], self.model, self.friction)
            else:
                from arcollide.logs import read_labels

                self._tune = make_tune_log(self.log()[0], read_labels(self.path), self.model, self.friction,
                                           as_path(self.path))
            self._read = None  # the passes need the TuneLog only
        return self._tune


def _resident_log(args) -> _ResidentLog:
    return _ResidentLog(*args)


def _check_work(slot: _ResidentLog, _) -> dict:
    return _checked(slot.log()[0], slot.path)


def _survey_work(slot: _ResidentLog, args) -> LogSurvey:
    log, codes = slot.log()
    return survey_log(log, slot.path, codes, *args)


def _place_work(slot: _ResidentLog, task) -> list:
    log, codes = slot.log()
    return place_log(log, slot.path, slot.model, *task, codes)


def _stats_work(slot: _ResidentLog, args) -> LogStatistics:
    source, candidates, tolerance, settle_s, after_s, saturation = args
    with _one_pass(slot.tune_log(source)) as tlog:
        return log_statistics(tlog, candidates, tolerance, settle_s, after_s, saturation)


def _exact_work(slot: _ResidentLog, args) -> list[LogMetrics]:
    source, configs, tolerance = args
    with _one_pass(slot.tune_log(source)) as tlog:
        return [exact_metrics(tlog, c, tolerance) for c in configs]


class ResidentTraining(PlannedLogs):
    """The training logs of a run with worker processes, as :func:`~arcollide.tune.virtual.plan_training`
    reads them: each read by the worker that keeps it, surveyed and its contacts placed there."""

    def __init__(self, pool: ResidentGroups, paths: Sequence[Path]) -> None:
        super().__init__(paths, None)
        self.pool = pool

    def surveys(self, tolerance: float, refractory_s: float) -> list[LogSurvey]:
        got = self.pool.map(_survey_work, {i: (tolerance, refractory_s) for i in range(len(self.paths))})
        return [got[i] for i in range(len(self.paths))]

    def placements(self, tasks: Sequence[tuple]) -> list[list]:
        got = self.pool.map(_place_work, dict(enumerate(tasks)))
        return [got[i] for i in range(len(tasks))]


class _LogSet:
    """Training or held-out logs: in memory, files kept loaded by worker processes, or files reloaded
    where the work runs (a cluster, or logs evaluated once).

    ``pool`` (a :class:`~arcollide._parallel.ResidentGroups` of the log files) keeps each log's model
    terms in the worker that loaded it for the whole run: the search's passes and the exact rounds
    come back to every training log several times, and loading one (reading, the model terms, the
    virtual collisions) costs about a second. ``groups`` are the logs' indices in the pool.
    """

    def __init__(self, logs: Sequence[TuneLog] | None = None, paths: Sequence[Path] | None = None,
                 robot_path=None, friction_path=None, jobs: int = 1, blocks: int | None = None,
                 reading: Reading | None = None, pool: ResidentGroups | None = None,
                 groups: Sequence[int] | None = None):
        self.logs = list(logs) if logs is not None else None
        self.paths = list(paths) if paths is not None else [l.path for l in self.logs]
        self.robot_path, self.friction_path, self.jobs = robot_path, friction_path, jobs
        self.blocks, self.reading = blocks, reading
        self.pool = pool
        self.groups = list(groups) if groups is not None else list(range(len(self.paths)))

    def __len__(self) -> int:
        return len(self.paths)

    def statistics(self, candidates, tolerance, settle_s, after_s, saturation, progress,
                   label: str = "tune: logs") -> list[LogStatistics]:
        """:func:`~arcollide.tune.statistics.log_statistics` of every log over ``candidates``."""
        bar = label if progress else None
        if self.logs is not None:
            def one(tlog: TuneLog) -> LogStatistics:
                with _one_pass(tlog):
                    return log_statistics(tlog, candidates, tolerance, settle_s, after_s, saturation)

            return parallel_map(one, self.logs, jobs=1, progress=bar, local=True)
        if self.pool is not None:
            work = (list(candidates), tolerance, settle_s, after_s, saturation)
            got = self.pool.map(_stats_work, {g: (src, *work) for g, src in zip(self.groups, self.paths)},
                                progress=bar)
            return [got[g] for g in self.groups]
        cluster = active_cluster()
        if cluster is None:
            raise ValueError("training logs in files need the run's worker pool or a cluster")
        # on a cluster: per (log, candidate block), beside the log's model terms; only statistics travel
        n_blocks = self.blocks or min(MAX_BLOCKS_PER_LOG, -(-2 * cluster.workers // max(1, len(self.paths))))
        ranges = candidate_blocks(candidates, n_blocks)
        work = [(list(candidates[a:b]), tolerance, settle_s, after_s, saturation) for a, b in ranges]
        shared = [(p, self.robot_path, self.friction_path, self.reading) for p in self.paths]
        per_log = grouped_map(_load_tune_log, shared, _block_worker, [work] * len(shared),
                              progress=f"{label} x candidate block" if progress else None, shared_in_task=True)
        return [merge_statistics([(a, st) for (a, _), st in zip(ranges, parts)]) for parts in per_log]

    def release(self) -> None:
        """Let the pool's workers forget the logs (in memory: nothing to do)."""
        if self.pool is not None:
            self.pool.clear()

    def load(self, i: int) -> TuneLog:
        """Log ``i`` with its model terms (read from its file when not in memory)."""
        if self.logs is not None:
            return self.logs[i]
        model, friction = _load_models(self.robot_path, self.friction_path)
        return load_tune_log(self.paths[i], model, friction, self.reading)

    def subset(self, indices: Sequence[int]) -> "_LogSet":
        """The logs at ``indices``, same loading rules (and the same pool)."""
        if self.logs is not None:
            return _LogSet([self.logs[i] for i in indices])
        return _LogSet(paths=[self.paths[i] for i in indices], robot_path=self.robot_path,
                       friction_path=self.friction_path, jobs=self.jobs, blocks=self.blocks,
                       reading=self.reading, pool=self.pool, groups=[self.groups[i] for i in indices])

    def exact(self, configs_per_log: Sequence[Sequence[DetectorConfig]], tolerance, progress) -> list[list[LogMetrics]]:
        if self.logs is not None:
            out = []
            for tlog, cfgs in zip(self.logs, configs_per_log):
                with _one_pass(tlog):
                    out.append([exact_metrics(tlog, c, tolerance) for c in cfgs])
            return out
        if self.pool is not None:
            got = self.pool.map(_exact_work, {g: (src, list(c), tolerance)
                                              for g, src, c in zip(self.groups, self.paths, configs_per_log)},
                                progress="tune: evaluate" if progress else None)
            return [got[g] for g in self.groups]
        args = [(p, self.robot_path, self.friction_path, self.reading, list(c), tolerance)
                for p, c in zip(self.paths, configs_per_log)]
        return parallel_map(_exact_worker, args, jobs=self.jobs, progress="tune: evaluate" if progress else None)


# -- figures ------------------------------------------------------------------


def _figures(m: LogMetrics) -> dict[str, Any]:
    d = m.as_dict(with_labels=False)
    rows = m.labels
    by_bin: dict[str, dict] = {}
    for name in TORQUE_BIN_NAMES + ("unknown",):
        sel = [r for r in rows if (torque_bin(r.get("peak_tau_ext")) or "unknown") == name]
        if sel or name != "unknown":
            hit = sum(1 for r in sel if r["detected"])
            by_bin[name] = {"collisions": len(sel), "detected": hit, "recall": hit / len(sel) if sel else None}
    phases: dict[str, dict] = {}
    for r in rows:
        ph = str(r.get("phase") or "unknown")
        e = phases.setdefault(ph, {"collisions": 0, "detected": 0})
        e["collisions"] += 1
        e["detected"] += int(bool(r["detected"]))
    for e in phases.values():
        e["recall"] = e["detected"] / e["collisions"]
    caught = [r["peak_tau_ext"] for r in rows if r["detected"] and r.get("peak_tau_ext") is not None]
    missed = [r["peak_tau_ext"] for r in rows if not r["detected"] and r.get("peak_tau_ext") is not None]
    impacts = [r["delay_ms"] for r in rows if r["detected"] and r.get("kind") == "impact"
               and (r.get("peak_tau_ext") or 0.0) >= 20.0]
    d["recall_by_peak_tau_ext"] = by_bin
    d["recall_by_phase"] = phases
    d["smallest_caught_tau_ext"] = min(caught) if caught else None
    d["largest_missed_tau_ext"] = max(missed) if missed else None
    d["hard_impact_delay_ms"] = ({"n": len(impacts), "median": float(np.median(impacts)),
                                  "p95": float(np.percentile(impacts, 95))} if impacts else None)
    d["isolation"] = isolation_figures(rows)
    return d


def _difference(train: dict, other: dict | None) -> dict | None:
    if other is None:
        return None
    out = {}
    for key in ("recall", "false_alarms_per_hour"):
        a, b = train.get(key), other.get(key)
        out[key] = None if a is None or b is None else b - a
    for key in ("median", "p95"):
        a, b = train["delay_ms"].get(key), other["delay_ms"].get(key)
        out[f"delay_ms_{key}"] = None if a is None or b is None else b - a
    return out


def _thresholds_doc(cfg: DetectorConfig) -> dict:
    """Thresholds per criterion and joint for the summary; None (JSON null) = joint switched off."""
    def value(v):
        return float(v) if np.isfinite(v) else None

    return {k: {j: value(x) for j, x in v.items()} if isinstance(v, dict) else value(v)
            for k, v in cfg.thresholds.items()}


QUIET_TIME_ADVISED_S = 1800.0
"""Quiet (collision-free, outside label windows) training time below which tune warns, s.

Thresholds meant to hold for 30 min without a false alarm need quiet time of
that order: on the benchmark arm, 26 min of training missed the peaks of an
elbow creeping to rest after a stop, which 72 min held."""


def quiet_time_warnings(quiet_s: float) -> list[str]:
    """Warnings about the amount of quiet time the thresholds are set on (quiet_s in s)."""
    if quiet_s >= QUIET_TIME_ADVISED_S:
        return []
    return [f"the thresholds are set on {quiet_s / 60:.1f} min of quiet time; rare collision-free peaks "
            f"(creep after stops, stick-slip) need longer recordings to show, so expect false alarms on new "
            f"logs: record at least {QUIET_TIME_ADVISED_S / 60:.0f} min, better an hour"]


def _saturation_doc(stats: Sequence[LogStatistics], settings: SaturationSettings) -> dict:
    """Drive saturation on the training logs: settings, totals and the logs that have it.

    ``saturated_s`` and ``episodes`` are None when nothing was checked (the
    condition is off or the model has no effort limits).
    """
    checked = [s for s in stats if s.saturated_s is not None]
    return {
        "enabled": settings.enabled,
        "margin": settings.margin,
        "hold_s": settings.hold_s,
        "saturated_s": float(sum(s.saturated_s for s in checked)) if checked else None,
        "episodes": int(sum(s.saturation_episodes for s in checked)) if checked else None,
        "logs_with_saturation": sum(1 for s in checked if s.saturation_episodes),
        "per_log": [{"log": s.name, "saturated_s": s.saturated_s, "episodes": s.saturation_episodes}
                    for s in checked if s.saturation_episodes],
    }


def _closed_factor_doc(cfg: DetectorConfig, names: Sequence[str]) -> dict | None:
    """A soft gate's threshold factor per joint while closed; None for a hard gate or none."""
    factors = cfg.closed_factors(names)
    if np.all(np.isinf(factors)):
        return None
    return dict(zip(names, (float(f) for f in factors)))


# -- the run ------------------------------------------------------------------


def _evaluate_selected(scores: list[CandidateScore], stats: list[LogStatistics], train: _LogSet,
                       holdout: _LogSet | None, names: Sequence[str], opts: TuneOptions) -> list[dict]:
    """Exact training check (thresholds raised until no training false alarm), LOO and held-out.

    The selected detector, the best of each family and the best of the
    selected family (or, where it does not watch the rate, of the best-ranked
    family that does) with each rate filter choice (:data:`RATE_FILTER_CHOICES`);
    a candidate with several of these roles is evaluated once.
    """
    wanted: list[tuple[str, CandidateScore]] = [("selected", scores[0])]
    for fam in ABLATION_FAMILIES:
        best = next((s for s in scores if s.candidate.family == fam), None)
        if best is not None:
            wanted.append((fam, best))
    # the rate filter choices within the selected family, or the best family that watches the rate
    rated = next((s for s in scores if s.candidate.uses_rate), None)
    if rated is not None:
        fam = scores[0].candidate.family if scores[0].candidate.uses_rate else rated.candidate.family
        for estimate, per_joint, label in RATE_FILTER_CHOICES:
            best = next((s for s in scores if s.candidate.family == fam and s.candidate.rate_estimate == estimate
                         and s.candidate.per_joint_filters == per_joint), None)
            if best is not None:
                wanted.append((f"{fam}, {label}", best))
    position: dict[int, int] = {}
    picked: list[tuple[str, CandidateScore]] = []
    for role, s in wanted:
        if s.index not in position:
            position[s.index] = len(picked)
            picked.append((role, s))

    levels = [ISOLATION_LEVEL] * len(picked)

    def config_of(i: int, thresholds) -> DetectorConfig:
        # the isolation noise levels measured on the training logs' quiet time, as the thresholds
        s = picked[i][1]
        cfg = candidate_config(s.candidate, thresholds, names, opts.refractory_s, opts.settle_s, opts.saturation,
                               isolation_noise(stats, s.candidate))
        return cfg.with_changes(isolation_level=levels[i]) if cfg.isolation_noise is not None else cfg

    configs = [config_of(i, s.thresholds) for i, (_, s) in enumerate(picked)]
    factors = [1.0] * len(configs)
    # 1. training logs: exact figures; the run coupling across joints (debounce)
    #    can still let a false alarm through, so raise those thresholds (only
    #    the detectors that had one are run again)
    train_res = train.exact([configs] * len(train), opts.tolerance, opts.progress)
    for step in range(MAX_FA_FIX_STEPS):
        bad = [i for i in range(len(configs)) if sum(r[i].false_alarms for r in train_res) > 0]
        if not bad:
            break
        for i in bad:
            # straight to the factor that leaves none of the alarms seen, at least one 10 % step
            needed = max(getattr(r[i], "quiet_alarm_factor", 0.0) for r in train_res)
            factors[i] *= max(1.1, needed * (1.0 + FA_FIX_EXTRA))
            s = picked[i][1]
            thr = s.thresholds.scaled(factors[i])
            configs[i] = config_of(i, thr)
        again = train.exact([[configs[i] for i in bad]] * len(train), opts.tolerance, opts.progress)
        for r, new in zip(train_res, again):
            for i, m in zip(bad, new):
                r[i] = m
    # the isolation level: the smallest whose link sets hold the labelled link of the detected training
    # collisions as often as ISOLATION_COVERAGE asks (the held-out logs then run with it)
    for i in range(len(picked)):
        if configs[i].isolation_noise is None:
            continue
        levels[i] = calibrated_level([row for r in train_res for row in r[i].labels])
        configs[i] = configs[i].with_changes(isolation_level=levels[i])
        for r in train_res:
            relabel_links(r[i].labels, levels[i])
    # 2. leave one log out: thresholds from the others, figures on the one left
    #    out; where the log left out set none of the maxima the thresholds are
    #    the training ones and so are its figures
    loo_ok = len(train) >= 2
    loo_cfgs: list[list[DetectorConfig]] = [[] for _ in range(len(train))]
    loo_index: list[list[int]] = [[] for _ in range(len(train))]
    loo_same: dict[tuple[int, int], LogMetrics] = {}
    if loo_ok:
        for i, (_, s) in enumerate(picked):
            per = loo_thresholds(stats, s.index, s.candidate, opts.prune)
            for li, thr in enumerate(per):
                if thr is None:
                    continue
                if thr.equals(s.thresholds):
                    loo_same[(li, i)] = train_res[li][i]
                    continue
                thr = thr.scaled(factors[i])
                loo_cfgs[li].append(config_of(i, thr))
                loo_index[li].append(i)
        need = [li for li in range(len(train)) if loo_cfgs[li]]
        sub = train.subset(need)
        got = sub.exact([loo_cfgs[li] for li in need], opts.tolerance, opts.progress) if need else []
        loo_res = [[] for _ in range(len(train))]
        for li, r in zip(need, got):
            loo_res[li] = r
    if holdout:
        train.release()  # the training logs are done with: their workers' memory goes to the held-out ones
    hold_res = holdout.exact([configs] * len(holdout), opts.tolerance, opts.progress) if holdout else None
    out = []
    for i, (role, s) in enumerate(picked):
        tr = totals([r[i] for r in train_res])
        entry: dict[str, Any] = {
            "role": role,
            "family": s.candidate.family,
            "candidate": s.candidate.describe(),
            "config": configs[i],
            "threshold_factor": factors[i],
            "training": _figures(tr),
            "training_per_log": [{"log": st.name, **r[i].as_dict(with_labels=False)} for st, r in zip(stats, train_res)],
        }
        if loo_ok:
            folds = []
            for li in range(len(train)):
                if (li, i) in loo_same:
                    folds.append(loo_same[(li, i)])
                elif i in loo_index[li]:
                    folds.append(loo_res[li][loo_index[li].index(i)])
            entry["cross_validation"] = _figures(totals(folds)) if folds else None
            entry["cross_validation_folds"] = len(folds)
        else:
            entry["cross_validation"] = None
        entry["holdout"] = _figures(totals([r[i] for r in hold_res])) if hold_res else None
        entry["cv_minus_training"] = _difference(entry["training"], entry["cross_validation"])
        entry["holdout_minus_training"] = _difference(entry["training"], entry["holdout"])
        det = s.peak_ratio[s.peak_ratio > 1.0]
        entry["detection_margin_median"] = float(np.median(det)) if det.size else None
        out.append(entry)
    return [{**out[position[s.index]], "role": role} for role, s in wanted]


def _presliding_quiet(tlog: TuneLog, opts: TuneOptions) -> np.ndarray:
    """The samples of a training log the presliding estimate counts: outside label windows, past start-up,
    no drive at its limit (N,) bool."""
    t = tlog.terms.t
    mask = t >= t[0] + max(opts.settle_s, PRESLIDING_SETTLE_S)
    i0 = np.searchsorted(t, tlog.labels.start - opts.tolerance, side="left")
    i1 = np.searchsorted(t, tlog.labels.end + opts.tolerance + opts.refractory_s, side="right")
    for a, b in zip(i0, i1):
        mask[a:b] = False
    sat = saturation_for(tlog.terms, opts.saturation)
    if sat is not None:  # a drive at its limit: the unplanned motion says nothing of friction
        mask &= ~sat.suppressed
    return mask


def _presliding_count_work(slot: _ResidentLog, args) -> int:
    source, opts = args
    return int(_presliding_quiet(slot.tune_log(source), opts).sum())


def _presliding_sums_work(slot: _ResidentLog, args) -> np.ndarray:
    source, opts, remaining, distance = args
    tlog = slot.tune_log(source)
    quiet = budgeted(_presliding_quiet(tlog, opts), tlog.terms.tau_m.shape, remaining)
    return sum_squares([(tlog.terms, quiet)], distance)


def _presliding(train: _LogSet, opts: TuneOptions, names: Sequence[str]) -> PreslidingEstimate:
    """Presliding distances from the training logs' collision-free time (outside label windows)."""
    if train.pool is not None:
        return _presliding_in_pool(train, opts, names)
    any_quiet = False

    def pairs():
        nonlocal any_quiet
        # Logs are read on demand (files on a cluster): the estimate stops at its sample budget.
        for i in range(len(train)):
            tlog = train.load(i)
            mask = _presliding_quiet(tlog, opts)
            any_quiet |= bool(mask.any())
            yield tlog.terms, mask

    try:
        return estimate_presliding(pairs())
    except DetectError as exc:
        raise TuneError(NO_QUIET_TIME if not any_quiet else f"presliding distance estimate: {exc}") from None


def _presliding_in_pool(train: _LogSet, opts: TuneOptions, names: Sequence[str]) -> PreslidingEstimate:
    """:func:`_presliding` with the logs in the run's workers: the same logs, samples and search
    (:func:`~arcollide.detect.presliding.estimate_presliding`'s budget in log order), each criterion
    evaluation summed over the workers."""
    pool, sources = train.pool, dict(zip(train.groups, train.paths))
    counts = pool.map(_presliding_count_work, {g: (sources[g], opts) for g in train.groups})
    budget, used = {}, 0
    for g in train.groups:
        if used >= MAX_SAMPLES:
            break
        budget[g] = MAX_SAMPLES - used
        used += min(counts[g], budget[g])
    if used == 0:
        raise TuneError(NO_QUIET_TIME)

    def sums_of(distance: np.ndarray) -> np.ndarray:
        got = pool.map(_presliding_sums_work, {g: (sources[g], opts, r, distance) for g, r in budget.items()})
        total = np.zeros(len(names))
        for g in budget:  # in log order, as estimate_presliding adds them: the same sums to the bit
            total += got[g]
        return total

    return search_presliding(sums_of, names, used)


def _detects_none(sel: dict, scores: list[CandidateScore], virtual: dict | None) -> str:
    """Why no detector is written: the selected one finds none of the training collisions."""
    fig = sel["training"]
    shown = f"{fig['collisions']} training collisions"
    if virtual:
        shown += f" ({virtual['injected']} of them virtual)"
    best = max(scores, key=lambda s: s.recall)
    if best.detected:
        why = (f"the candidate that detects most finds {best.detected} of {best.collisions} but would alarm on "
               f"{best.loo_alarm_logs} training logs under thresholds set on the others; record more "
               "collision-free time")
    else:
        why = ("no candidate detects any: in these logs nothing tells a collision from the collision-free signal; "
               "check the labels, the robot model and the friction file")
    return (f"no detector written: the best-ranked candidate ({sel['candidate']['kind']}, gain "
            f"{gain_text(sel['candidate'])}) detects none of the {shown} at thresholds that raise no "
            f"training false alarm; {why}")


@dataclass
class _Searched:
    """The search's statistics on every training log, and the scores of the drawn candidates kept.

    ``drawn`` are the candidates scored on all logs (every drawn one, or those the first round of a race
    kept: :mod:`arcollide.tune.race`), ``helpers`` the per-joint choice's variants after them (statistics
    only), ``stats`` per log over ``drawn + helpers``; ``race`` is the summary's account of the race
    (None: one round). Times in s.
    """

    stats: list
    scores: list
    drawn: list
    helpers: list
    seeds: list
    race: dict | None
    statistics_s: float
    scoring_s: float


def _variants(space: SearchSpace, ranked: Sequence[CandidateScore], drawn: Sequence) -> tuple[list, list]:
    """The per-joint choice's seeds (from a ranking) and their gain and filter variants not among ``drawn``."""
    if not space.per_joint_rate_filters:
        return [], []
    seeds = per_joint_seeds([s.candidate for s in ranked])
    return seeds, filter_variants(seeds, space.gains, space.rate_filters_s, drawn=drawn)


def _search(train: _LogSet, candidates: list, space: SearchSpace, opts: TuneOptions, after_s: float) -> _Searched:
    """Statistics and scores of the drawn candidates, in one round or raced (:mod:`arcollide.tune.race`)."""
    settings = (opts.tolerance, opts.settle_s, after_s, opts.saturation, opts.progress)
    t0 = time.perf_counter()
    plan = race_plan(len(train), len(candidates)) if opts.race else None
    if plan is not None:
        first = train.subset(plan.first)
        first_stats = first.statistics(candidates, *settings, label="tune: first round")
        t1 = time.perf_counter()
        ranked = score_candidates(first_stats, candidates, opts.prune) if sum(s.quiet_s for s in first_stats) else []
        t2 = time.perf_counter()
        if ranked:
            return _second_round(train, candidates, space, opts, settings, plan, first_stats, ranked,
                                 t1 - t0, t2 - t1)
        # no quiet time in the first round's logs to rank on: one round on all of them
    stats = train.statistics(candidates, *settings)
    t1 = time.perf_counter()
    stats, scores, seeds, helpers, scoring_s, variants_s = _scored_with_variants(train, stats, candidates, space,
                                                                                 opts, settings)
    return _Searched(stats, scores, list(candidates), helpers, seeds, None, (t1 - t0) + variants_s, scoring_s)


def _race_warning(n_logs: int, n_candidates: int) -> list[str]:
    """Why ``--race`` searched in one round after all."""
    why = racing.why_not_raced(n_logs, n_candidates) or "the first round's logs have no quiet time to rank on"
    return [f"--race: every candidate was scored on every log ({why})"]


def _scored_with_variants(train: _LogSet, stats: list, drawn: list, space: SearchSpace, opts: TuneOptions,
                          settings: tuple) -> tuple:
    """The scores of ``drawn`` on every training log, and the per-joint choice's variants of the best of
    them computed on every log (their statistics merged after the drawn ones').

    Returns ``(stats, scores, seeds, helpers, scoring_s, variants_s)``, times in s.
    """
    if sum(s.quiet_s for s in stats) <= 0:
        raise TuneError(NO_QUIET_TIME)
    t0 = time.perf_counter()
    scores = score_candidates(stats, drawn, opts.prune)
    t1 = time.perf_counter()
    # the per-joint choice for the best drawn candidates: their other gains and filters, statistics only,
    # in a second pass over the logs (arcollide.tune.perjoint says why not for every candidate)
    seeds, helpers = _variants(space, scores, drawn)
    if helpers:
        more = train.statistics(helpers, *settings, label="tune: per-joint variants")
        stats = [merge_statistics([(0, a), (len(drawn), b)]) for a, b in zip(stats, more)]
    return stats, scores, seeds, helpers, t1 - t0, time.perf_counter() - t1


def _second_round(train: _LogSet, candidates: list, space: SearchSpace, opts: TuneOptions, settings: tuple,
                  plan, first_stats: list, ranked: list, statistics_s: float, scoring_s: float) -> _Searched:
    """The race's second round: the kept candidates on the other logs, scored on all; then the per-joint
    variants of the best of them (ranked on all logs, as the one-round search picks them) on all logs."""
    t0 = time.perf_counter()
    keep = kept_indices(ranked, candidates)
    kept = [candidates[i] for i in keep]
    rest = dict(zip(plan.rest, train.subset(plan.rest).statistics(kept, *settings, label="tune: second round")))
    first_of = dict(zip(plan.first, first_stats))
    stats = [select_statistics(first_of[i], keep, kept) if i in first_of else rest[i] for i in range(len(train))]
    t1 = time.perf_counter()
    stats, scores, seeds, helpers, second_scoring_s, variants_s = _scored_with_variants(train, stats, kept, space,
                                                                                        opts, settings)
    race = {"first_round_logs": [stats[i].name for i in plan.first], "candidates": len(candidates),
            "kept": len(kept), "kept_share": racing.KEEP_SHARE, "kept_per_group": racing.KEEP_PER_GROUP,
            "first_round_statistics_s": statistics_s, "first_round_scoring_s": scoring_s}
    return _Searched(stats, scores, kept, helpers, seeds, race, statistics_s + (t1 - t0) + variants_s,
                     scoring_s + second_scoring_s)


def _run(train: _LogSet, holdout: _LogSet | None, names: Sequence[str], has_target: bool,
         space: SearchSpace, opts: TuneOptions, inputs: dict, virtual: dict | None = None) -> TuneResult:
    t_start = time.perf_counter()
    presliding = None
    if any(ss in PRESLIDING_MODES for ss in space.standstill):
        presliding = _presliding(train, opts, names)
    candidates = enumerate_candidates(space, opts.max_candidates, opts.seed,
                                      presliding.as_table().items() if presliding is not None else ())
    t_presliding = time.perf_counter()
    dropped = 0
    if not has_target:
        kept = [c for c in candidates if not needs_target(c)]
        dropped = len(candidates) - len(kept)
        candidates = kept
        if not candidates:
            raise TuneError("every candidate of the search space needs the target velocity, and some training "
                            "log has none: use --gates none --standstill velocity,deadband --rises 0")
    after_s = max(opts.refractory_s, space.response_tail_s())
    n_searched = len(candidates)
    found = _search(train, candidates, space, opts, after_s)
    t_found = time.perf_counter()
    stats, scores, helpers, seeds = found.stats, found.scores, found.helpers, found.seeds
    candidates = found.drawn
    n_drawn = len(candidates)
    velocity, velocity_per_joint = velocity_choice(opts.velocity, [s.velocity for s in stats], names)
    quiet = sum(s.quiet_s for s in stats)
    composites = []
    if space.per_joint_rate_filters:
        # drawn candidates that differ only in gain and filter are groups too (a small space draws them all)
        composites = compose_per_joint(stats, candidates + helpers)
    candidates = candidates + helpers + composites
    t_composed = time.perf_counter()
    if composites:
        scores = sorted(scores + score_candidates(stats, candidates, opts.prune,
                                                  indices=range(n_drawn + len(helpers), len(candidates))),
                        key=lambda s: s.rank_key())
    if not scores:
        raise TuneError("no candidate has quiet (ungated, collision-free) samples to set thresholds on; "
                        "use shorter gate hold times or add collision-free logs")
    t_rescored = time.perf_counter()
    picked = _evaluate_selected(scores, stats, train, holdout, names, opts)
    t_done = time.perf_counter()
    sel = picked[0]
    if sel["training"]["collisions"] and not sel["training"]["detected"]:
        raise TuneError(_detects_none(sel, scores, virtual))
    ablation = []
    for p in picked[1:]:
        row = {k: p[k] for k in ("family", "candidate", "threshold_factor", "training", "cross_validation",
                                 "holdout", "detection_margin_median")}
        if p["role"] != p["family"]:  # a rate filter choice within the selected family
            row["name"] = p["role"]
            row["rate_estimate"] = p["candidate"]["rate_estimate"]
            row["per_joint_filters"] = any(isinstance(p["candidate"][k], list) for k in ("gain", "rate_filter_s"))
        row["thresholds"] = _thresholds_doc(p["config"])
        ablation.append(row)
    top = []
    for s in scores[:10]:
        med, p95 = s.delay_ms()
        top.append({"candidate": s.candidate.describe(), "recall": s.recall,
                    "delay_ms_median": med if np.isfinite(med) else None,
                    "delay_ms_p95": p95 if np.isfinite(p95) else None})
    thresholds = _thresholds_doc(sel["config"])
    summary = {
        "toolkit_version": __version__,
        "warnings": quiet_time_warnings(quiet) + (presliding.warnings() if presliding is not None else [])
                    + ([] if sel["training"]["collisions"] else [NO_COLLISION])
                    + (_race_warning(len(train), n_searched) if opts.race and found.race is None else []),
        "inputs": inputs,
        "search": {
            "space": space.as_dict(),
            "candidates": n_searched + len(composites),
            "race": found.race,
            "per_joint_filter_candidates": len(composites),
            "per_joint_seeds": len(seeds),
            "filter_variants_for_the_per_joint_choice": len(helpers),
            "candidates_needing_target_dropped": dropped,
            "scored": len(scores),
            "max_candidates": opts.max_candidates,
            "seed": opts.seed,
            "tolerance_s": opts.tolerance,
            "refractory_s": opts.refractory_s,
            "settle_s": opts.settle_s,
            "time_base": opts.time_base,
            "velocity": opts.velocity,
            "velocity_written": velocity,
            "velocity_per_joint": velocity_per_joint,
            "rise_source": "all",
            "quiet_s": quiet,
            "presliding": presliding.summary() if presliding is not None else None,
            "saturation": _saturation_doc(stats, opts.saturation),
            "time_s": {"presliding": t_presliding - t_start,
                       "statistics": found.statistics_s + (t_composed - t_found),
                       "scoring": found.scoring_s + (t_rescored - t_composed),
                       "exact_evaluation": t_done - t_rescored},
            "ranking": "leave-one-log-out alarm logs, then recall, watched joint criteria, median delay, "
                       "p95 delay, safety margin, detection margin",
            "switch_off_unreached": opts.prune,
        },
        "selected": {
            "candidate": sel["candidate"],
            "safety_margin": sel["candidate"]["margin"],
            "threshold_factor": sel["threshold_factor"],
            "thresholds": thresholds,
            "switched_off": {c: [j for j, v in t.items() if v is None] for c, t in thresholds.items()},
            "closed_factor": _closed_factor_doc(sel["config"], names),
            "isolation_level": sel["config"].isolation_level if sel["config"].isolation_noise is not None else None,
            "detection_margin_median": sel["detection_margin_median"],
            "training": sel["training"],
            "training_per_log": sel["training_per_log"],
            "cross_validation": sel["cross_validation"],
            "cv_minus_training": sel["cv_minus_training"],
            "holdout": sel["holdout"],
            "holdout_minus_training": sel["holdout_minus_training"],
        },
        "ablation": ablation,
        "top": top,
        "virtual": virtual,
    }
    config = sel["config"]
    record = provenance("arcollide tune", inputs=inputs, search_space=space.as_dict(),
                        candidates=n_searched + len(composites))
    if virtual is not None:
        record["virtual_collisions"] = {k: virtual[k] for k in ("reason", "injected", "seed", "mix",
                                                                  "gates_not_searched")}
    if inputs.get("command"):
        record["command"] = inputs["command"]
    training = {
        "selected": {k: summary["selected"][k] for k in ("candidate", "safety_margin", "threshold_factor",
                                                        "detection_margin_median")},
        "training": sel["training"],
        "cross_validation": sel["cross_validation"],
        "holdout": sel["holdout"],
        "ablation": ablation,
    }
    if virtual is not None:
        training["virtual"] = virtual
    config = config.with_changes(provenance=record, training=toml_ready(training), time_base=opts.time_base,
                                 velocity=velocity)
    return TuneResult(config, summary, scores)


def _log_entry(p) -> dict:
    """Path and hashes of a log and its labels sidecar, for the provenance."""
    entry = file_record(p)
    side = p.with_name(p.stem + ".labels.csv")
    if side.is_file():
        entry["labels_sha256"] = sha256_file(side)
    return entry


def _log_inputs(paths: Sequence[Path], stats_names=None) -> list[dict]:
    return [_log_entry(p) for p in paths]


def tune_logs(train: Sequence[TuneLog], space: SearchSpace | None = None, holdout: Sequence[TuneLog] | None = None,
              options: TuneOptions | None = None, inputs: dict | None = None) -> TuneResult:
    """Tune a detector on in-memory labeled logs.

    Parameters
    ----------
    train : sequence of TuneLog
        Labeled logs (with collisions and collision-free ones). Each log's
        ``terms.cache`` is emptied after every pass over it (memory; the
        cache fills again on use).
    space : SearchSpace, optional
        Default: the full default space.
    holdout : sequence of TuneLog, optional
        Logs the thresholds are not set on; the selected detector and the
        ablation are scored on them.
    options : TuneOptions, optional

    Raises
    ------
    TuneError
        No logs, no collision-free time, an invalid search space.
    """
    if not train:
        raise TuneError("no labeled log among the inputs: tune needs <log stem>.labels.csv sidecars")
    # the logs' model terms are made: the detector runs on the time base they were made on, and with the
    # velocity they took (velocity_choice, from what each log's terms record)
    logs = [*train, *(holdout or [])]
    opts = replace(options or TuneOptions(), time_base=_time_base_of(logs), velocity="auto")
    space = space or SearchSpace()
    names = train[0].terms.joint_names
    has_target = all(l.terms.dq_ref is not None for l in train) and all(l.terms.dq_ref is not None for l in holdout or [])
    return _run(_LogSet(train), _LogSet(holdout) if holdout else None, names, has_target, space, opts,
                inputs or {"logs": [l.name for l in train]})


def _time_base_of(logs: Sequence[TuneLog]) -> str:
    """The time base in-memory tune logs were made on: theirs when they share one (``stamps`` or
    ``nominal``, :func:`arcollide.logs.timebase.on_time_base`), else ``auto`` (some put on the
    nominal period, some not)."""
    bases = {l.terms.metadata.get("time_base", "stamps") for l in logs}
    return bases.pop() if len(bases) == 1 else "auto"


def velocity_choice(source: str, chosen: Sequence[dict | None], names: Sequence[str]) -> tuple[str, dict]:
    """The velocity a tuned detector is written with, and what the training logs took per joint.

    ``auto`` decides per log; where every training log took the same on
    every joint, the detector says so (``log`` or ``positions``), so it
    takes on every log the velocity its thresholds were set on. It stays
    ``auto`` where the logs or joints differ.

    Parameters
    ----------
    source : str
        tune's ``--velocity``.
    chosen : sequence of dict or None
        Per training log, joint name -> ``log`` or ``positions``
        (:attr:`LogStatistics.velocity`; None: the log's own, no choice).
    names : sequence of str
        Joint names.

    Returns
    -------
    velocity : str
        ``log``, ``positions`` or ``auto``.
    per_joint : dict
        Joint name -> ``log``, ``positions`` or ``mixed`` (over the logs).
    """
    per_joint = {}
    for j in names:
        seen = {("log" if c is None else c.get(j, "log")) for c in chosen}
        per_joint[j] = seen.pop() if len(seen) == 1 else "mixed"
    if source != "auto":
        return source, per_joint
    kinds = set(per_joint.values())
    return (kinds.pop() if len(kinds) == 1 and kinds != {"mixed"} else "auto"), per_joint


def tune_files(paths: Sequence[Path], robot_path, friction_path, holdout_paths: Sequence[Path] = (),
               space: SearchSpace | None = None, options: TuneOptions | None = None,
               command: str | None = None) -> TuneResult:
    """Tune on log files (what ``arcollide tune`` runs).

    Logs without a labels sidecar are skipped (listed in the summary) unless
    ``options.virtual`` is set, when they count as collision-free; label
    windows are checked against their logs before the search. When no
    training log labels a collision, or ``options.virtual`` asks for them,
    virtual collisions are injected into the collision-free time
    (:mod:`arcollide.tune.virtual`) and velocity-error gates are not searched.

    Raises
    ------
    TuneError
        No labeled log among the inputs, a label window longer than its log,
        no collision-free time, nothing to detect, a bad search space, a
        selected detector that detects none of the training collisions.
    """
    from arcollide.logs import read_labels

    opts = options or TuneOptions()
    space = space or SearchSpace()
    space.validate()
    if opts.virtual is not None:
        parse_count(opts.virtual, "virtual")
    model, friction = _load_models(robot_path, friction_path)
    names = tuple(model.joint_names)
    labeled, unlabeled = [], []
    n_labels = 0
    for p in paths:
        labels = read_labels(p)
        (labeled if labels is not None else unlabeled).append(as_path(p))
        n_labels += len(labels) if labels is not None else 0
    if not labeled and opts.virtual is None:
        shown = ", ".join(str(p) for p in list(paths)[:3])
        raise TuneError(f"no labeled log among the inputs ({shown}{', ...' if len(paths) > 3 else ''}): "
                        "tune needs <log stem>.labels.csv sidecars (header only for a collision-free log), "
                        "or --virtual N to tune on virtual collisions in them as collision-free logs")
    keep_in_memory = not runs_elsewhere(opts.jobs)
    plan_reason = None
    is_labeled = [True] * len(labeled)
    if opts.virtual is not None or n_labels == 0:
        plan_reason = (f"--virtual {opts.virtual}" if opts.virtual is not None
                       else "no labeled collision among the training logs")
        if not opts.virtual_velocity_error:
            space = without_virtual_gates(space)
        # the sidecars were read above: the logs without one are the unlabeled, added with --virtual
        if opts.virtual is not None:
            is_labeled += [False] * len(unlabeled)
            labeled = labeled + unlabeled
            unlabeled = []
    holdout_labeled = [as_path(p) for p in holdout_paths if read_labels(p) is not None]
    if holdout_paths and not holdout_labeled:
        raise TuneError(f"no labeled log among the --holdout logs ({holdout_paths[0]}, ...)")
    with contextlib.ExitStack() as stack:
        pool = None
        if not keep_in_memory and active_cluster() is None:
            # worker processes that keep the training logs loaded from the plan to the last exact round
            # (held-out logs are evaluated once: not kept)
            pool = stack.enter_context(ResidentGroups(_resident_log, [(p, robot_path, friction_path, opts.reading)
                                                                      for p in labeled], opts.jobs,
                                                      owners=spread_over_workers(len(labeled))))
        plan = None
        if plan_reason is not None:
            planned = ResidentTraining(pool, labeled) if pool is not None else None
            plan = plan_training(labeled, is_labeled, model, opts.virtual, opts.seed,
                                 settle_margin_s(space, opts.tolerance, opts.refractory_s), opts.settle_s,
                                 opts.tolerance, opts.refractory_s, keep_in_memory, plan_reason, opts.reading,
                                 logs=planned)
            if not opts.virtual_velocity_error:
                plan.doc["gates_not_searched"] = list(GATES_NOT_SEARCHED)
        # cheap checks first: labels against their logs, and the target velocity (the plan checked its logs)
        has_target = True if plan is None else plan.has_target
        train_logs: list[TuneLog] = []
        hold_logs: list[TuneLog] = []
        to_read = labeled if plan is None else []
        if keep_in_memory:
            if plan is not None:
                for i, src in enumerate(plan.sources):
                    train_logs.append(injected_tune_log(src, plan.logs[i], model, friction))
                    plan.logs[i] = None  # each log read is let go once its model terms are made
            for group, store in ((to_read, train_logs), (holdout_labeled, hold_logs)):
                for p in group:
                    tl = read_tune_log(p, model, friction, opts.reading)
                    has_target &= tl.terms.dq_ref is not None
                    store.append(tl)
            log_inputs, hold_inputs = _log_inputs(labeled), _log_inputs(holdout_labeled)
        else:
            # every log is read where the work runs: only what the checks found comes back
            if pool is not None and to_read:
                got = pool.map(_check_work, {i: None for i in range(len(to_read))},
                               progress="tune: check logs" if opts.progress else None)
                train_checked = [got[i] for i in range(len(to_read))]
                others = holdout_labeled
            else:
                train_checked, others = [], to_read + holdout_labeled
            checked = train_checked + parallel_map(_check_worker, [(p, robot_path, opts.reading) for p in others],
                                                   jobs=opts.jobs,
                                                   progress="tune: check logs" if opts.progress else None)
            has_target &= all(c["has_target"] for c in checked)
            entries = [c["entry"] for c in checked]
            log_inputs = entries[:len(to_read)] if plan is None else _log_inputs(labeled)
            hold_inputs = entries[len(to_read):]
        inputs = {
            "robot": file_record(robot_path),
            "friction": file_record(friction_path),
            "logs": log_inputs,
            "holdout": hold_inputs,
            "unlabeled_skipped": [str(p) for p in unlabeled],
        }
        if command:
            inputs["command"] = command
        virtual = plan.doc if plan is not None else None
        if keep_in_memory:
            train = _LogSet(train_logs)
            hold = _LogSet(hold_logs) if hold_logs else None
            return _run(train, hold, names, has_target, space, opts, inputs, virtual)
        sources = labeled if plan is None else plan.sources
        hold = (_LogSet(paths=holdout_labeled, robot_path=robot_path, friction_path=friction_path, jobs=opts.jobs,
                        blocks=opts.candidate_blocks, reading=opts.reading) if holdout_labeled else None)
        # on a cluster each log's terms stay beside its candidate blocks (grouped_map); else in the pool
        train = _LogSet(paths=sources, robot_path=robot_path, friction_path=friction_path, jobs=opts.jobs,
                        blocks=opts.candidate_blocks, reading=opts.reading, pool=pool)
        return _run(train, hold, names, has_target, space, opts, inputs, virtual)


def write_result(result: TuneResult, out: str | Path) -> Path:
    """Write the tuned detector TOML (atomic, detect's own writer)."""
    return write_detector(out, result.config)
