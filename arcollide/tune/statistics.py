"""What the search needs of one log for every candidate: quiet maxima and the label-window samples.

Per log (:func:`log_statistics`), for every candidate, two things are
computed on cached arrays (model terms once per log; the observer once per
gain and friction setting, with the rate of each
:class:`~arcollide.tune.space.SignalSetting` from its raw rate; gate masks
once per gate setting; threshold rise factors once per rise):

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
  detection of every candidate can be re-run cheaply for any thresholds
  (:mod:`arcollide.tune.scoring`).

Drive saturation (:mod:`arcollide.detect.saturation`, one setting for the
whole search) suppresses every criterion, gated or not: no run of d samples
with a saturated one counts towards a quiet maximum, a closed maximum or a
label's detection, so no threshold is set from saturated samples.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from arcollide.detect import filters
from arcollide.detect.config import RATE_ESTIMATES, SaturationSettings
from arcollide.detect.isolation import residual_change_noise
from arcollide.detect.pipeline import friction_for, gate_mask, observer_input_for, saturation_for, threshold_spec
from arcollide.logs.saturation import episodes, mask_time
from arcollide.tune import kernels
from arcollide.tune.data import TuneLog, label_window_mask
from arcollide.tune.detector import RISE_HOLD_S, RISE_SOURCE, TORQUE_ACCEL_FILTER_S, candidate_config
from arcollide.tune.levels import CriterionLevels
from arcollide.tune.space import Candidate, GateChoice, SignalSetting


@dataclass
class LogStatistics:
    """What the search needs of one log for every candidate.

    Attributes
    ----------
    name : str
        The log, for messages and per-log figures.
    quiet_max : list of CriterionLevels
        Per candidate (in the order they were given): the quiet maximum per
        criterion and joint, and a soft gate's closed maximum (signal unit;
        -inf where no sample counts).
    quiet_s : float
        Seconds outside label windows (+ tolerance).
    n_labels : int
        Label windows of the log.
    starts, ends : ndarray, (L,)
        Label windows, s on the log's clock.
    window_signals : dict
        SignalSetting -> {criterion: (M, n)} samples of all windows, concatenated.
    window_gates : dict
        GateChoice (its ``mask``) -> (M,) bool, or (M, n) for a per-joint gate.
    window_rise : dict
        Rise c -> (M, 1) factor ``1 + c a(t)``.
    window_label : ndarray of int, (M,)
        Label index of each window sample.
    in_window : ndarray of bool, (M,)
        Sample lies in ``[start, end + tolerance]`` (before: debounce lead-in).
    window_t : ndarray, (M,)
        Window sample times, s.
    duration_s : float
        Log length, s.
    settle_until : float
        No alarm before this time (start-up), s.
    window_saturated : ndarray of bool, (M,) or None
        Drive saturation at the window samples (None: not checked).
    saturated_s : float or None
        Time drive saturation suppresses every criterion, s (None: not checked).
    saturation_episodes : int or None
        Number of those stretches.
    label_peaks : dict
        Memo of :func:`arcollide.tune.thresholds.label_peaks`:
        :class:`PeakKey` -> criterion -> (L, n).
    residual_noise : dict
        Observer setting (:attr:`SignalSetting.observer`) -> (sum of squares
        (n,) in N m^2, count) of the isolation residual's change over the
        isolation horizon in quiet time
        (:func:`arcollide.detect.isolation.residual_change_noise`).
    velocity : dict or None
        Joint name -> the velocity the log's terms took (``log`` or
        ``positions``, :func:`arcollide.logs.velocity.on_velocity`); None
        where the log's own was kept without a choice.
    """

    name: str
    quiet_max: list[CriterionLevels]
    quiet_s: float
    n_labels: int
    starts: np.ndarray
    ends: np.ndarray
    window_signals: dict[SignalSetting, dict[str, np.ndarray]] = field(default_factory=dict)
    window_gates: dict[GateChoice, np.ndarray] = field(default_factory=dict)
    window_rise: dict[float, np.ndarray] = field(default_factory=dict)
    window_label: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    in_window: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    window_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    duration_s: float = 0.0
    settle_until: float = -np.inf
    window_saturated: np.ndarray | None = None
    saturated_s: float | None = None
    saturation_episodes: int | None = None
    label_peaks: dict = field(default_factory=dict, repr=False)
    residual_noise: dict = field(default_factory=dict)
    velocity: dict | None = None

    @functools.cached_property
    def label_spans(self) -> kernels.LabelSpans:
        """Where each label's window lies in the window arrays (made on first use; they do not change)."""
        return kernels.LabelSpans.of(self.window_label, self.in_window, self.n_labels)


