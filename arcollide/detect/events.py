"""Threshold crossings to events: debounce, refractory merge, isolation.

Pure array functions. A *criterion* is a signal (N, n) compared against a
threshold (n,) or (N, n) (time-varying), optionally with a suppression mask
from a gate. Samples where any criterion has any joint over its threshold
form *runs*; a run fires once it lasts ``debounce`` samples (the event time is
that sample's time, when an online detector would have fired); fired runs
closer than ``refractory_s`` (gap from the end of one to the start of the
next) merge into one event.

Event format (one for every detector)
-------------------------------------
``{"t": s, "joints": [names], "signal": criterion name, "peak": value,
"link": int or None, "links": [int], "t_end": s}``, plus ``"significance":
{joint: value}`` and ``"link_probability": [per link]`` where the detector
isolates by significance. ``peak`` is the
largest ``|signal|`` of the criterion that fired, over the event and the
joints that crossed (N m for ``residual``/``torque``, N m/s for ``rate``).
``links`` are the links the contact may be on, 0-based like
:func:`arcollide.robot.dynamics.point_jacobian` (link k is the body moved by
joint k), and ``link`` the most distal of them. With the detector file's
``[isolation] noise`` they are the links whose contact explains each joint's
residual change against its own noise (:mod:`arcollide.detect.isolation`;
``significance`` is each joint's change over its noise level). Without it,
``link`` is the highest joint whose residual changed by more than
``isolation_fraction`` of its threshold from just before the event (see
:func:`isolate_links`), else the highest joint over threshold, and ``links``
is that one link (Haddadin et al. 2017: the residual of joints past the
contact is zero, so the contact is on that link or beyond).

Drive saturation is reported in the same format with ``"signal":
"saturation"`` (:func:`arcollide.detect.saturation.saturation_events`): not
a detection, the stretch in which every criterion was suppressed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arcollide._columns import any_columns, max_columns, row_block
from arcollide.logs.saturation import episodes

# Rows per chunk when scanning (N, n) signals: keeps temporaries in cache.
_CHUNK = 1 << 16


@dataclass(frozen=True)
class ThresholdSeries:
    """A time-varying threshold ``base + slope * drive(t)``, evaluated lazily by rows.

    Attributes
    ----------
    base : ndarray, shape (n,)
        Constant part, signal unit.
    slope : ndarray, shape (n,)
        Rise per unit of drive, signal unit per rad/s^2.
    drive : ndarray, shape (N, n) or (N, 1)
        ``|target acceleration|`` (held), rad/s^2.
    """

    base: np.ndarray
    slope: np.ndarray
    drive: np.ndarray

    ndim = 2

    def rows(self, sl: slice) -> np.ndarray:
        """Threshold at the samples ``sl``, shape (len, n)."""
        return self.base + self.slope * self.drive[sl]

    def values(self) -> np.ndarray:
        """Threshold at every sample, (N, n)."""
        return self.rows(slice(None))


def threshold_rows(threshold: np.ndarray | ThresholdSeries, sl: slice) -> np.ndarray:
    """Rows ``sl`` of a threshold that is constant (n,), (N, n) or a ThresholdSeries."""
    if isinstance(threshold, ThresholdSeries):
        return threshold.rows(sl)
    return threshold if threshold.ndim == 1 else threshold[sl]


@dataclass(frozen=True)
class Criterion:
    """One detection criterion.

    Attributes
    ----------
    name : str
        ``"rate"``, ``"residual"`` or ``"torque"``.
    signal : ndarray, shape (N, n)
        The signal (N m/s or N m).
    threshold : ndarray (n,) or (N, n), or ThresholdSeries
        Positive threshold in the signal's unit (time-varying when 2-D).
    suppressed : ndarray of bool, shape (N,) or (N, n), optional
        Gate mask (``True`` = gate closed).
    closed_factor : float or ndarray, shape (n,)
        Threshold factor where the gate is closed, >= 1 (per joint);
        ``inf``: closed samples never count as over threshold.
    saturated : ndarray of bool, shape (N,), optional
        Drive saturation (:mod:`arcollide.detect.saturation`): samples that
        never count as over threshold, whatever the gate.
    """

    name: str
    signal: np.ndarray
    threshold: np.ndarray | ThresholdSeries
    suppressed: np.ndarray | None = None
    closed_factor: float | np.ndarray = float("inf")
    saturated: np.ndarray | None = None

    def _closed(self, sl: slice) -> np.ndarray:
        """Gate mask rows ``sl`` as (rows, n) or (rows, 1); needs ``suppressed``."""
        sup = self.suppressed[sl]
        return sup if sup.ndim == 2 else sup[:, None]

    def closed_scale(self, sl: slice, shape: tuple[int, int]) -> np.ndarray | None:
        """Divisor of ``|signal| / threshold`` on the samples ``sl``: the factor where closed, 1 elsewhere.

        None without a gate. With ``inf`` the quotient is 0 where closed.
        """
        if self.suppressed is None:
            return None
        return np.broadcast_to(np.where(self._closed(sl), self.closed_factor, 1.0), shape)

    def ratio(self, sl: slice = slice(None)) -> np.ndarray:
        """(rows, n) for the samples ``sl``: ``|signal|`` over the threshold in force there.

        The factor every threshold would have to grow by for the sample not
        to be over it (:meth:`over` is ``ratio > 1``); 0 where a hard gate is
        closed or a drive saturates, the closed factor applied where a soft
        gate is closed.
        """
        sig = np.abs(self.signal[sl])
        thr = threshold_rows(self.threshold, sl)
        if self.suppressed is None:
            out = sig / thr
        elif np.all(np.isinf(self.closed_factor)):
            out = np.where(self._closed(sl), 0.0, sig / thr)
        else:
            out = sig / (thr * self.closed_scale(sl, sig.shape))
        if self.saturated is not None:
            out[self.saturated[sl]] = 0.0
        return out

    def over(self, sl: slice = slice(None), threshold_block: np.ndarray | None = None) -> np.ndarray:
        """(rows, n) bool for the samples ``sl``: ``|signal| > threshold`` and not suppressed.

        ``threshold_block`` optionally gives a constant threshold already
        repeated over at least the chunk's rows (faster same-shape compare).
        """
        sig = np.abs(self.signal[sl])
        if threshold_block is not None:
            thr = threshold_block[: sig.shape[0]]
        else:
            thr = threshold_rows(self.threshold, sl)
        if self.suppressed is None:
            out = sig > thr
        elif np.all(np.isinf(self.closed_factor)):  # a hard gate: a mask, no arithmetic
            out = (sig > thr) & ~self._closed(sl)
        else:
            out = sig > thr * self.closed_scale(sl, sig.shape)
        if self.saturated is not None:
            out &= ~self.saturated[sl][:, None]
        return out


@dataclass(frozen=True)
class EventSpans:
    """Sample indices of the events of one log (all arrays (E,), int).

    ``start`` is the first sample over threshold of the first fired run,
    ``fire`` the sample at which it fired (debounce reached) and ``end`` the
    last sample over threshold of the last run merged into the event.
    """

    start: np.ndarray
    fire: np.ndarray
    end: np.ndarray

    def __len__(self) -> int:
        return int(self.fire.size)


def runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (inclusive) indices of the runs of ``True`` in a (N,) mask."""
    # one rule for runs of samples, in the log layer (which imports nothing of detect)
    return episodes(mask)


