"""Detection sensitivity from collision-free logs: virtual collisions, probability of detection.

What ``arcollide sensitivity`` calls. On each collision-free log the
detector first runs untouched (its alarms there are false alarms, and no
trial is placed near one); then trials drawn by
:func:`arcollide.sim.virtual.trial_specs` (every link x kind x contact force,
``trials`` times) are placed on copies of the log
(:func:`arcollide.sim.virtual.plan_passes`: never overlapping, a settling
margin after each, onsets spread over motion phases), injected
(:func:`arcollide.sim.virtual.inject`) and detected. Injection changes only
the measured torque, so the model terms of the log are computed once and
reused for every copy.

A trial is detected when an event fires in ``[start, end + tolerance]`` (the
rule of :mod:`arcollide.detect.metrics`); its delay is the first such
event's time minus the onset. From the outcomes:

* detection probability against contact force per link and kind (and per
  shape, and per motion phase), with delays (median, p95) and the force at
  the moment of detection;
* detection probability against the peak external torque of each joint;
* the *95 % force* per link and kind: the smallest grid force from which on
  every grid force is detected in at least 95 % of its trials (conservative:
  a dip above it moves it up), with the trials that back it; ``None`` when
  no grid force gets there ("not reached");
* false alarms of the untouched logs, and alarms on the injected copies that
  match no trial and were not on the untouched log (a trial's aftermath).

The pure functions (:func:`detection_curve`, :func:`force_at_level`,
:func:`torque_curve`, :func:`check_force_limits`) take outcome arrays, so
they can be checked against hand-made outcomes.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from arcollide.detect.config import DetectorConfig
from arcollide.detect.metrics import evaluate_log, label_table
from arcollide.detect.saturation import collision_events
from arcollide.detect.pipeline import (
    LogTerms,
    TermCache,
    compute_signals,
    detect_events,
    friction_for,
    prepare_log,
)
from arcollide.errors import ArcollideError, DetectError
from arcollide._serialize import to_json

FORMAT = "arcollide-sensitivity"
FORMAT_VERSION = 1
RESULT_NAME = "sensitivity.json"
"""File name ``--out DIR`` writes (and ``report --sensitivity`` reads)."""
DEFAULT_FORCES = (10.0, 20.0, 30.0, 50.0, 75.0, 100.0, 150.0, 200.0, 300.0)
"""Contact forces in N: from a light touch to twice the highest ISO/TS 15066 quasi-static limits (transient
limits are up to twice the quasi-static ones)."""
DEFAULT_TRIALS = 20
"""Trials per link, kind and force: 95 % is then at most one miss in 20."""
DETECTION_LEVEL = 0.95
"""Detection probability a force must reach (at every grid force above it too)."""
TORQUE_EDGES = (0.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, math.inf)
"""Bins of a joint's peak external torque, N m."""
CONFIDENCE = 0.95
"""One-sided confidence of the lower bound given with each detection probability."""
LIMIT_KINDS = {"transient": "hard", "quasi-static": "soft"}
"""ISO/TS 15066 contact kinds of a force-limits table and the virtual-collision kind they map to."""
MIN_MARGIN_S = 0.5
"""Least quiet time after a trial, s: refractory merge, matching tolerance and the observer's decay fit in it
for the bundled detector (0.2 + 0.1 + 5/25 s)."""
SETTLE_DECAYS = 5.0
"""Observer time constants (1/K) waited after a trial, and after the log's start: exp(-5) < 1 % is left."""
TORQUE_FREE_SIGNALS = ("target_acceleration", "target_acceleration_peak", "presliding_travel", "velocity_resolution")
"""Cached per-log signals that depend on q, q' and the target only, so an injected copy may reuse them."""
LOOKAHEAD_S = 1.0
"""Window in s in which each onset is drawn (longer: more phases to choose from, fewer trials per copy)."""


# -- pure summaries -------------------------------------------------------------------
def _delay_stats(delays_s: np.ndarray) -> dict[str, float | None]:
    if delays_s.size == 0:
        return {"median": None, "p95": None}
    d = delays_s * 1000.0
    return {"median": float(np.median(d)), "p95": float(np.percentile(d, 95))}


def probability_lower_bound(detected: int, trials: int, confidence: float = CONFIDENCE) -> float | None:
    """One-sided Clopper-Pearson lower confidence bound of a detection probability.

    Parameters
    ----------
    detected, trials : int
        Counts, ``0 <= detected <= trials``.
    confidence : float
        0..1.

    Returns
    -------
    float or None
        The probability the true detection probability exceeds with
        ``confidence`` (0 when nothing was detected); None without trials.
        19 of 20 gives 0.78: twenty trials show 95 % as a rate, not as a bound.
    """
    if trials <= 0:
        return None
    if detected <= 0:
        return 0.0
    from scipy.stats import beta

    return float(beta.ppf(1.0 - confidence, detected, trials - detected + 1))


