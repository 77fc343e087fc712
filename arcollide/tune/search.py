"""The search: thresholds from quiet time, detection in label windows, ranking.

Per log (:func:`log_statistics`), for every candidate, two things are
computed on cached arrays (model terms once per log; observer/rate signals
once per (gain, T, standstill); gate masks once per gate setting; threshold
rise factors once per rise):

* the *quiet maximum* per criterion and joint: the largest value of
  ``min over the last d samples of |signal| / (1 + c |a(t)|)`` over the
  samples that are outside every label window ``[start, end + tolerance]``
  and not suppressed by the gate in the last d samples (d = debounce, so a
  run of d samples over threshold is what is bounded, exactly as the
  detector fires; samples of a label window inside those d count as over,
  which is conservative);
* for a soft gate, also the largest single sample where the gate is closed
  (the *closed maximum*): the closed thresholds are ``margin`` times it,
  and the gate's factor per joint is their ratio to the open thresholds;
* the signals, gate and rise factor inside each label window (small), so
  detection of every candidate can be re-run cheaply for any thresholds.

Drive saturation (:mod:`arcollide.detect.saturation`, one setting for the
whole search) suppresses every criterion, gated or not: no run of d samples
with a saturated one counts towards a quiet maximum, a closed maximum or a
label's detection, so no threshold is set from saturated samples.

Thresholds are ``margin * max over logs of the quiet maximum``, and a
joint's threshold that no training collision reaches is switched off
(``inf``, :func:`prune_unreached`): it protects against nothing and can
only raise false alarms. No training log has a false alarm by
construction (verified exactly for the chosen detectors by
:func:`exact_metrics`, which runs :mod:`arcollide.detect` itself, and
raised where the run-coupling across joints would still let one through).
Leave-one-log-out thresholds are the same rule applied to the other logs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from arcollide.detect import filters
from arcollide.detect.config import PRESLIDING_MODES, DetectorConfig, GateSettings, SaturationSettings
from arcollide.detect.metrics import LogMetrics, evaluate_log, total_metrics
from arcollide.detect.pipeline import (
    compute_signals,
    detect_events,
    friction_for,
    gate_mask,
    observer_input_for,
    saturation_for,
    threshold_spec,
)
from arcollide.detect.saturation import collision_events
from arcollide.logs.saturation import episodes, mask_time
from arcollide.tune.data import TuneLog
from arcollide.tune.space import Candidate

RISE_SOURCE = "all"
"""Threshold rise driven by the largest target acceleration over the joints
(model error on one joint comes from the accelerations of all of them)."""
RISE_HOLD_S = 0.1
"""Hold of the rise drive, s: the filtered signals lag the acceleration."""
TORQUE_ACCEL_FILTER_S = 0.01
"""Low-pass of the differentiated velocity for the torque detector, s."""


def closed_key(criterion: str) -> tuple[str, str]:
    """Key of a criterion's closed-gate maximum or threshold, beside the criterion's own."""
    return ("closed", criterion)


def closed_factor(cand: Candidate, thresholds: dict) -> np.ndarray | None:
    """A soft gate's threshold factor per joint, (n,) >= 1; None for a hard gate (or none).

    The largest ratio of closed to open threshold over the gated criteria
    (the detector file has one factor per joint for every gated criterion);
    1 where a joint is switched off or the gate never closed in quiet time.
    """
    if not cand.gate.soft:
        return None
    out = None
    for crit in cand.criteria:
        key = closed_key(crit)
        if not cand.gated(crit) or key not in thresholds:
            continue
        open_ = np.asarray(thresholds[crit], dtype=np.float64)
        with np.errstate(invalid="ignore"):
            ratio = np.where(np.isfinite(open_), np.asarray(thresholds[key]) / open_, 1.0)
        out = ratio if out is None else np.maximum(out, ratio)
    return None if out is None else np.maximum(out, 1.0)


def _base_config(cand: Candidate, thresholds: dict[str, np.ndarray] | None, joint_names: Sequence[str],
                 refractory_s: float = 0.2, settle_s: float = 0.0,
                 saturation: SaturationSettings | None = None) -> DetectorConfig:
    """The detector file of a candidate (thresholds per joint, N m or N m/s)."""
    names = list(joint_names)
    g = cand.gate
    applies = tuple(c for c in cand.criteria if cand.gated(c)) or ("rate",)
    gate = GateSettings(
        kind=g.kind,
        threshold=g.threshold if g.kind == "velocity_error" else 0.05,
        accel_threshold=g.threshold if g.kind == "target" else float("inf"),
        sign_change=True,
        hold_s=g.hold_s,
        per_joint=g.per_joint,
        applies_to=applies,
    )
    closed = closed_factor(cand, thresholds) if thresholds is not None else None
    if closed is not None:
        gate = dataclasses.replace(gate, closed_factor={j: float(v) for j, v in zip(names, closed)})
    thr = {c: {j: 1.0 for j in names} for c in cand.criteria}
    rise: dict[str, dict[str, float]] = {}
    if thresholds is not None:
        thr = {c: {j: float(v) for j, v in zip(names, thresholds[c])} for c in cand.criteria}
        # an unwatched joint (inf) has no rise: inf * 0 acceleration would be nan
        rise = {c: {j: float(v) * cand.rise_of(c) if np.isfinite(v) else 0.0 for j, v in zip(names, thresholds[c])}
                for c in cand.criteria if cand.rise_of(c) > 0}
    return DetectorConfig(
        kind=cand.kind,
        gain=float(cand.gain) if cand.kind != "torque" else 50.0,
        thresholds=thr,
        rate_filter_s=float(cand.rate_filter_s) if cand.kind in ("rate", "rate+residual") else 0.01,
        standstill=cand.standstill,
        deadband=float(cand.deadband) if cand.deadband > 0 else "auto",
        presliding=dict(cand.presliding) if cand.standstill in PRESLIDING_MODES and cand.presliding else None,
        threshold_rise=rise,
        rise_source=RISE_SOURCE,
        rise_hold_s=RISE_HOLD_S,
        torque_accel_filter_s=TORQUE_ACCEL_FILTER_S,
        gate=gate,
        debounce=int(cand.debounce),
        refractory_s=float(refractory_s),
        settle_s=float(settle_s),
        saturation=saturation if saturation is not None else SaturationSettings(),
    )


def candidate_config(cand: Candidate, thresholds: dict[str, np.ndarray], joint_names: Sequence[str],
                     refractory_s: float = 0.2, settle_s: float = 0.0,
                     saturation: SaturationSettings | None = None) -> DetectorConfig:
    """:class:`DetectorConfig` of a candidate with its per-joint thresholds.

    Parameters
    ----------
    cand : Candidate
    thresholds : dict
        Criterion -> (n,) base thresholds (N m/s for ``rate``, N m otherwise).
    joint_names : sequence of str
    refractory_s : float
        Crossings closer than this merge into one event, s.
    settle_s : float
        Start-up time without alarms, s.
    saturation : SaturationSettings, optional
        The drive saturation condition (default: its defaults).
    """
    return _base_config(cand, thresholds, joint_names, refractory_s, settle_s, saturation)


def needs_target(cand: Candidate) -> bool:
    """Whether a candidate needs the logs' target velocity."""
    return cand.gate.kind != "none" or cand.rise > 0 or cand.standstill == "target"