def find_events(
    t: np.ndarray, alarm: np.ndarray, debounce: int, refractory_s: float
) -> EventSpans:
    """Events from a (N,) alarm mask.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s.
    alarm : ndarray of bool, shape (N,)
        Samples with some criterion over threshold.
    debounce : int
        Minimum consecutive alarm samples for a run to fire, >= 1.
    refractory_s : float
        Fired runs whose gap (start of the next minus end of the previous) is
        below this many seconds form one event.

    Returns
    -------
    EventSpans
    """
    t = np.asarray(t, dtype=np.float64)
    starts, ends = runs(alarm)
    fired = (ends - starts + 1) >= debounce
    starts, ends = starts[fired], ends[fired]
    if starts.size == 0:
        empty = np.zeros(0, dtype=np.int64)
        return EventSpans(empty, empty, empty)
    new_event = np.concatenate(([True], (t[starts[1:]] - t[ends[:-1]]) >= refractory_s))
    first = np.flatnonzero(new_event)
    last = np.concatenate((first[1:] - 1, [starts.size - 1]))
    return EventSpans(start=starts[first], fire=starts[first] + debounce - 1, end=ends[last])


def alarm_mask(criteria: Sequence[Criterion]) -> np.ndarray:
    """(N,) alarm mask: some criterion has some joint over its threshold.

    Computed in row chunks, so no (N, n) temporaries are kept.
    """
    n_rows = criteria[0].signal.shape[0]
    alarm = np.zeros(n_rows, dtype=bool)
    blocks = [_constant_block(c, n_rows) for c in criteria]
    for s in range(0, n_rows, _CHUNK):
        sl = slice(s, min(n_rows, s + _CHUNK))
        part = alarm[sl]
        for c, block in zip(criteria, blocks):
            part |= any_columns(c.over(sl, block))
    return alarm