def detection_curve(grid: Sequence[float], forces: np.ndarray, detected: np.ndarray,
                    delays_s: np.ndarray | None = None, force_at_detection: np.ndarray | None = None,
                    peak_tau: np.ndarray | None = None) -> list[dict]:
    """Detection probability at each grid force.

    Parameters
    ----------
    grid : sequence of float
        Grid forces in N.
    forces : ndarray, shape (T,)
        Peak force of each trial, N (a grid value).
    detected : ndarray of bool, shape (T,)
    delays_s : ndarray, shape (T,), optional
        Delay of each trial in s (NaN when missed).
    force_at_detection : ndarray, shape (T,), optional
        Contact force at the moment of detection, N (NaN when missed).
    peak_tau : ndarray, shape (T,), optional
        Each trial's peak external joint torque (largest over joints), N m.

    Returns
    -------
    list of dict
        Per grid force: ``force_n``, ``trials``, ``detected``, ``probability``
        (None without trials), ``probability_low`` (its one-sided 95 %
        lower confidence bound, :func:`probability_lower_bound`),
        ``delay_ms`` {median, p95} over the detected
        trials, ``force_at_detection_n`` (median, N) and ``peak_tau_ext_n_m``
        {median, p5, p95} over all its trials (the force as joint torque).
    """
    forces = np.asarray(forces, dtype=float)
    detected = np.asarray(detected, dtype=bool)
    delays_s = np.full(forces.size, np.nan) if delays_s is None else np.asarray(delays_s, dtype=float)
    fad = np.full(forces.size, np.nan) if force_at_detection is None else np.asarray(force_at_detection, dtype=float)
    tau = np.full(forces.size, np.nan) if peak_tau is None else np.asarray(peak_tau, dtype=float)
    out = []
    for f in grid:
        sel = np.isclose(forces, float(f), rtol=1e-9, atol=0.0)
        n = int(sel.sum())
        hit = sel & detected
        k = int(hit.sum())
        at = fad[hit]
        at = at[np.isfinite(at)]
        torque = tau[sel]
        torque = torque[np.isfinite(torque)]
        out.append({
            "force_n": float(f), "trials": n, "detected": k, "probability": k / n if n else None,
            "probability_low": probability_lower_bound(k, n),
            "delay_ms": _delay_stats(delays_s[hit][np.isfinite(delays_s[hit])]),
            "force_at_detection_n": float(np.median(at)) if at.size else None,
            "peak_tau_ext_n_m": {"median": float(np.median(torque)), "p5": float(np.percentile(torque, 5)),
                                 "p95": float(np.percentile(torque, 95))} if torque.size else None,
        })
    return out


def force_at_level(curve: Sequence[dict], level: float = DETECTION_LEVEL, key: str = "force_n") -> dict | None:
    """The smallest grid point from which on every point with trials is detected in >= ``level`` of them.

    Parameters
    ----------
    curve : sequence of dict
        Rows of :func:`detection_curve` (or :func:`torque_curve`, with
        ``key="low_n_m"``), in increasing order of ``key``.
    level : float
        Detection probability, 0..1.
    key : str
        The row's abscissa.

    Returns
    -------
    dict or None
        ``{key, "trials", "detected", "probability", "probability_low",
        "trials_at_or_above"}``
        of that point (and its ``peak_tau_ext_n_m`` when the row has one);
        None when the largest point with trials is below ``level`` (not
        reached) or no point has trials.
    """
    rows = [r for r in curve if r["trials"] > 0]
    best = None
    for i in range(len(rows) - 1, -1, -1):
        if rows[i]["probability"] < level - 1e-12:
            break
        best = i
    if best is None:
        return None
    r = rows[best]
    out = {key: r[key], "trials": r["trials"], "detected": r["detected"], "probability": r["probability"],
           "probability_low": probability_lower_bound(r["detected"], r["trials"]),
           "trials_at_or_above": int(sum(x["trials"] for x in rows[best:]))}
    if r.get("peak_tau_ext_n_m") is not None:
        out["peak_tau_ext_n_m"] = r["peak_tau_ext_n_m"]
    return out


def torque_curve(peak_tau: np.ndarray, detected: np.ndarray, edges: Sequence[float] = TORQUE_EDGES) -> list[dict]:
    """Detection probability per bin of one joint's peak external torque.

    Parameters
    ----------
    peak_tau : ndarray, shape (T,)
        Peak ``|tau_ext|`` of that joint in each trial, N m.
    detected : ndarray of bool, shape (T,)
    edges : sequence of float
        Bin edges in N m, increasing; a bin is ``[low, high)``.

    Returns
    -------
    list of dict
        ``low_n_m``, ``high_n_m`` (None for an open end), ``trials``,
        ``detected``, ``probability``.
    """
    peak_tau = np.asarray(peak_tau, dtype=float)
    detected = np.asarray(detected, dtype=bool)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (peak_tau >= lo) & (peak_tau < hi)
        n = int(sel.sum())
        k = int((sel & detected).sum())
        out.append({"low_n_m": float(lo), "high_n_m": None if not math.isfinite(hi) else float(hi),
                    "trials": n, "detected": k, "probability": k / n if n else None})
    return out