@dataclass(frozen=True)
class PeakKey:
    """Key of :attr:`LogStatistics.label_peaks`: a candidate (its index) and a soft gate's factor per joint."""

    candidate: int
    closed_factor: tuple[float, ...] | None


def isolation_noise(stats: Sequence[LogStatistics], cand: Candidate) -> np.ndarray | None:
    """Per joint, the noise level of a candidate's isolation residual pooled over logs (RMS change), N m.

    None for the torque detector, or without quiet time.
    """
    if cand.signals.kind != "observer":
        return None
    key = cand.signals.observer
    parts = [s.residual_noise[key] for s in stats if key in s.residual_noise]
    count = sum(c for _, c in parts)
    if not count:
        return None
    return np.sqrt(np.sum([sq for sq, _ in parts], axis=0) / count)


def _torque_error(tlog: TuneLog, cand: Candidate) -> np.ndarray:
    terms = tlog.terms
    cfg = candidate_config(cand, None, terms.joint_names)
    return terms.tau_m - (terms.rigid_torque(TORQUE_ACCEL_FILTER_S) + friction_for(terms, cfg))


def observer_signals(tlog: TuneLog, cand: Candidate, rate_filters: Sequence[tuple]
                     ) -> tuple[np.ndarray, dict[tuple, np.ndarray]]:
    """The residual (N m) of a candidate's observer and its rate (N m/s) through each of ``rate_filters``.

    ``rate_filters``: distinct :attr:`SignalSetting.rate_filter` values ``(T in s, estimate)``. The
    observer (the candidate's gain and friction: :attr:`SignalSetting.observer`) and the raw rate run
    once, each low-pass on the same raw rate (:func:`arcollide.detect.filters.observer_and_rates`).
    Returns ``(r, {rate filter: rate})``.
    """
    terms = tlog.terms
    n = len(terms.joint_names)
    u = observer_input_for(terms, candidate_config(cand, None, terms.joint_names))
    gains = np.broadcast_to(np.asarray(cand.gain, dtype=np.float64), (n,))
    specs = [(np.broadcast_to(np.asarray(tf, dtype=np.float64), (n,)), RATE_ESTIMATES.index(est) + 1)
             for tf, est in rate_filters]
    if not specs:
        return filters.momentum_observer(terms.t, terms.p, u, gains), {}
    r, rates = filters.observer_and_rates(terms.t, terms.p, u, gains, specs)
    return r, dict(zip(rate_filters, rates))


def _memoized(method):
    """``functools.cache`` for a method, its memo kept in the instance without a reference back to it.

    ``self.f = functools.cache(self._f)`` makes a cycle (instance -> memo ->
    bound method -> instance): the instance and every array it memoized
    then wait for the cyclic garbage collector instead of going with their
    last reference. For one 10-minute log over 1000 candidates that made
    the peak 2.98 GB instead of 1.29 GB (traced by tracemalloc), and on a
    cluster worker running log after log the garbage piled up until dask
    paused the worker.
    """
    memo_name = f"_memo_{method.__name__}"

    @functools.wraps(method)
    def memoized(self, *args):
        memo = self.__dict__.setdefault(memo_name, {})
        if args not in memo:
            memo[args] = method(self, *args)
        return memo[args]

    return memoized