def over_masks(criteria: Sequence[Criterion]) -> list[np.ndarray]:
    """Each criterion's (N, n) bool :meth:`Criterion.over` of every sample, in row chunks.

    ``any_columns`` of their union is :func:`alarm_mask`; :func:`describe_events`
    takes them instead of comparing every event's samples again.
    """
    n_rows = criteria[0].signal.shape[0]
    masks = [np.empty(c.signal.shape, dtype=bool) for c in criteria]
    blocks = [_constant_block(c, n_rows) for c in criteria]
    for s in range(0, n_rows, _CHUNK):
        sl = slice(s, min(n_rows, s + _CHUNK))
        for c, block, mask in zip(criteria, blocks, masks):
            mask[sl] = c.over(sl, block)
    return masks


def alarm_of(masks: Sequence[np.ndarray]) -> np.ndarray:
    """(N,) alarm of :func:`over_masks`: some criterion has some joint over its threshold (= :func:`alarm_mask`)."""
    alarm = np.zeros(masks[0].shape[0], dtype=bool)
    for s in range(0, alarm.size, _CHUNK):
        part = alarm[s : s + _CHUNK]
        for mask in masks:
            part |= any_columns(mask[s : s + _CHUNK])
    return alarm


def _constant_block(c: Criterion, n_rows: int) -> np.ndarray | None:
    thr = c.threshold
    if isinstance(thr, np.ndarray) and thr.ndim == 1:
        return row_block(thr, min(n_rows, _CHUNK))
    return None


def exceedance(criteria: Sequence[Criterion]) -> np.ndarray:
    """(N,) largest ``|signal| / threshold`` over joints and criteria (threshold x the
    closed factor where the gate is closed: 0 there for a hard gate; 0 where a drive saturates).

    ``exceedance(c) > 1`` is :func:`alarm_mask` ``(c)``, and ``> m`` is the alarm
    with every threshold multiplied by ``m``: tuning can scan safety margins
    on one 1-D array instead of rerunning the criteria.
    """
    n_rows = criteria[0].signal.shape[0]
    out = np.zeros(n_rows)
    for s in range(0, n_rows, _CHUNK):
        sl = slice(s, min(n_rows, s + _CHUNK))
        part = out[sl]
        for c in criteria:
            ratio = np.abs(c.signal[sl]) / threshold_rows(c.threshold, sl)
            scale = c.closed_scale(sl, ratio.shape)
            if scale is not None:
                ratio = np.where(np.isinf(scale), 0.0, ratio / scale)
            if c.saturated is not None:
                ratio = np.where(c.saturated[sl][:, None], 0.0, ratio)
            np.maximum(part, max_columns(ratio), out=part)
    return out