# -- force limits ---------------------------------------------------------------------
@dataclass(frozen=True)
class ForceLimit:
    """One body-region limit of a risk assessment (ISO/TS 15066 style).

    Attributes
    ----------
    region : str
        Body region (free text: "hand", "chest", ...).
    link : int
        0-based link index the contact is on.
    kind : str
        ``transient`` or ``quasi-static``.
    max_force : float
        Largest permitted contact force, N.
    """

    region: str
    link: int
    kind: str
    max_force: float


def link_names(model) -> list[str]:
    """Display name of each link: its model name, else ``link_<index>``."""
    return [j.link_name or f"link_{i}" for i, j in enumerate(model.joints)]


def resolve_link(text, model, where: str) -> int:
    """0-based link index of a link given as an index, a link name or ``end_effector`` (the last link)."""
    names = link_names(model)
    value = str(text).strip()
    if value in ("end_effector", "tool"):
        return model.n - 1
    if value in names:
        return names.index(value)
    try:
        index = int(value)
    except ValueError:
        index = None
    if index is not None and 0 <= index < model.n:
        return index
    raise DetectError(f"{where}: link {value!r} is not a link of the robot {model.where} "
                      f"(0..{model.n - 1}, {', '.join(names)} or end_effector)")


def read_force_limits(path: str | Path, model) -> list[ForceLimit]:
    """A force-limits table: CSV ``region,link,kind,max_force`` or TOML ``[[limit]]`` rows with those keys.

    ``link`` is a 0-based index, a link name of the model or ``end_effector``;
    ``kind`` is ``transient`` or ``quasi-static``; ``max_force`` in N, > 0.

    Raises
    ------
    DetectError
        Unreadable file, missing column, unknown link or kind, bad force; one
        line naming the file and the row.
    """
    from arcollide._fileio import read_toml

    path = Path(path)
    if path.suffix.lower() == ".toml":
        doc = read_toml(path, DetectError, "force-limits table")
        rows = doc.get("limit")
        if not isinstance(rows, list) or not rows:
            raise DetectError(f"{path}: force-limits table needs [[limit]] rows with region, link, kind, max_force")
        items = [(f"limit {i + 1}", r) for i, r in enumerate(rows)]
    else:
        try:
            with open(path, newline="", encoding="utf-8") as fh:
                reader = csv.DictReader(fh, skipinitialspace=True)
                rows = list(reader)
                header = [c.strip() for c in (reader.fieldnames or [])]
        except FileNotFoundError:
            raise DetectError(f"{path}: force-limits table not found") from None
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise DetectError(f"{path}: cannot read force-limits table ({exc})") from None
        missing = [c for c in ("region", "link", "kind", "max_force") if c not in header]
        if missing:
            raise DetectError(f"{path}: force-limits table needs columns region,link,kind,max_force; "
                              f"missing {missing}")
        if not rows:
            raise DetectError(f"{path}: force-limits table has no rows")
        items = [(f"row {i + 2}", {str(k).strip(): v for k, v in r.items()}) for i, r in enumerate(rows)]
    out = []
    for where, row in items:
        if not isinstance(row, dict) or any(row.get(k) in (None, "") for k in ("region", "link", "kind", "max_force")):
            raise DetectError(f"{path}: {where}: needs region, link, kind and max_force")
        kind = str(row["kind"]).strip().lower()
        if kind not in LIMIT_KINDS:
            raise DetectError(f"{path}: {where}: kind {row['kind']!r} is not transient or quasi-static")
        try:
            force = float(row["max_force"])
        except (TypeError, ValueError):
            force = math.nan
        if not (math.isfinite(force) and force > 0):
            raise DetectError(f"{path}: {where}: max_force {row['max_force']!r} is not a force > 0 N")
        out.append(ForceLimit(str(row["region"]).strip(), resolve_link(row["link"], model, f"{path}: {where}"),
                              kind, force))
    return out


def check_force_limits(limits: Sequence[ForceLimit], force_95: dict[tuple[int, str], dict | None]) -> list[dict]:
    """Which limits the detector meets: its 95 % force for that link and kind at or below the limit.

    Parameters
    ----------
    limits : sequence of ForceLimit
    force_95 : dict
        ``(link, kind) -> force_at_level row`` (``force_n`` in N) or None
        (not reached); kind is ``hard`` / ``soft``.

    Returns
    -------
    list of dict
        Per limit: ``region``, ``link``, ``kind``, ``max_force_n``,
        ``force_95_n`` (None: not reached or not measured), ``met``.
    """
    out = []
    for lim in limits:
        row = force_95.get((lim.link, LIMIT_KINDS[lim.kind]))
        value = None if row is None else float(row["force_n"])
        out.append({"region": lim.region, "link": lim.link, "kind": lim.kind, "max_force_n": lim.max_force,
                    "force_95_n": value, "met": value is not None and value <= lim.max_force})
    return out