class _LogMasks:
    """A log's masks and rise factors, each computed once (methods memoized on their arguments)."""

    def __init__(self, tlog: TuneLog, stats: LogStatistics, window_index: np.ndarray, excluded: np.ndarray,
                 n_settle: int, saturated: np.ndarray | None) -> None:
        self.tlog, self.stats, self.window_index = tlog, stats, window_index
        self.excluded, self.n_settle, self.saturated = excluded, n_settle, saturated

    @_memoized
    def gate(self, choice: GateChoice) -> np.ndarray:
        """(N,) for an arm-wide gate, (N, n) for a per-joint one (``choice``: a candidate's ``gate.mask``)."""
        terms = self.tlog.terms
        # the mask depends on the gate alone: any candidate with it serves to build the detector's gate
        probe = Candidate(kind="rate", gain=1.0, rate_filter_s=0.0, standstill="velocity", gate=choice,
                          debounce=1, rise=0.0, margin=1.0)
        mask = gate_mask(terms, candidate_config(probe, None, terms.joint_names))
        self.stats.window_gates[choice] = mask[self.window_index]
        return mask

    @_memoized
    def rise(self, c: float) -> np.ndarray:
        """(N, 1) factor ``1 + c a(t)`` of the threshold rise (ones for c = 0)."""
        terms = self.tlog.terms
        t = terms.t
        if c == 0:
            out = np.ones((t.size, 1))
        else:
            n = len(terms.joint_names)
            spec = threshold_spec(t, np.ones(n), np.full(n, c), terms.target_acceleration(), RISE_SOURCE,
                                  RISE_HOLD_S)
            out = spec.values()[:, :1] if RISE_SOURCE == "all" else spec.values()
        self.stats.window_rise[c] = out[self.window_index]
        return out

    @_memoized
    def rise_row(self, c: float) -> np.ndarray:
        """The rise factor as one float32 row (N,), what the signal passes divide by."""
        return self.rise(c)[:, 0].astype(np.float32)

    @_memoized
    def quiet_split(self, gate: GateChoice | None, debounce: int):
        """The samples where a run of ``debounce`` samples ends that a quiet maximum counts
        (:class:`~arcollide.tune.kernels.Runs`, or one per joint for a per-joint gate)."""
        valid = ~self.excluded
        if self.n_settle:
            # no alarm during start-up: runs start after it
            valid[: self.n_settle + debounce - 1] = False
        if self.saturated is not None:
            # nor at a drive's limit: a run needs every one of its samples unsaturated
            valid &= ~kernels.trailing_any(self.saturated, debounce)
        if gate is None:
            return kernels.valid_runs(valid)
        # a run of d samples needs every one of them ungated
        return kernels.masked_runs(valid, ~kernels.trailing_any(self.gate(gate), debounce))

    @_memoized
    def closed_split(self, gate: GateChoice):
        """The single samples a closed maximum counts: gate closed, quiet, past start-up, not saturated."""
        live = ~self.excluded
        live[: self.n_settle] = False
        if self.saturated is not None:
            live &= ~self.saturated
        return kernels.masked_runs(live, self.gate(gate))