def isolate_links(
    residual: np.ndarray,
    spans: EventSpans,
    window_end: np.ndarray,
    fraction: float,
    scale: np.ndarray | None = None,
) -> list[int | None]:
    """Isolation estimate per event: highest joint whose residual clearly moved.

    Parameters
    ----------
    residual : ndarray, shape (N, n)
        Observer residual r in N m (or, for the torque detector, its signal).
    spans : EventSpans
        The events.
    window_end : ndarray of int, shape (E,)
        Last sample (inclusive) looked at per event; the residual lags the
        rate, so this extends past the event end.
    fraction : float
        A joint counts when its residual change from the sample before the
        event exceeds ``fraction * scale_j``.
    scale : ndarray, shape (n,), optional
        Per-joint reference in N m (the residual thresholds); default (and
        for joints whose threshold is inf): the largest change over the
        joints of that event.

    Returns
    -------
    list of int or None
        0-based link index per event (contact on that link or beyond), None
        when no joint moved.
    """
    out: list[int | None] = []
    for start, stop in zip(spans.start, window_end):
        baseline = residual[max(start - 1, 0)]
        change = np.abs(residual[start : max(stop, start) + 1] - baseline).max(axis=0)
        ref = change.max() if scale is None else np.asarray(scale, dtype=np.float64)
        # a joint whose threshold is off (inf) is judged against the largest change instead
        ref = np.where(np.isfinite(ref), ref, change.max())
        moved = np.flatnonzero((change > fraction * ref) & (change > 0))
        out.append(int(moved[-1]) if moved.size else None)
    return out


def describe_events(
    t: np.ndarray,
    spans: EventSpans,
    criteria: Sequence[Criterion],
    joint_names: Sequence[str],
    links: Sequence[int | None],
    isolation: Sequence[dict] | None = None,
    over: Sequence[np.ndarray] | None = None,
) -> list[dict]:
    """Events in the one event format (module docstring), in time order.

    ``over``, when given, is :func:`over_masks` of ``criteria`` (the same
    events, without comparing their samples again).

    Where isolation found no joint whose residual moved clearly (``links[e]``
    None: typically a residual crossing from slowly growing model error), the
    link is the highest joint over threshold in the event, whose residual is
    non-zero by definition. ``isolation`` (from
    :func:`arcollide.detect.isolation.isolate_events`), when given, gives
    each event's link set and significance; without it the set is the one
    link.
    """
    events = []
    for e in range(len(spans)):
        fire, sl = spans.fire[e], slice(spans.start[e], spans.end[e] + 1)
        overs = [c.over(sl) for c in criteria] if over is None else [mask[sl] for mask in over]
        at_fire = fire - spans.start[e]
        # the criterion that fired: the first (in order) over threshold at
        # the firing sample, else the first that crossed in the event
        fired_by = next((i for i, o in enumerate(overs) if o[at_fire].any()), None)
        if fired_by is None:
            fired_by = next(i for i, o in enumerate(overs) if o.any())
        joints = np.zeros(len(joint_names), dtype=bool)
        for o in overs:
            joints |= o.any(axis=0)
        sig = np.abs(criteria[fired_by].signal[sl])
        peak = float(np.where(overs[fired_by], sig, 0.0).max())
        link = links[e] if links[e] is not None else int(np.flatnonzero(joints)[-1])
        event = {
            "t": float(t[fire]),
            "joints": [joint_names[j] for j in np.flatnonzero(joints)],
            "signal": criteria[fired_by].name,
            "peak": peak,
            "link": link,
            "links": [link],
            "t_end": float(t[spans.end[e]]),
        }
        if isolation is not None:
            event["links"] = [int(k) for k in isolation[e]["links"]]
            event["significance"] = {name: float(z) for name, z in zip(joint_names, isolation[e]["significance"])}
            event["link_probability"] = [float(p) for p in isolation[e]["probability"]]
        events.append(event)
    return events