def parse_forces(text: str, option: str = "--forces") -> tuple[float, ...]:
    """``"10,20,50"`` -> (10.0, 20.0, 50.0); DetectError naming ``option`` on anything else.

    Forces must be finite and > 0 N; duplicates are dropped, the grid is sorted.
    """
    items = [s.strip() for s in str(text).split(",") if s.strip()]
    if not items:
        raise DetectError(f"{option}: the force grid is empty; give contact forces in N, e.g. 10,20,50")
    values = []
    for s in items:
        try:
            v = float(s)
        except ValueError:
            raise DetectError(f"{option}: {s!r} is not a number of newtons") from None
        if not (math.isfinite(v) and v > 0):
            raise DetectError(f"{option}: contact forces must be finite and > 0 N, got {s}")
        values.append(v)
    return tuple(sorted(set(values)))


def parse_duration_range(text: str, option: str) -> tuple[float, float]:
    """``"0.01,0.05"`` -> (0.01, 0.05), a contact duration range in s; DetectError naming ``option`` otherwise.

    Both finite, ``0 < low <= high``.
    """
    items = [s.strip() for s in str(text).split(",")]
    try:
        low, high = (float(s) for s in items)
    except ValueError:
        raise DetectError(f"{option}: expected two durations in s, LOW,HIGH (e.g. 0.01,0.05), got {text!r}") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= high):
        raise DetectError(f"{option}: durations must be finite with 0 < LOW <= HIGH s, got {text}")
    return low, high


# -- one log ------------------------------------------------------------------------
@dataclass
class LogSurvey:
    """What the untouched run of one log tells before trials are placed.

    Attributes
    ----------
    path : Path
    duration_s : float
    phase_s : dict
        Motion phase name -> seconds of the log in that phase.
    alarms : int
        Events of the untouched log (all false alarms: it is collision-free).
    exclude : list of (float, float)
        Time intervals (s) around those alarms where no trial may go.
    alarm_t : list of float
        Event times, s.
    """

    path: Path
    duration_s: float
    phase_s: dict[str, float]
    alarms: int
    exclude: list[tuple[float, float]]
    alarm_t: list[float] = field(default_factory=list)


@dataclass
class LogTrials:
    """Outcome of the trials on one log.

    Attributes
    ----------
    path : Path
    rows : list of dict
        One per trial: ``log``, ``pass``, ``kind``, ``shape``, ``link``,
        ``phase``, ``start``, ``duration_s``, ``peak_force_n``,
        ``peak_tau_ext`` (per joint, N m), ``detected``, ``delay_ms``,
        ``force_at_detection_n``, ``signal``, ``link_estimate``.
    passes : int
        Injected copies of the log run.
    after_trial_alarms : int
        Alarms on the copies that match no trial and were not on the untouched log.
    trial_free_s : float
        Time of the copies outside the trial windows (plus tolerance), s.
    """

    path: Path
    rows: list[dict]
    passes: int
    after_trial_alarms: int
    trial_free_s: float


def _with_torque(terms: LogTerms, tau_m: np.ndarray) -> LogTerms:
    """The terms of the same motion with another measured torque (a virtual collision's).

    p, g and C^T q' depend on q and q' only, and so do the friction of every
    standstill mode but ``stiction`` (which takes up the measured torque of
    a stuck joint), the inverse dynamics and :data:`TORQUE_FREE_SIGNALS`;
    those are reused, everything else is recomputed from the new torque.
    The drives' torque stays the recorded one (``LogTerms.drive_tau``), and
    with it the drive saturation: a trial whose ``tau_m - tau_ext`` passes a
    joint's limit is a contact the drives absorb in the model, not a drive
    at its limit (which would suppress it from its first sample).
    """
    cache = TermCache(friction={k: v for k, v in terms.cache.friction.items() if k.mode != "stiction"},
                      rigid_torque=dict(terms.cache.rigid_torque),
                      signals={k: v for k, v in terms.cache.signals.items() if k in TORQUE_FREE_SIGNALS},
                      saturation=dict(terms.cache.saturation))
    drive = terms.tau_m if terms.drive_tau is None else terms.drive_tau
    return replace(terms, tau_m=np.ascontiguousarray(tau_m), drive_tau=drive, cache=cache)


def _detections(signals, config: DetectorConfig) -> list[dict]:
    """The detector's collision events: a drive at its torque limit is neither a detected trial nor a false
    alarm."""
    return collision_events(detect_events(signals, config))


def trial_margin_s(config: DetectorConfig, joint_names: Sequence[str], tolerance: float) -> float:
    """Quiet time in s after each trial: refractory merge, tolerance and the observer's decay, at least 0.5 s."""
    decay = 0.0
    if config.uses_observer:
        gains = config.per_joint("[observer] gain", config.gain, joint_names)
        decay = SETTLE_DECAYS / float(np.min(gains)) + config.rate_delay_s()
    return max(MIN_MARGIN_S, config.refractory_s + tolerance + decay)


def _read_free_log(path: Path, model, reading):
    """A collision-free log, its joints in the model's order, on the detector's time base and velocity
    (:class:`~arcollide.logs.Reading`; trials are placed, injected and timed on the times the detector
    steps on)."""
    from arcollide.logs import read_labels, read_log

    labels = read_labels(path)
    if labels is not None and len(labels):
        raise DetectError(f"{labels.source}: labels {len(labels)} collision(s); sensitivity needs collision-free "
                          "logs (a header-only labels sidecar, or none): score labeled logs with evaluate")
    return read_log(path, robot=model, reading=reading).reorder(model.joint_names)