class _SignalPass:
    """One signal's normalized forms on a log, each computed once (the residual's pass serves every
    rate filter of its observer)."""

    def __init__(self, signal: np.ndarray, masks: _LogMasks) -> None:
        self.masks = masks
        # cast while transposing, then |.| in place: no (N, n) float64 temporary (|.| and the
        # rounding to float32 commute exactly)
        self.magnitude = signal.T.astype(np.float32)
        np.abs(self.magnitude, out=self.magnitude)
        self.magnitude.flags.writeable = False  # normalized(0) is this array: no pass may write into it

    @_memoized
    def normalized(self, c: float) -> np.ndarray:
        """|signal| / (1 + c a(t)), joints as rows, float32, read-only: every pass below is
        contiguous (the margin >= 1 and the exact check cover the rounding)."""
        if c == 0:
            return self.magnitude
        x = self.magnitude / self.masks.rise_row(c)
        x.flags.writeable = False
        return x

    @_memoized
    def quiet_runs(self, c: float, debounce: int) -> np.ndarray:
        """The smallest normalized value of each run of ``debounce`` samples (inf where it holds an
        excluded sample; read-only). A run of one sample is the sample itself: the quiet and closed
        splits never count an excluded one."""
        x = self.normalized(c)
        if debounce <= 1:
            return x
        x = x.copy()
        x[:, self.masks.excluded] = np.inf
        x = kernels.trailing_min_rows(x, debounce, overwrite=True)  # x is this pass's own copy
        x.flags.writeable = False
        return x

    @_memoized
    def closed_max(self, c: float, gate: GateChoice) -> np.ndarray:
        """The largest single sample where a soft gate is closed: a closed threshold above it lets
        no run with a closed sample fire (the open samples are covered by the open maximum)."""
        return kernels.max_over(self.quiet_runs(c, 1), self.masks.closed_split(gate))

    @_memoized
    def quiet_max(self, c: float, debounce: int, gate: GateChoice | None) -> np.ndarray:
        """The largest run of ``debounce`` normalized samples in quiet time, ungated by ``gate`` (n,);
        candidates that differ in margin only, or in kind (rate, rate+residual), share it."""
        return kernels.max_over(self.quiet_runs(c, debounce), self.masks.quiet_split(gate, debounce))


def _quiet_maxima(cand: Candidate, passes: dict[str, _SignalPass]) -> CriterionLevels:
    """The candidate's quiet maximum per criterion (and closed maximum for a soft gate), (n,) each."""
    open_, closed = {}, {}
    for crit in cand.criteria:
        c_rise = cand.rise_of(crit)
        gate = cand.gate.mask if cand.gated(crit) else None
        open_[crit] = passes[crit].quiet_max(c_rise, cand.debounce, gate)
        if gate is not None and cand.gate.soft:
            closed[crit] = passes[crit].closed_max(c_rise, gate)
    return CriterionLevels(open_, closed)