# -- per log ----------------------------------------------------------------


def _runany(mask: np.ndarray, d: int) -> np.ndarray:
    """Any over the trailing d samples (bool)."""
    if d <= 1:
        return mask
    out = mask.copy()
    for j in range(1, d):
        out[j:] |= mask[:-j]
    return out


_BLOCK = 64
"""Rows per block of the quiet-maximum shortcut: blocks that are entirely quiet
use their precomputed maximum, only blocks cut by a gate or label edge are
looked at row by row (exact either way)."""


def _runmin_rows(x: np.ndarray, d: int) -> np.ndarray:
    """Minimum over the trailing d samples ``[k - d + 1, k]`` along axis 1 (joints as rows;
    first samples: what exists)."""
    if d <= 1:
        return x
    out = x.copy()
    for j in range(1, d):
        np.minimum(out[:, j:], x[:, :-j], out=out[:, j:])
    return out


def _block_max_rows(x: np.ndarray) -> np.ndarray:
    """Maximum of each block of ``_BLOCK`` samples along axis 1, (n, ceil(N/B))."""
    n, m = x.shape
    nb = -(-m // _BLOCK)
    full = m // _BLOCK
    out = np.empty((n, nb), dtype=x.dtype)
    out[:, :full] = x[:, : full * _BLOCK].reshape(n, full, _BLOCK).max(axis=2)
    if nb > full:
        out[:, full] = x[:, full * _BLOCK:].max(axis=1)
    return out


def _block_split(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Blocks that are entirely valid, and the valid rows of the partly valid blocks."""
    nb = -(-valid.size // _BLOCK)
    v = np.zeros(nb * _BLOCK, dtype=bool)
    v[: valid.size] = valid
    v = v.reshape(nb, _BLOCK)
    full = v.all(axis=1)
    part = np.flatnonzero(v.any(axis=1) & ~full)
    rows = (part[:, None] * _BLOCK + np.arange(_BLOCK)).ravel()
    rows = rows[v.ravel()[rows]]
    return np.flatnonzero(full), rows


def _segment_max(values: np.ndarray, seg: np.ndarray, n_segments: int) -> np.ndarray:
    """Maximum of ``values`` per segment (``seg`` sorted, as the label windows are); 0 for an empty one.

    ``np.maximum.reduceat`` over the segment starts: ``np.maximum.at`` does the
    same an order of magnitude slower.
    """
    out = np.zeros((n_segments,) + values.shape[1:])
    if values.shape[0] == 0:
        return out
    starts = np.searchsorted(seg, np.arange(n_segments), side="left")
    present = np.flatnonzero(starts < np.searchsorted(seg, np.arange(n_segments), side="right"))
    if present.size:
        out[present] = np.maximum(np.maximum.reduceat(values, starts[present], axis=0), 0.0)
    return out


def _joint_mask(mask: np.ndarray) -> np.ndarray:
    """A gate mask as (M, n) or (M, 1): per joint, or one column for the whole arm."""
    return mask if mask.ndim == 2 else mask[:, None]


def _split_max(x: np.ndarray, bmax: np.ndarray, full: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Per row (joint) maximum over the valid samples given by :func:`_block_split`; -inf when none."""
    parts = []
    if full.size:
        parts.append(bmax[:, full].max(axis=1))
    if rows.size:
        parts.append(x[:, rows].max(axis=1))
    return np.max(parts, axis=0).astype(np.float64) if parts else np.full(x.shape[0], -np.inf)


def _masked_split(valid: np.ndarray, mask: np.ndarray):
    """:func:`_block_split` of ``valid & mask``; per joint (a list) for a per-joint (N, n) mask."""
    if mask.ndim == 1:
        return _block_split(valid & mask)
    return [_block_split(valid & mask[:, j]) for j in range(mask.shape[1])]


def _max_over(x: np.ndarray, bmax: np.ndarray, split) -> np.ndarray:
    """:func:`_split_max` over a :func:`_block_split`, or per joint over a list of them."""
    if isinstance(split, list):  # per-joint gate: each joint its own samples
        return np.array([_split_max(x[j:j + 1], bmax[j:j + 1], *sp)[0] for j, sp in enumerate(split)])
    return _split_max(x, bmax, *split)


@dataclass
class LogStatistics:
    """What the search needs of one log for every candidate.

    Attributes
    ----------
    quiet_max : dict
        Candidate index -> {criterion: (n,) quiet maximum} (signal unit).
    quiet_s : float
        Seconds outside label windows (+ tolerance).
    windows : list of dict
        Per label: ``start``, ``end``, ``first`` (sample index of the first
        sample at or after start within the window arrays) and
        ``t`` (times of the window samples).
    window_signals : dict
        Signal key -> {criterion: (M, n)} samples of all windows, concatenated.
    window_gates : dict
        Gate key -> (M,) bool, or (M, n) for a per-joint gate.
    window_rise : dict
        Rise c -> (M, 1) factor ``1 + c a(t)``.
    seg : ndarray of int, (M,)
        Label index of each window sample.
    in_window : ndarray of bool, (M,)
        Sample lies in ``[start, end + tolerance]`` (before: debounce lead-in).
    wt : ndarray, (M,)
        Sample times, s.
    label_peaks : dict
        (candidate index, soft gate factor bytes or None) -> :func:`label_peaks`
        (filled on use).
    window_saturated : ndarray of bool, (M,) or None
        Drive saturation at the window samples (None: not checked).
    saturated_s : float or None
        Time drive saturation suppresses every criterion, s (None: not checked).
    saturation_episodes : int or None
        Number of those stretches.
    """

    name: str
    quiet_max: dict
    quiet_s: float
    n_labels: int
    starts: np.ndarray
    ends: np.ndarray
    window_signals: dict = field(default_factory=dict)
    window_gates: dict = field(default_factory=dict)
    window_rise: dict = field(default_factory=dict)
    seg: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    in_window: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    wt: np.ndarray = field(default_factory=lambda: np.zeros(0))
    duration_s: float = 0.0
    settle_until: float = -np.inf
    label_peaks: dict = field(default_factory=dict, repr=False)
    window_saturated: np.ndarray | None = None
    saturated_s: float | None = None
    saturation_episodes: int | None = None


def _signals(tlog: TuneLog, key: tuple, cand: Candidate, crits: set[str]) -> dict[str, np.ndarray]:
    terms = tlog.terms
    cfg = _base_config(cand, None, terms.joint_names)
    out: dict[str, np.ndarray] = {}
    if key[0] == "torque":
        model = terms.rigid_torque(TORQUE_ACCEL_FILTER_S) + friction_for(terms, cfg)
        out["torque"] = terms.tau_m - model
        return out
    u = observer_input_for(terms, cfg)
    gains = np.full(len(terms.joint_names), float(cand.gain))
    if "rate" in crits:
        r, rate = filters.observer_and_rate(terms.t, terms.p, u, gains, float(cand.rate_filter_s))
        out["rate"] = rate
        out["residual"] = r
    else:
        out["residual"] = filters.momentum_observer(terms.t, terms.p, u, gains)
    return out


def log_statistics(tlog: TuneLog, candidates: Sequence[Candidate], tolerance: float = 0.1,
                   settle_s: float = 0.0, after_s: float = 0.0,
                   saturation: SaturationSettings | None = None) -> LogStatistics:
    """Quiet maxima of every candidate and the label-window samples of one log.

    Parameters
    ----------
    tlog : TuneLog
    candidates : sequence of Candidate
        Sorted by signal key (as :func:`~arcollide.tune.space.enumerate_candidates`
        returns them), so each filter setting runs once.
    tolerance : float
        Matching tolerance after each label end, s (as ``evaluate``).
    settle_s : float
        Start-up time without alarms (the detector's ``settle_s``), s.
    after_s : float
        Time after ``end + tolerance`` also left out of the quiet time, s:
        the arm's and the filters' response to the collision, which merges
        into the collision's event when it comes within the refractory time
        (the exact check raises thresholds where it does not).
    saturation : SaturationSettings, optional
        The drive saturation condition of every candidate (default: its
        defaults); its samples count towards no maximum.
    """
    terms = tlog.terms
    t = terms.t
    n = len(terms.joint_names)
    lab = tlog.labels
    # samples matched by a label window: an event there is never a false alarm
    in_label = np.zeros(t.size, dtype=bool)
    i0 = np.searchsorted(t, lab.start, side="left")
    i1 = np.searchsorted(t, lab.end + tolerance, side="right")
    for a, b in zip(i0, i1):
        in_label[a:b] = True
    excluded = in_label.copy()
    for a, b in zip(i0, np.searchsorted(t, lab.end + tolerance + after_s, side="right")):
        excluded[a:b] = True
    quiet_s = float(np.sum(np.diff(t)[~in_label[1:]])) if t.size > 1 else 0.0
    d_max = max((c.debounce for c in candidates), default=1)
    # window samples: a debounce lead-in before start, then [start, end + tol]
    idx_parts, seg_parts, inw_parts = [], [], []
    for k, (a, b) in enumerate(zip(i0, i1)):
        lo = max(0, a - d_max + 1)
        idx = np.arange(lo, b)
        idx_parts.append(idx)
        seg_parts.append(np.full(idx.size, k))
        inw_parts.append(idx >= a)
    widx = np.concatenate(idx_parts) if idx_parts else np.zeros(0, dtype=np.int64)
    stats = LogStatistics(
        name=tlog.name, quiet_max={}, quiet_s=quiet_s, n_labels=len(lab), starts=lab.start.copy(),
        ends=lab.end.copy(),
        seg=np.concatenate(seg_parts) if seg_parts else np.zeros(0, dtype=np.int64),
        in_window=np.concatenate(inw_parts) if inw_parts else np.zeros(0, dtype=bool),
        wt=t[widx], duration_s=float(t[-1] - t[0]), settle_until=float(t[0] + settle_s),
    )
    n_settle = int(np.searchsorted(t, t[0] + settle_s, side="left")) if settle_s > 0 else 0
    found = saturation_for(terms, saturation if saturation is not None else SaturationSettings())
    sat = found.suppressed if found is not None else None
    if sat is not None:
        stats.window_saturated = sat[widx]
        stats.saturated_s = mask_time(t, sat)
        stats.saturation_episodes = int(episodes(sat)[0].size)
    gate_cache: dict[tuple, np.ndarray] = {}
    valid_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
    closed_split: dict[tuple, object] = {}
    rise_cache: dict[float, np.ndarray] = {}

    def gate(cand: Candidate) -> np.ndarray:
        """(N,) for an arm-wide gate, (N, n) for a per-joint one."""
        key = cand.gate.key
        if key not in gate_cache:
            gate_cache[key] = gate_mask(terms, _base_config(cand, None, terms.joint_names))
            stats.window_gates[key] = gate_cache[key][widx]
        return gate_cache[key]

    def rise(c: float) -> np.ndarray:
        if c not in rise_cache:
            if c == 0:
                rise_cache[c] = np.ones((t.size, 1))
            else:
                spec = threshold_spec(t, np.ones(n), np.full(n, c), terms.target_acceleration(), RISE_SOURCE, RISE_HOLD_S)
                rise_cache[c] = spec.values()[:, :1] if RISE_SOURCE == "all" else spec.values()
            stats.window_rise[c] = rise_cache[c][widx]
        return rise_cache[c]

    order = list(range(len(candidates)))
    i = 0
    while i < len(order):
        key = candidates[order[i]].signal_key
        j = i
        crits: set[str] = set()
        while j < len(order) and candidates[order[j]].signal_key == key:
            crits.update(candidates[order[j]].criteria)
            j += 1
        sig = _signals(tlog, key, candidates[order[i]], crits)
        stats.window_signals[key] = {c: s[widx] for c, s in sig.items()}
        x_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        x1_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        closed_cache: dict[tuple, np.ndarray] = {}
        sig_t: dict[str, np.ndarray] = {}

        def normalized(crit: str, c: float) -> np.ndarray:
            """|signal| / (1 + c a(t)), joints as rows, float32: every pass below is contiguous
            (the margin >= 1 and the exact check cover the rounding)."""
            if crit not in sig_t:
                sig_t[crit] = np.abs(sig[crit]).T.astype(np.float32)
            return sig_t[crit] / rise(c)[:, 0].astype(np.float32) if c > 0 else sig_t[crit].copy()

        for k in order[i:j]:
            cand = candidates[k]
            result = {}
            for crit in cand.criteria:
                c_rise = cand.rise_of(crit)
                xk = (crit, c_rise, cand.debounce)
                if xk not in x_cache:
                    x = normalized(crit, c_rise)
                    x[:, excluded] = np.inf
                    x = _runmin_rows(x, cand.debounce)
                    x_cache[xk] = (x, _block_max_rows(x))
                x, bmax = x_cache[xk]
                gkey = cand.gate.key if cand.gated(crit) else None
                vk = (gkey, cand.debounce)
                if vk not in valid_cache:
                    valid = ~excluded
                    if n_settle:
                        # no alarm during start-up: runs start after it
                        valid[: n_settle + cand.debounce - 1] = False
                    if sat is not None:
                        # nor at a drive's limit: a run needs every one of its samples unsaturated
                        valid &= ~_runany(sat, cand.debounce)
                    # a run of d samples needs every one of them ungated
                    valid_cache[vk] = (_block_split(valid) if gkey is None
                                       else _masked_split(valid, ~_runany(gate(cand), cand.debounce)))
                result[crit] = _max_over(x, bmax, valid_cache[vk])
                if gkey is not None and cand.gate.soft:
                    # the largest single closed sample: a closed threshold above it lets no run
                    # with a closed sample fire (the open samples are covered by the open maximum)
                    ck = (crit, c_rise, gkey)
                    if ck not in closed_cache:
                        if (crit, c_rise) not in x1_cache:
                            x1 = normalized(crit, c_rise)
                            x1_cache[(crit, c_rise)] = (x1, _block_max_rows(x1))
                        if gkey not in closed_split:
                            live = ~excluded
                            live[:n_settle] = False
                            if sat is not None:
                                live &= ~sat
                            closed_split[gkey] = _masked_split(live, gate(cand))
                        closed_cache[ck] = _max_over(*x1_cache[(crit, c_rise)], closed_split[gkey])
                    result[closed_key(crit)] = closed_cache[ck]
            stats.quiet_max[k] = result
        i = j
    return stats


# -- detection in windows, for any thresholds ---------------------------------


def window_detection(stats: LogStatistics, cand: Candidate, thresholds: dict[str, np.ndarray]
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which labels a candidate detects with given thresholds, and when.

    Returns
    -------
    detected : ndarray of bool, (L,)
    delay_s : ndarray, (L,)
        First firing time minus label start, s (NaN when missed).
    peak_ratio : ndarray, (L,)
        Largest ``|signal| / threshold`` inside the window (0 where a hard
        gate is closed, against the raised thresholds where a soft one is).
    """
    L = stats.n_labels
    if L == 0:
        return np.zeros(0, bool), np.zeros(0), np.zeros(0)
    sig = stats.window_signals[cand.signal_key]
    gmask = stats.window_gates.get(cand.gate.key)
    ratio = np.zeros(stats.wt.size)
    closed = closed_factor(cand, thresholds)
    for crit in cand.criteria:
        r = np.abs(sig[crit]) / (thresholds[crit] * stats.window_rise.get(cand.rise_of(crit), 1.0))
        if cand.gated(crit) and gmask is not None:
            # a hard gate: 0; a soft one: against the raised thresholds
            r = np.where(_joint_mask(gmask), 0.0 if closed is None else r / closed, r)
        np.maximum(ratio, r.max(axis=1), out=ratio)
    if stats.window_saturated is not None:
        ratio[stats.window_saturated] = 0.0  # nothing counts where a drive saturates
    over = (ratio > 1.0) & (stats.wt >= stats.settle_until)
    # run lengths of consecutive over-threshold samples, reset at each window
    idx = np.arange(over.size)
    seg_start = np.concatenate(([True], stats.seg[1:] != stats.seg[:-1]))
    breaks = np.where(~over, idx, np.where(seg_start, idx - 1, -1))
    last_break = np.maximum.accumulate(breaks)
    run = np.where(over, idx - last_break, 0)
    fire = over & (run >= cand.debounce) & stats.in_window
    detected = np.zeros(L, dtype=bool)
    delay = np.full(L, np.nan)
    if fire.any():
        fi = np.flatnonzero(fire)
        segs, first = np.unique(stats.seg[fi], return_index=True)
        detected[segs] = True
        delay[segs] = stats.wt[fi[first]] - stats.starts[segs]
    inw = stats.in_window
    peak = _segment_max(ratio[inw], stats.seg[inw], L)
    return detected, delay, peak


def thresholds_from(quiet: Sequence[dict[str, np.ndarray]], cand: Candidate) -> dict[str, np.ndarray] | None:
    """``margin * max`` of quiet maxima over logs; None without quiet samples."""
    out = {}
    for crit in cand.criteria:
        vals = [q[crit] for q in quiet]
        if not vals:
            return None
        m = np.max(np.stack(vals), axis=0)
        if not np.all(np.isfinite(m)):
            return None
        # a signal identically zero in quiet time still needs a positive threshold
        out[crit] = cand.margin * np.maximum(m, 1e-9)
        key = closed_key(crit)
        closed = [q[key] for q in quiet if key in q]
        if closed:  # a soft gate (-inf: never closed in quiet time)
            out[key] = cand.margin * np.maximum(np.max(np.stack(closed), axis=0), 1e-9)
    return out


def label_peaks(stats: LogStatistics, cand_index: int, cand: Candidate,
                closed: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per label and joint, the largest value a criterion holds for a debounce run in the label's window.

    ``max over the window of min over the last d samples of |signal| / (1 + c a(t))``
    (0 where a hard gate is closed, divided by ``closed`` where a soft one is;
    after the start-up time; runs do not reach across windows):
    a joint's criterion detects the label on its own exactly when this
    exceeds its base threshold. Cached on ``stats``.

    Returns
    -------
    dict
        Criterion -> (L, n), signal unit (0 where nothing counts).
    """
    cache_key = (cand_index, None if closed is None else np.asarray(closed, dtype=np.float64).tobytes())
    if cache_key in stats.label_peaks:
        return stats.label_peaks[cache_key]
    out = {}
    L = stats.n_labels
    sig = stats.window_signals.get(cand.signal_key, {}) if L else {}
    gmask = stats.window_gates.get(cand.gate.key)
    live = stats.wt >= stats.settle_until
    if stats.window_saturated is not None:
        live = live & ~stats.window_saturated
    for crit in cand.criteria:
        if not L or crit not in sig:
            out[crit] = np.zeros((L, 0 if crit not in sig else sig[crit].shape[1]))
            continue
        x = np.abs(sig[crit]) / stats.window_rise.get(cand.rise_of(crit), 1.0)
        off = ~live[:, None]
        if cand.gated(crit) and gmask is not None:
            if closed is not None:  # a soft gate: relative to the raised thresholds
                x = np.where(_joint_mask(gmask), x / closed, x)
            else:
                off = off | _joint_mask(gmask)
        x = np.where(off, 0.0, x)
        run = x.copy()
        for j in range(1, cand.debounce):
            same = stats.seg[j:] == stats.seg[:-j]
            np.minimum(run[j:], np.where(same[:, None], x[:-j], 0.0), out=run[j:])
        inw = stats.in_window
        out[crit] = _segment_max(run[inw], stats.seg[inw], L)
    stats.label_peaks[cache_key] = out
    return out


def prune_unreached(thresholds: dict[str, np.ndarray], peaks: Sequence[dict[str, np.ndarray]]
                    ) -> dict[str, np.ndarray]:
    """Switch off (``inf``) each joint's criterion that no training label reaches.

    Every watched joint adds false-alarm risk; one whose threshold no
    training collision crosses adds no detection. Nothing is switched off
    when the logs have no label, or when no joint of any criterion is
    reached (no evidence either way).

    Parameters
    ----------
    thresholds : dict
        Criterion -> (n,) thresholds (signal unit).
    peaks : sequence of dict
        :func:`label_peaks` of the logs the thresholds were set on.
    """
    reached = {}
    for crit, thr in thresholds.items():
        if not isinstance(crit, str):  # a soft gate's closed thresholds follow their criterion
            continue
        rows = [p[crit] for p in peaks if crit in p and p[crit].shape[0]]
        if not rows:
            return thresholds
        reached[crit] = np.any(np.concatenate(rows) > thr, axis=0)
    if not any(r.any() for r in reached.values()):
        return thresholds
    return {c: np.where(reached[c], thr, np.inf) if c in reached else thr for c, thr in thresholds.items()}


def candidate_thresholds(stats: Sequence[LogStatistics], cand_index: int, cand: Candidate, prune: bool = True
                         ) -> dict[str, np.ndarray] | None:
    """Thresholds of one candidate set on ``stats``: margin x quiet maximum, unreached joints off.

    None without quiet samples.
    """
    thr = thresholds_from([s.quiet_max[cand_index] for s in stats if s.quiet_s > 0], cand)
    if thr is None or not prune:
        return thr
    closed = closed_factor(cand, thr)
    return prune_unreached(thr, [label_peaks(s, cand_index, cand, closed) for s in stats])


@dataclass
class CandidateScore:
    """Training figures of one candidate (from window detection)."""

    index: int
    candidate: Candidate
    thresholds: dict
    collisions: int
    detected: int
    delays_s: np.ndarray
    peak_ratio: np.ndarray
    loo_alarm_logs: int = 0

    @property
    def recall(self) -> float:
        return self.detected / self.collisions if self.collisions else 0.0

    def delay_ms(self) -> tuple[float, float]:
        if self.delays_s.size == 0:
            return (np.inf, np.inf)
        d = self.delays_s * 1000.0
        return (float(np.median(d)), float(np.percentile(d, 95)))

    @property
    def watched(self) -> int:
        """Joint criteria with a finite threshold (the ways the detector can fire), not counting
        the residual backstop of ``rate+residual``.

        The backstop is set on all quiet time, ungated and constant, so it
        adds next to no false-alarm risk: over 543 rate candidates scored with
        and without it (72 min of training, 134 held-out min), it never made
        one more held-out log alarm, and it found 4.6 more of the 26 held-out
        collisions of 10-20 N m on average. Counted, it would lose every tie
        in recall to the rate alone, as on a small training set where no slow
        push shows what it is for.
        """
        return int(sum(np.isfinite(np.asarray(v)).sum() for c, v in self.thresholds.items()
                       if isinstance(c, str) and not self.candidate.is_backstop(c)))

    def rank_key(self) -> tuple:
        """Logs that would alarm under leave-one-log-out thresholds (fewer first), then recall
        (higher first), watched joint criteria (fewer first), median then p95 delay, safety
        margin, detection margin.

        Training logs have no false alarm by construction, so without the
        first key the smallest safety margin always wins and the thresholds
        sit exactly on the training maxima; held-out logs then alarm. Of two
        detectors that find the same collisions, the one watching fewer
        joint criteria has fewer ways to raise a false alarm on new logs: a
        second criterion that finds nothing more does not win on a
        millisecond of delay.
        """
        med, p95 = self.delay_ms()
        det = self.peak_ratio[self.peak_ratio > 1.0]
        return (self.loo_alarm_logs, -self.recall, self.watched, med, p95, -self.candidate.margin,
                -(float(np.median(det)) if det.size else 0.0))


def loo_alarm_logs(stats: Sequence[LogStatistics], cand_index: int, cand: Candidate, prune: bool = True) -> int:
    """Logs whose own quiet-time maximum exceeds the thresholds the other logs give.

    Such a log would have had a false alarm had it not been among the
    training logs: a cheap leave-one-log-out estimate (no detection rerun)."""
    count = 0
    for i, thr in enumerate(loo_thresholds(stats, cand_index, cand, prune)):
        own = stats[i].quiet_max.get(cand_index) if stats[i].quiet_s > 0 else None
        if thr is None or own is None:
            continue
        closed = closed_factor(cand, thr)
        if any(np.any(np.asarray(own[c]) > thr[c]) for c in cand.criteria):
            count += 1
        elif closed is not None and any(np.any(np.asarray(own[closed_key(c)]) > closed * thr[c])
                                        for c in cand.criteria if closed_key(c) in own):
            count += 1
    return count


def score_candidates(stats: Sequence[LogStatistics], candidates: Sequence[Candidate], prune: bool = True
                     ) -> list[CandidateScore]:
    """Thresholds and training figures of every candidate, best first (see :meth:`CandidateScore.rank_key`).

    ``prune``: switch off the joints no training collision reaches
    (:func:`prune_unreached`).
    """
    scores = []
    for k, cand in enumerate(candidates):
        thr = candidate_thresholds(stats, k, cand, prune)
        if thr is None:
            continue
        det_all, delay_all, peak_all = [], [], []
        for s in stats:
            det, delay, peak = window_detection(s, cand, thr)
            det_all.append(det)
            delay_all.append(delay[det])
            peak_all.append(peak)
        det = np.concatenate(det_all) if det_all else np.zeros(0, bool)
        scores.append(CandidateScore(
            k, cand, thr, int(det.size), int(det.sum()),
            np.concatenate(delay_all) if delay_all else np.zeros(0),
            np.concatenate(peak_all) if peak_all else np.zeros(0),
            loo_alarm_logs=loo_alarm_logs(stats, k, cand, prune),
        ))
    scores.sort(key=lambda s: s.rank_key())
    return scores


def loo_thresholds(stats: Sequence[LogStatistics], cand_index: int, cand: Candidate, prune: bool = True
                   ) -> list[dict[str, np.ndarray] | None]:
    """Leave-one-log-out thresholds: for each log, set on the others (quiet time and labels).

    The same as :func:`candidate_thresholds` on every log set with one log
    left out, computed for all of them at once: the maximum over the others
    is the overall maximum, or the second largest where the log left out
    holds it, and a joint is reached when some other log's label peak
    crosses that fold's threshold.
    """
    L = len(stats)
    if L < 2:
        return [None] * L
    has_quiet = np.array([s.quiet_s > 0 for s in stats])
    others_quiet = has_quiet.sum() - has_quiet  # logs with quiet time among the others
    folds: dict[str, np.ndarray] = {}
    ok = others_quiet > 0

    def others_max(key) -> np.ndarray:
        """(fold, joint): the largest quiet maximum of ``key`` over the logs other than the fold's."""
        q = np.stack([np.asarray(s.quiet_max[cand_index][key], dtype=np.float64) if s.quiet_s > 0
                      else np.full(len(stats[0].quiet_max[cand_index][key]), -np.inf) for s in stats])
        order = np.argsort(-q, axis=0, kind="stable")
        top = np.take_along_axis(q, order[:1], axis=0)[0]
        second = np.take_along_axis(q, order[1:2], axis=0)[0]
        return np.where(np.arange(L)[:, None] == order[0][None, :], second[None, :], top[None, :])

    for crit in cand.criteria:
        m = others_max(crit)
        ok &= np.all(np.isfinite(m), axis=1)
        folds[crit] = cand.margin * np.maximum(m, 1e-9)
        key = closed_key(crit)
        if key in stats[0].quiet_max[cand_index]:  # a soft gate: the closed maxima of the others
            folds[key] = cand.margin * np.maximum(others_max(key), 1e-9)
    if prune:
        # a soft gate's label peaks with the factor of the thresholds set on every log (an
        # approximation: each fold's own factor differs where the log left out set a maximum)
        full = thresholds_from([s.quiet_max[cand_index] for s in stats if s.quiet_s > 0], cand)
        closed = closed_factor(cand, full) if full is not None else None
        peaks = [label_peaks(s, cand_index, cand, closed) for s in stats]
        labelled = np.array([p[cand.criteria[0]].shape[0] > 0 for p in peaks])
        reached = {}
        for crit in cand.criteria:
            n = folds[crit].shape[1]
            pmax = np.stack([p[crit].max(axis=0) if p[crit].shape[0] else np.full(n, -np.inf) for p in peaks])
            # (fold, other log, joint): the other log's largest label peak over the fold's threshold
            over = (pmax[None, :, :] > folds[crit][:, None, :]) & ~np.eye(L, dtype=bool)[:, :, None]
            reached[crit] = over.any(axis=1)
        other_labels = (labelled.sum() - labelled) > 0
        any_reached = np.any(np.stack([r.any(axis=1) for r in reached.values()]), axis=0)
        switch = other_labels & any_reached
        for crit in cand.criteria:
            folds[crit] = np.where(switch[:, None] & ~reached[crit], np.inf, folds[crit])
    return [{c: f[i] for c, f in folds.items()} if ok[i] else None for i in range(L)]


# -- exact figures (arcollide.detect itself) ---------------------------------


def exact_metrics(tlog: TuneLog, config: DetectorConfig, tolerance: float = 0.1) -> LogMetrics:
    """Figures of one detector on one log, exactly as ``arcollide evaluate`` computes them."""
    signals = compute_signals(tlog.terms, config)
    events = detect_events(signals, config)
    t = tlog.terms.t
    found = collision_events(events)  # saturation events are neither detections nor false alarms
    metrics = evaluate_log([e["t"] for e in found], tlog.labels, float(t[0]), float(t[-1]), tolerance,
                           suppressed=signals.suppressed, saturated=signals.saturated)
    for row, peak, phase, kind in zip(metrics.labels, tlog.peak_tau_ext, tlog.phase, tlog.kind):
        row["peak_tau_ext"] = None if not np.isfinite(peak) else float(peak)
        row["phase"] = phase
        row["kind"] = kind
    metrics.events = events  # type: ignore[attr-defined]
    return metrics


def totals(per_log: Sequence[LogMetrics]) -> LogMetrics:
    """:func:`arcollide.detect.metrics.total_metrics` keeping the per-label rows."""
    tot = total_metrics(per_log)
    tot.labels = [row for m in per_log for row in m.labels]
    return tot