def survey_log(path: Path, model, friction, config: DetectorConfig, tolerance: float) -> LogSurvey:
    """Run the detector on the untouched log: its alarms, phases and the intervals to keep trials off."""
    from arcollide.logs.phases import PHASES
    from arcollide.sim.virtual import log_phases

    log = _read_free_log(path, model, config.reading)
    terms = prepare_log(log, model, friction)
    events = _detections(compute_signals(terms, config), config)
    codes = log_phases(log)
    steps = np.diff(log.t, append=log.t[-1])
    phase_s = {name: float(steps[codes == i].sum()) for i, name in enumerate(PHASES)}
    pad = config.refractory_s + tolerance
    exclude = [(float(e["t"]) - pad, float(e.get("t_end", e["t"])) + config.refractory_s) for e in events]
    return LogSurvey(Path(path), log.duration, phase_s, len(events), exclude, [float(e["t"]) for e in events])


def run_log_trials(path: Path, model, friction, config: DetectorConfig, specs, seed: int, survey: LogSurvey,
                   phases: Sequence[str] | None, tolerance: float, margin_s: float) -> LogTrials:
    """Place ``specs`` on copies of one log, inject, detect and match (see the module docstring)."""
    from arcollide.sim.virtual import inject, log_phases, plan_passes

    log = _read_free_log(path, model, config.reading)
    terms = prepare_log(log, model, friction)
    friction_for(terms, config)  # made whole and kept, where a detect makes it by blocks: every copy shares it
    compute_signals(terms, config)  # fills the other caches every copy starts from (target acceleration, ...)
    t0, t1 = float(log.t[0]), float(log.t[-1])
    settle = config.settle_s + margin_s
    passes = plan_passes(log, model, specs, seed, phases=phases, exclude=survey.exclude, margin_s=margin_s,
                         lead_s=0.1, settle_s=settle, lookahead_s=LOOKAHEAD_S, phase_codes=log_phases(log))
    rows: list[dict] = []
    after = 0
    free_s = 0.0
    known = np.array(survey.alarm_t)
    for k, collisions in enumerate(passes):
        injected, labels = inject(log, model, collisions)
        signals = compute_signals(_with_torque(terms, injected.tau), config)
        events = _detections(signals, config)
        times = np.array([e["t"] for e in events])
        table = label_table(labels)
        m = evaluate_log(times, table, t0, t1, tolerance, events=events)
        free_s += m.free_motion_s
        if m.false_alarms:
            # alarms matching no trial; the untouched log's own (kept clear of trials) are not new
            stop = table.end + tolerance
            outside = np.array([not np.any((table.start <= x) & (x <= stop)) for x in times])
            new = [x for x in times[outside] if known.size == 0 or np.min(np.abs(known - x)) > config.refractory_s]
            after += len(new)
        for c, row in zip(collisions, m.labels):
            delay = row["delay_ms"]
            at = float(c.magnitude(c.start + delay / 1000.0)) if delay is not None else None
            rows.append({
                "log": str(path), "pass": k, "kind": c.kind, "shape": c.shape, "link": c.link, "phase": c.phase,
                "start": c.start, "duration_s": c.duration, "peak_force_n": c.peak_force,
                "peak_tau_ext": [float(x) for x in c.peak_tau_ext], "point": [float(x) for x in c.point],
                "direction": [float(x) for x in c.direction], "detected": bool(row["detected"]),
                "delay_ms": delay, "force_at_detection_n": at, "signal": row.get("signal"),
                "link_estimate": row.get("link_estimate"),
            })
    return LogTrials(Path(path), rows, len(passes), after, free_s)


# -- many logs ------------------------------------------------------------------------
@dataclass
class SensitivityResult:
    """Everything ``arcollide sensitivity`` reports; :meth:`as_dict` is its JSON.

    Attributes
    ----------
    doc : dict
        The summary (see the README for its keys); ``doc["trials"]`` is the number of trials.
    trial_rows : list of dict
        One row per trial (:class:`LogTrials`).
    """

    doc: dict[str, Any]
    trial_rows: list[dict]

    @property
    def passed(self) -> bool:
        """Whether every CI gate passed."""
        return all(g["passed"] for g in self.doc["gates"])

    def as_dict(self, with_trials: bool = True) -> dict[str, Any]:
        """The JSON document; ``trial_rows`` (one per trial) only ``with_trials`` (``--out``, not ``--json``)."""
        out = dict(self.doc)
        if with_trials:
            out["trial_rows"] = self.trial_rows
        return out


def _load(robot_path, friction_path, detector_path):
    from arcollide.detect.config import load_detector
    from arcollide.friction import load_friction
    from arcollide.robot import load_robot

    return load_robot(robot_path), load_friction(friction_path), load_detector(detector_path)