def log_statistics(tlog: TuneLog, candidates: Sequence[Candidate], tolerance: float = 0.1,
                   settle_s: float = 0.0, after_s: float = 0.0,
                   saturation: SaturationSettings | None = None) -> LogStatistics:
    """Quiet maxima of every candidate and the label-window samples of one log.

    Parameters
    ----------
    tlog : TuneLog
    candidates : sequence of Candidate
        In any order: each observer setting (gain, friction) runs once, with
        every rate filter its candidates use, and each signal's quiet-time
        forms are computed once.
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
    lab = tlog.labels
    in_label = label_window_mask(t, lab, tolerance)
    i0 = np.searchsorted(t, lab.start, side="left")
    i1 = np.searchsorted(t, lab.end + tolerance, side="right")
    excluded = in_label.copy()
    for a, b in zip(i0, np.searchsorted(t, lab.end + tolerance + after_s, side="right")):
        excluded[a:b] = True
    quiet_s = float(np.sum(np.diff(t)[~in_label[1:]])) if t.size > 1 else 0.0
    d_max = max((c.debounce for c in candidates), default=1)
    # window samples: a debounce lead-in before start, then [start, end + tol]
    idx_parts, label_parts, inw_parts = [], [], []
    for k, (a, b) in enumerate(zip(i0, i1)):
        lo = max(0, a - d_max + 1)
        idx = np.arange(lo, b)
        idx_parts.append(idx)
        label_parts.append(np.full(idx.size, k))
        inw_parts.append(idx >= a)
    window_index = np.concatenate(idx_parts) if idx_parts else np.zeros(0, dtype=np.int64)
    stats = LogStatistics(
        name=tlog.name, quiet_max=[], quiet_s=quiet_s, n_labels=len(lab), starts=lab.start.copy(),
        ends=lab.end.copy(),
        window_label=np.concatenate(label_parts) if label_parts else np.zeros(0, dtype=np.int64),
        in_window=np.concatenate(inw_parts) if inw_parts else np.zeros(0, dtype=bool),
        window_t=t[window_index], duration_s=float(t[-1] - t[0]), settle_until=float(t[0] + settle_s),
        velocity=terms.metadata.get("observer_velocity"),
    )
    n_settle = int(np.searchsorted(t, t[0] + settle_s, side="left")) if settle_s > 0 else 0
    found = saturation_for(terms, saturation if saturation is not None else SaturationSettings())
    sat = found.suppressed if found is not None else None
    if sat is not None:
        stats.window_saturated = sat[window_index]
        stats.saturated_s = mask_time(t, sat)
        stats.saturation_episodes = int(episodes(sat)[0].size)
    masks = _LogMasks(tlog, stats, window_index, excluded, n_settle, sat)
    # collision-free samples for the isolation noise: outside the windows, past start-up, no drive at its limit
    quiet_samples = ~excluded
    quiet_samples[:n_settle] = False
    if sat is not None:
        quiet_samples &= ~sat
    quiet_max: list[CriterionLevels | None] = [None] * len(candidates)
    # one observer run per observer setting (gain, friction), every rate filter of it from its raw rate
    groups: dict[SignalSetting, dict[SignalSetting, list[int]]] = {}
    for k, cand in enumerate(candidates):
        setting = cand.signals
        key = setting.observer if setting.kind == "observer" else setting
        groups.setdefault(key, {}).setdefault(setting, []).append(k)
    # the torque settings first: they keep each friction they make, which the observers' inputs then read
    # (made first by an observer, it would be made by blocks and not kept, then again for the torque)
    for key, settings in sorted(groups.items(), key=lambda group: group[0].kind != "torque"):
        first = candidates[next(iter(settings.values()))[0]]
        if key.kind == "torque":
            torque = _torque_error(tlog, first)
            stats.window_signals[key] = {"torque": torque[window_index]}
            passes = {"torque": _SignalPass(torque, masks)}
            del torque
            for k in settings[key]:
                quiet_max[k] = _quiet_maxima(candidates[k], passes)
            continue
        rated = {st for st, ks in settings.items() if any("rate" in candidates[k].criteria for k in ks)}
        # settings that differ only in their residual filter share one rate filter: each runs once
        r, rate_of = observer_signals(tlog, first, list(dict.fromkeys(st.rate_filter for st in settings
                                                                     if st in rated)))
        stats.residual_noise[key] = residual_change_noise(t, r, quiet_samples)
        # the residual criterion's signal, its window samples and its pass once per residual filter,
        # the rate's once per rate filter
        residual_of: dict[float, tuple[np.ndarray, _SignalPass]] = {}
        rate_pass: dict[tuple, tuple[np.ndarray, _SignalPass]] = {}
        for setting, members in settings.items():
            tr = setting.residual_filter_s
            if tr not in residual_of:
                rr = filters.lowpass_or_same(t, r, tr)  # as detect's compute_signals
                residual_of[tr] = (rr[window_index], _SignalPass(rr, masks))
                del rr
            window_residual, residual = residual_of[tr]
            window = {"residual": window_residual}
            passes = {"residual": residual}
            if setting in rated:
                f = setting.rate_filter
                if f not in rate_pass:
                    rate = rate_of.pop(f)  # (its float64 array goes once its pass and window samples are made)
                    rate_pass[f] = (rate[window_index], _SignalPass(rate, masks))
                    del rate
                window["rate"], passes["rate"] = rate_pass[f]
            stats.window_signals[setting] = window
            for k in members:
                quiet_max[k] = _quiet_maxima(candidates[k], passes)
    stats.quiet_max = quiet_max
    return stats
