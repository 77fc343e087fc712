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
"link": int or None, "t_end": s}``. ``peak`` is the largest ``|signal|`` of
the criterion that fired, over the event and the joints that crossed (N m for
``residual``/``torque``, N m/s for ``rate``). ``link`` is the isolation
estimate, 0-based like :func:`arcollide.robot.dynamics.point_jacobian`: link k
is the body moved by joint k, and the contact is on link k or beyond
(Haddadin et al. 2017: the residual of joints past the contact is zero).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Criterion:
    """One detection criterion.

    Attributes
    ----------
    name : str
        ``"rate"``, ``"residual"`` or ``"torque"``.
    signal : ndarray, shape (N, n)
        The signal (N m/s or N m).
    threshold : ndarray, shape (n,) or (N, n)
        Positive threshold in the signal's unit.
    suppressed : ndarray of bool, shape (N,) or (N, n), optional
        Gate mask; ``True`` samples never count as over threshold.
    """

    name: str
    signal: np.ndarray
    threshold: np.ndarray
    suppressed: np.ndarray | None = None

    def over(self) -> np.ndarray:
        """(N, n) bool: ``|signal| > threshold`` and not suppressed."""
        over = np.abs(self.signal) > self.threshold
        if self.suppressed is not None:
            sup = self.suppressed if self.suppressed.ndim == 2 else self.suppressed[:, None]
            over &= ~sup
        return over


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
    m = np.asarray(mask, dtype=np.int8)
    d = np.diff(m, prepend=0, append=0)
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return starts, ends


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


def alarm_mask(criteria: Sequence[Criterion]) -> tuple[np.ndarray, list[np.ndarray]]:
    """(N,) alarm mask of several criteria, and each criterion's (N, n) over mask."""
    overs = [c.over() for c in criteria]
    alarm = np.zeros(overs[0].shape[0], dtype=bool)
    for o in overs:
        alarm |= o.any(axis=1)
    return alarm, overs


def _span_reduce(values: np.ndarray, spans_start: np.ndarray, spans_end: np.ndarray, ufunc) -> np.ndarray:
    """``ufunc.reduce`` of ``values`` (N, n) over each inclusive span, (E, n)."""
    n_rows = values.shape[0]
    padded = np.concatenate([values, values[-1:]], axis=0)
    idx = np.empty(2 * spans_start.size, dtype=np.int64)
    idx[0::2] = spans_start
    idx[1::2] = np.minimum(spans_end + 1, n_rows)
    return ufunc.reduceat(padded, idx, axis=0)[0::2]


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
        A joint counts when its residual change exceeds ``fraction * scale_j``.
    scale : ndarray, shape (n,), optional
        Per-joint reference in N m (the residual thresholds); default: the
        largest change over the joints of that event.

    Returns
    -------
    list of int or None
        0-based link index per event (contact on that link or beyond), None
        when no joint moved.
    """
    if len(spans) == 0:
        return []
    baseline = residual[np.maximum(spans.start - 1, 0)]
    hi = _span_reduce(residual, spans.start, window_end, np.maximum)
    lo = _span_reduce(residual, spans.start, window_end, np.minimum)
    change = np.maximum(np.abs(hi - baseline), np.abs(lo - baseline))
    if scale is None:
        ref = change.max(axis=1, keepdims=True)
    else:
        ref = np.broadcast_to(np.asarray(scale, dtype=np.float64), change.shape)
    moved = (change > fraction * ref) & (change > 0)
    out: list[int | None] = []
    for row in moved:
        idx = np.flatnonzero(row)
        out.append(int(idx[-1]) if idx.size else None)
    return out


def describe_events(
    t: np.ndarray,
    spans: EventSpans,
    criteria: Sequence[Criterion],
    overs: Sequence[np.ndarray],
    joint_names: Sequence[str],
    links: Sequence[int | None],
) -> list[dict]:
    """Events in the one event format (module docstring), in time order."""
    if len(spans) == 0:
        return []
    events = []
    crossed = [_span_reduce(o, spans.start, spans.end, np.logical_or) for o in overs]
    peaks = [
        _span_reduce(np.where(o, np.abs(c.signal), 0.0), spans.start, spans.end, np.maximum)
        for c, o in zip(criteria, overs)
    ]
    for e in range(len(spans)):
        fire = spans.fire[e]
        # the criterion that fired: the first (in order) over threshold at
        # the firing sample, else the first that crossed in the event
        fired_by = next((i for i, o in enumerate(overs) if o[fire].any()), None)
        if fired_by is None:
            fired_by = next(i for i, c in enumerate(crossed) if c[e].any())
        joints = np.zeros(len(joint_names), dtype=bool)
        for c in crossed:
            joints |= c[e]
        events.append(
            {
                "t": float(t[fire]),
                "joints": [joint_names[j] for j in np.flatnonzero(joints)],
                "signal": criteria[fired_by].name,
                "peak": float(peaks[fired_by][e].max()),
                "link": links[e],
                "t_end": float(t[spans.end[e]]),
            }
        )
    return events