def _survey_worker(args) -> LogSurvey:
    path, robot_path, friction_path, detector_path, tolerance = args
    model, friction, config = _load(robot_path, friction_path, detector_path)
    return survey_log(path, model, friction, config, tolerance)


def _trials_worker(args) -> LogTrials:
    path, robot_path, friction_path, detector_path, specs, seed, survey, phases, tolerance, margin = args
    model, friction, config = _load(robot_path, friction_path, detector_path)
    return run_log_trials(path, model, friction, config, specs, seed, survey, phases, tolerance, margin)


def _split(specs: list, weights: Sequence[float]) -> list[list]:
    """Contiguous shares of the (shuffled) specs in proportion to ``weights``."""
    w = np.asarray(weights, dtype=float)
    bounds = np.round(np.cumsum(w) / w.sum() * len(specs)).astype(int)
    out, lo = [], 0
    for hi in bounds:
        out.append(specs[lo:hi])
        lo = hi
    return out


def summarize(rows: Sequence[dict], forces: Sequence[float], model, kinds: Sequence[str],
              links: Sequence[int], level: float = DETECTION_LEVEL) -> dict[str, Any]:
    """Curves, 95 % forces and per-joint torque curves of trial rows (see :class:`LogTrials`)."""
    from arcollide.logs.phases import PHASES
    from arcollide.sim.virtual import SHAPES

    names = link_names(model)
    kind = np.array([r["kind"] for r in rows])
    shape = np.array([r["shape"] for r in rows])
    link = np.array([r["link"] for r in rows], dtype=int)
    phase = np.array([r["phase"] for r in rows])
    force = np.array([r["peak_force_n"] for r in rows], dtype=float)
    det = np.array([r["detected"] for r in rows], dtype=bool)
    delay = np.array([np.nan if r["delay_ms"] is None else r["delay_ms"] / 1000.0 for r in rows])
    fad = np.array([np.nan if r["force_at_detection_n"] is None else r["force_at_detection_n"] for r in rows])
    tau = np.array([r["peak_tau_ext"] for r in rows], dtype=float).reshape(len(rows), model.n)

    tau_max = tau.max(axis=1) if len(rows) else np.zeros(0)

    def curve(sel):
        return detection_curve(forces, force[sel], det[sel], delay[sel], fad[sel], tau_max[sel])

    by_link, table = [], []
    for li in links:
        entry = {"link": int(li), "name": names[li], "kinds": {}, "shapes": {}}
        for k in kinds:
            sel = (link == li) & (kind == k)
            c = curve(sel)
            f95 = force_at_level(c, level)
            entry["kinds"][k] = {"curve": c, "force_95": f95}
            table.append({"link": int(li), "name": names[li], "kind": k, "trials": int(sel.sum()),
                          "force_95": f95})
            for s in SHAPES[k]:
                sel_s = (link == li) & (shape == s)
                if sel_s.any():
                    cs = curve(sel_s)
                    entry["shapes"][s] = {"curve": cs, "force_95": force_at_level(cs, level)}
        by_link.append(entry)
    by_phase = {}
    for k in kinds:
        by_phase[k] = {}
        for p in PHASES:
            sel = (kind == k) & (phase == p)
            if sel.any():
                by_phase[k][p] = {"trials": int(sel.sum()), "detected": int(det[sel].sum()), "curve": curve(sel)}
    by_joint = []
    for j, jn in enumerate(model.joint_names):
        entry = {"joint": jn, "kinds": {}}
        for k in kinds:
            sel = kind == k
            tc = torque_curve(tau[sel, j], det[sel])
            entry["kinds"][k] = {"curve": tc, "torque_95": force_at_level(tc, level, key="low_n_m")}
        by_joint.append(entry)
    overall = {}
    for k in kinds:
        sel = kind == k
        overall[k] = {"trials": int(sel.sum()), "detected": int(det[sel].sum()),
                      "delay_ms": _delay_stats(delay[sel & det])}
    return {"by_link": by_link, "force_95": table, "by_phase": by_phase, "by_joint": by_joint, "overall": overall}


def run_sensitivity(
    paths: Sequence[Path],
    robot_path: str | Path,
    friction_path: str | Path,
    detector_path: str | Path,
    forces: Sequence[float] = DEFAULT_FORCES,
    trials: int = DEFAULT_TRIALS,
    seed: int = 0,
    phases: Sequence[str] | None = None,
    links: Sequence[int] | None = None,
    kinds: Sequence[str] = ("hard", "soft"),
    tolerance: float = 0.1,
    force_limits: str | Path | None = None,
    max_detectable_force: float | None = None,
    jobs: int = 1,
    hard_duration_s: tuple[float, float] | None = None,
    soft_duration_s: tuple[float, float] | None = None,
    soft_shapes: Sequence[str] | None = None,
) -> SensitivityResult:
    """Sensitivity of a detector on collision-free logs (module docstring), with the CI gate.

    Parameters
    ----------
    paths : sequence of Path
        Collision-free logs (header-only labels sidecar, or none).
    robot_path, friction_path, detector_path : path
        Robot model, friction TOML, detector TOML.
    forces : sequence of float
        Contact force grid, N (finite, > 0).
    trials : int
        Trials per link, kind and force.
    seed : int
        Seed of every draw; the same inputs and seed give the same trials
        whatever ``jobs``.
    phases : sequence of str, optional
        Motion phases allowed at onset (default: all). Logs that are all
        standstill are refused unless ``phases`` asks for standstill alone.
    links : sequence of int or str, optional
        Links to touch (default: all): 0-based indices, link names or
        ``end_effector`` (:func:`resolve_link`).
    kinds : sequence of str
        ``hard`` and/or ``soft``.
    tolerance : float
        An event matches a trial when ``start <= t <= end + tolerance``, s.
    force_limits : path, optional
        Force-limits table (:func:`read_force_limits`).
    max_detectable_force : float, optional
        CI gate in N: fails when a link/kind's 95 % force is above it or not reached.
    jobs : int
        Worker processes over logs (0: one per core).
    hard_duration_s, soft_duration_s : (float, float), optional
        Duration ranges of hard and soft contacts in s, drawn uniformly
        (default: :data:`arcollide.sim.virtual.HARD_DURATION_S`, 5-50 ms,
        and ``SOFT_DURATION_S``, 0.3-2 s): the contacts a risk assessment
        expects (a padded arm's impacts last longer).
    soft_shapes : sequence of str, optional
        Soft contact shapes, ``push`` and/or ``clamp`` (default: both, in turn).

    Raises
    ------
    ArcollideError
        Bad input, one line naming the file or option.
    """
    from arcollide._parallel import parallel_map
    from arcollide.errors import SimError
    from arcollide.logs.phases import PHASES
    from arcollide.sim.virtual import HARD_DURATION_S, SHAPES, SOFT_DURATION_S, VirtualGrid, trial_specs

    forces = tuple(sorted(set(float(f) for f in forces)))
    if not forces or not all(math.isfinite(f) and f > 0 for f in forces):
        raise DetectError(f"--forces: contact forces must be finite and > 0 N, got {list(forces) or 'none'}")
    if tolerance < 0:
        raise DetectError(f"--tolerance must not be negative, got {tolerance}")
    if phases is not None:
        unknown = [p for p in phases if p not in PHASES]
        if unknown or not phases:
            raise DetectError(f"--phases: {unknown[0] if unknown else 'nothing'} given; "
                              f"expected some of {', '.join(PHASES)}")
    model, friction, config = _load(robot_path, friction_path, detector_path)
    missing = [j for j in model.joint_names if j not in friction.joints]
    if missing:
        raise DetectError(f"{friction_path}: friction file is for joints {list(friction.joints)}, the robot "
                          f"{robot_path} has {list(model.joint_names)} (no friction for {missing})")
    config.check_joints(model.joint_names, f"the robot {robot_path} (detector {detector_path})")
    limits = read_force_limits(force_limits, model) if force_limits is not None else []
    if links is not None and not list(links):
        raise DetectError("--links: no link given")
    links = tuple(range(model.n)) if links is None else tuple(dict.fromkeys(resolve_link(x, model, "--links")
                                                                             for x in links))
    from arcollide.sim.virtual import KINDS

    bad = [k for k in kinds if k not in KINDS]
    if bad or not list(kinds):
        raise DetectError(f"--kinds: {bad[0] if bad else 'nothing'} given; expected hard, soft or hard,soft")
    kinds = tuple(dict.fromkeys(kinds))
    if soft_shapes is not None:
        bad = [s for s in soft_shapes if s not in SHAPES["soft"]]
        if bad or not list(soft_shapes):
            raise DetectError(f"--soft-shapes: {bad[0] if bad else 'nothing'} given; expected push, clamp "
                              "or push,clamp")
    paths = [Path(p) for p in paths]
    if not paths:
        raise DetectError("no logs given")
    surveys = parallel_map(_survey_worker, [(p, robot_path, friction_path, detector_path, tolerance) for p in paths],
                           jobs=jobs, progress="sensitivity: untouched logs")
    allowed = list(PHASES) if phases is None else list(phases)
    usable = [sum(s.phase_s[p] for p in allowed) for s in surveys]
    moving = sum(sum(v for p, v in s.phase_s.items() if p != "standstill") for s in surveys)
    if moving <= 0 and (phases is None or list(phases) != ["standstill"]):
        names = ", ".join(str(p) for p in paths[:3]) + (", ..." if len(paths) > 3 else "")
        raise DetectError(f"{names}: every log is at standstill: nothing to inject into during motion "
                          "(pass --phases standstill to measure at standstill only)")
    if sum(usable) <= 0:
        raise DetectError(f"--phases {','.join(allowed)}: no log has any time in those motion phases")
    margin = trial_margin_s(config, model.joint_names, tolerance)
    try:
        grid = VirtualGrid(forces, links=links, kinds=tuple(kinds), trials=int(trials),
                           hard_duration_s=tuple(hard_duration_s or HARD_DURATION_S),
                           soft_duration_s=tuple(soft_duration_s or SOFT_DURATION_S),
                           soft_shapes=tuple(dict.fromkeys(soft_shapes or SHAPES["soft"])))
        specs = trial_specs(grid, model, seed)
    except SimError as exc:
        raise DetectError(str(exc)) from None
    shares = _split(specs, usable)
    seeds = [int(np.random.SeedSequence([int(seed), i]).generate_state(1)[0]) for i in range(len(paths))]
    active = [(p, share, s, survey) for p, share, s, survey in zip(paths, shares, seeds, surveys) if share]
    args = [(p, robot_path, friction_path, detector_path, share, s, survey, phases, tolerance, margin)
            for p, share, s, survey in active]
    try:
        outcomes = parallel_map(_trials_worker, args, jobs=jobs, progress="sensitivity: trials")
    except SimError as exc:
        raise DetectError(str(exc)) from None
    rows = [r for o in outcomes for r in o.rows]
    summary = summarize(rows, forces, model, kinds, links)
    f95 = {(r["link"], r["kind"]): r["force_95"] for r in summary["force_95"]}
    limit_rows = check_force_limits(limits, f95)
    free_s = sum(s.duration_s for s in surveys)
    alarms = sum(s.alarms for s in surveys)
    gates = []
    if max_detectable_force is not None:
        worst = [r for r in summary["force_95"]
                 if r["force_95"] is None or r["force_95"]["force_n"] > max_detectable_force]
        gates.append({"name": "max_detectable_force", "limit": float(max_detectable_force),
                      "value": None if any(r["force_95"] is None for r in summary["force_95"])
                      else max(r["force_95"]["force_n"] for r in summary["force_95"]),
                      "failing": [f"{r['name']} {r['kind']}" for r in worst], "passed": not worst})
    if limits:
        gates.append({"name": "force_limits", "limit": None, "value": sum(r["met"] for r in limit_rows),
                      "failing": [f"{r['region']} ({r['kind']})" for r in limit_rows if not r["met"]],
                      "passed": all(r["met"] for r in limit_rows)})
    doc = {
        "format": FORMAT, "format_version": FORMAT_VERSION,
        "inputs": {"logs": [str(p) for p in paths], "robot": str(robot_path), "friction": str(friction_path),
                   "detector": str(detector_path), "force_limits": str(force_limits) if force_limits else None},
        "settings": {"forces_n": list(forces), "trials_per_force": int(trials), "seed": int(seed),
                     "kinds": list(kinds), "links": [int(x) for x in links], "phases": allowed,
                     "tolerance_s": tolerance, "margin_s": margin, "level": DETECTION_LEVEL,
                     "hard_duration_s": list(grid.hard_duration_s), "soft_duration_s": list(grid.soft_duration_s),
                     "soft_shapes": list(grid.soft_shapes)},
        "links": [{"link": i, "name": n} for i, n in enumerate(link_names(model))],
        "joints": list(model.joint_names),
        "trials": len(rows),
        "passes": int(sum(o.passes for o in outcomes)),
        "log_time_s": float(sum(o.passes * a[3].duration_s for o, a in zip(outcomes, active))),
        "phase_time_s": {p: float(sum(s.phase_s[p] for s in surveys)) for p in PHASES},
        **summary,
        "false_alarms": {
            "untouched": {"alarms": int(alarms), "duration_s": float(free_s),
                          "per_hour": alarms / free_s * 3600.0 if free_s > 0 else None},
            "after_trials": {"alarms": int(sum(o.after_trial_alarms for o in outcomes)),
                             "free_s": float(sum(o.trial_free_s for o in outcomes))},
        },
        "force_limits": limit_rows,
        "gates": gates,
    }
    doc["passed"] = all(g["passed"] for g in gates)
    return SensitivityResult(doc, rows)


def write_result(result: SensitivityResult, out_dir: str | Path) -> Path:
    """Write ``sensitivity.json`` (with every trial) into ``out_dir`` atomically; returns its path."""
    from arcollide._fileio import atomic_path

    path = Path(out_dir) / RESULT_NAME
    with atomic_path(path) as tmp:
        tmp.write_text(to_json(result.as_dict(with_trials=True), indent=1) + "\n",
                       encoding="utf-8")
    return path


def result_path(path: str | Path) -> Path:
    """The results file of a path: ``path`` itself, or ``path/sensitivity.json`` for a directory."""
    path = Path(path)
    return path / RESULT_NAME if path.is_dir() else path


def load_result(path: str | Path, error: type[ArcollideError] = DetectError) -> dict[str, Any]:
    """A sensitivity JSON document (``sensitivity.json`` or ``--json`` output); ``error`` naming the file otherwise.

    ``path`` may be the ``--out`` directory.
    """
    from arcollide._fileio import check_format, read_json

    path = result_path(path)
    doc = read_json(path, error, "sensitivity result")
    if doc.get("format") != FORMAT or "by_link" not in doc:
        raise error(f"{path}: not a sensitivity JSON file (write it with arcollide sensitivity --out DIR)")
    check_format(doc, FORMAT, FORMAT_VERSION, error, str(path))  # a newer arcollide's file: refused
    return doc
