"""How a log was sampled, and its samples on the nominal period.

A recorder stamps each sample when it gets it, so the stamps of a log can
jitter in two ways that look alike in the steps between them:

* **uniform samples, jittered stamps**: the drives sample at exact periods
  and only the stamps are late or early (a recorder that stamps on arrival,
  a host that stalls now and then). The data advance by one period per
  sample whatever the stamps say, and the stamps' steps are wrong by their
  jitter: a 0.7 ms step after a late stamp holds a full period of motion.
* **jittered sampling**: the data are taken at the stamped instants (a
  poll loop that reads the state when it runs), so a short step holds less
  motion.

:func:`sampling` tells them apart from the log itself; on a log of the first
kind :func:`nominal_times` gives each sample its instant on the nominal
period, counting dropped samples, and :func:`on_time_base` hands a log to
the rest of arcollide on the time base chosen (``--time-base``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from arcollide._windows import ahead_min
from arcollide.errors import LogError

TIME_BASES = ("stamps", "nominal", "auto")
"""``stamps``: the log's own times; ``nominal``: :func:`nominal_times`; ``auto``: nominal where :func:`sampling` finds uniform samples."""

ON_TIME_WINDOW_S = 0.25
"""Look-ahead in s for an on-time stamp after each sample: longer than a recorder's backlog takes to clear
(8 ms late, worked off at 0.3 ms per sample, clears in about 30 ms at 1 kHz)."""
PHASE_BLOCK = 64
"""Samples per block of the stamps' phase on the period: few enough that a first period estimate off by
the median step's bias (2.3e-3 relative where late stamps make many short catch-up steps, as in the
realistic simulator) drifts 0.15 periods per block, many enough that the block's circular mean has
little noise (0.03 period at a jitter of 0.2 period)."""
PHASE_SMOOTH_BLOCKS = 15
"""Blocks (about 1 s at 1 kHz) over which the phase's wander (a clock slewing against the drives') is
followed by a running median."""
EARLY_QUANTILE = 1e-3
"""Quantile of the stamps' offsets from their counted periods taken for how early an on-time stamp gets."""
EARLY_EXTRA = 0.5
"""Share of that quantile's distance from the median offset allowed beyond it for stamps earlier still
(a Gaussian jitter's 0.1 % quantile is 3.1 standard deviations early: 4.6 allowed, passed by 2 in a
million). An early stamp beyond the allowance can put a dropped sample up to the window too late; a
stamp late by more than the allowance below a period, just before a dropped sample, is taken for the
dropped one (one sample off by a period)."""
EARLY_MARGIN = 0.05
"""The least allowance, periods."""
OUTLIER_SCALE = 3.0
"""Stamps further than this many robust standard deviations from the fitted grid (late ones) do not set it."""
REGULAR_JITTER = 1e-3
"""Stamps within this fraction of a period (rms) of the grid carry no jitter to speak of: 1 us at 1 kHz,
the resolution of a CSV written to microseconds."""
MAX_TEST_SAMPLES = 300_000
"""Samples the sampling test looks at (5 min at 1 kHz: thousands of times more than it needs)."""
DECIDED_SE = 0.1
"""Standard error of the followed share below which the test decides."""
DECIDED_BAND = 0.25
"""Largest distance of the followed share from 0 (uniform) or 1 (jittered) the test accepts."""
PLACE_WINDOW_S = ON_TIME_WINDOW_S
"""How far either side of where the stamps put a dropped sample the positions may move it, s: the stamps'
count is decided over their on-time look-ahead, so a drop they misplace (inside a backlog, or where a
stall and its catch-up straddle it) is within that of its place."""
PLACE_MARGIN = 10.0
"""How much better, in typical per-step changes of the per-period position step, the positions must fit
a dropped sample elsewhere before it is moved from where the stamps put it (at standstill they cannot
tell, and it stays)."""


def _running_median(x: np.ndarray, size: int) -> np.ndarray:
    """Median of the centred window ``[k - size // 2, k + (size - 1) // 2]``, the edges repeated outside
    (as ``scipy.ndimage.median_filter`` with mode "nearest"; for an even size the upper middle value)."""
    from numpy.lib.stride_tricks import sliding_window_view

    padded = np.concatenate([np.full(size // 2, x[0]), x, np.full((size - 1) // 2, x[-1])])
    windows = sliding_window_view(padded, size)
    return np.partition(windows, size // 2, axis=1)[:, size // 2]


def _block_phases(u: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray]:
    """Centre (sample index) and unwrapped circular-mean phase (periods) of each block of ``u``."""
    n = u.size
    first = np.arange(0, n, block)
    # the sum of exp(2 pi i u) as its real and imaginary parts: numpy's real cos and sin are
    # vectorized and its complex exp is not (3.5x on an hour of samples)
    turn = (2.0 * np.pi) * u
    angle = np.arctan2(np.add.reduceat(np.sin(turn), first), np.add.reduceat(np.cos(turn), first))
    lengths = np.diff(np.append(first, n))
    centres = first + (lengths - 1) / 2.0
    return centres, np.unwrap(angle) / (2.0 * np.pi)


def elapsed_periods(t: np.ndarray, period: float | None = None,
                    window_s: float = ON_TIME_WINDOW_S) -> np.ndarray:
    """Periods elapsed from the first sample to each sample, counting dropped ones.

    With ``u_k = (t_k - t_0) / period - k``, a dropped sample raises ``u``
    by one for every later sample, and jitter and late stamps move single
    values. Three steps:

    1. the period: the phase of ``u`` on the unit circle (``exp(2 pi i
       u)``), averaged over blocks of :data:`PHASE_BLOCK` samples, is blind
       to dropped samples (a whole period) and, unwrapped, drifts linearly
       when the period is off; its slope corrects the first estimate (the
       median step);
    2. the on-time level: the blocks' phase again, followed over
       :data:`PHASE_SMOOTH_BLOCKS` blocks by a running median; on-time
       stamps sit within half a period of it;
    3. the count: a stamp is never much earlier than the level and a late
       one is followed within ``window_s`` by one on time again, so the
       dropped samples before sample k are the minimum over the window ahead
       (:func:`ahead_min`) of ``u`` minus the level minus how early a
       stamp can be, rounded down. How early is first taken as half a
       period, then from the offsets seen (their
       :data:`EARLY_QUANTILE` quantile, and :data:`EARLY_EXTRA` beyond). Where a
       sample is dropped while the recorder works off a backlog, the stamps
       cannot say which sample of the backlog it was: the count rises at
       the backlog's first sample.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Strictly increasing stamps in s.
    period : float, optional
        First estimate of the period in s (default: the median step).
    window_s : float
        Look-ahead in s (see :data:`ON_TIME_WINDOW_S`).

    Returns
    -------
    ndarray of int64, shape (N,)
        0 for the first sample, strictly increasing by one per sample plus
        one per dropped sample.
    """
    t = np.asarray(t, dtype=np.float64)
    n = t.size
    index = np.arange(n, dtype=np.int64)
    if n < 2:
        return index
    period = float(np.median(np.diff(t))) if period is None else float(period)
    u = (t - t[0]) / period - index
    centres, phase = _block_phases(u, PHASE_BLOCK)
    if centres.size >= 2:
        slope = np.polyfit(centres, phase, 1)[0]
        period *= 1.0 + slope
        u = (t - t[0]) / period - index
        centres, phase = _block_phases(u, PHASE_BLOCK)
    level = _running_median(phase, min(PHASE_SMOOTH_BLOCKS, phase.size))
    offset = u - np.interp(index, centres, level)
    # both passes take the window minimum of the offset less a bound; rounding is monotone, so the
    # minimum less the bound is the bound's minimum to the bit and one window pass serves both
    ahead = ahead_min(offset, max(1, round(window_s / period)))  # a log slower than the window: one sample
    dropped = _dropped(ahead, -0.5)
    # Second pass with the lowest on-time offset seen, less a margin, as the bound: the sample before
    # a drop, if late by more than half a period, is then not taken for the dropped one early.
    early, middle = np.quantile(offset - dropped, [EARLY_QUANTILE, 0.5])
    bound = min(max(early - EARLY_EXTRA * (middle - early), -0.5), -EARLY_MARGIN)
    return index + _dropped(ahead, bound)


def _dropped(ahead: np.ndarray, bound: float) -> np.ndarray:
    """Dropped samples before each sample: stamps never earlier than ``bound`` periods, late ones soon on time.

    ``ahead`` is the offset's minimum over the look-ahead window (:func:`ahead_min`), periods.
    """
    dropped = np.floor(ahead - bound)
    # an early outlier can dip the count for the window before it: the count never falls
    return np.maximum.accumulate(dropped - dropped[0]).astype(np.int64)


def _move_gain(w: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Change of the summed squared step-to-step change of ``w`` when ``w[s]`` is halved, each ``s`` alone."""
    half = 0.5 * w[s]
    gain = np.zeros(s.size)
    left = s > 0
    if left.any():
        prev = w[s[left] - 1]
        gain[left] += np.sum((half[left] - prev) ** 2 - (w[s[left]] - prev) ** 2, axis=1)
    right = s < w.shape[0] - 1
    if right.any():
        nxt = w[s[right] + 1]
        gain[right] += np.sum((nxt - half[right]) ** 2 - (nxt - w[s[right]]) ** 2, axis=1)
    return gain


def place_dropped(counts: np.ndarray, q: np.ndarray, window: int) -> np.ndarray:
    """Periods elapsed, each single dropped sample moved to where the positions say it was.

    The stamps place a dropped sample only roughly where a recorder's stalls
    and catch-ups surround it (:func:`elapsed_periods`); the positions,
    sampled on the period, place it exactly wherever a joint moves: the step
    across a dropped sample holds two periods of motion. With ``w`` the
    position steps divided by the periods each spans, a drop is moved to the
    step within ``window`` steps either side where ``w`` then changes least
    from step to step (summed squares over joints), if that beats the
    stamps' place by :data:`PLACE_MARGIN` times the window's mean change per
    step, and only if the positions reject the stamps' place itself (else,
    as at standstill, it stays). Drops are taken in order, each given the
    places of the others; a step of three periods or more stays where it
    is, and no drop moves onto another.

    Parameters
    ----------
    counts : ndarray of int, shape (N,)
        Periods elapsed (:func:`elapsed_periods`).
    q : ndarray, shape (N, n)
        Joint positions in rad.
    window : int
        Steps either side of the stamps' place that are tried.

    Returns
    -------
    ndarray of int64, shape (N,)
        The counts, each single drop possibly moved; the total unchanged.
    """
    counts = np.array(counts, dtype=np.int64)
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 1:
        q = q[:, None]
    steps = np.diff(counts)
    drops = np.flatnonzero(steps == 2)
    if steps.size < 3 or q.shape[0] != counts.size or drops.size == 0:
        return counts
    w = np.diff(q, axis=0) / steps[:, None]
    last = steps.size - 1
    change = np.sum(np.diff(w, axis=0) ** 2, axis=1)  # between steps i and i + 1
    # each step's gain as a candidate, computed once; a move refreshes the few it touches
    gain = _move_gain(w, np.arange(steps.size))
    gain[steps != 1] = np.inf  # no drop moves onto another
    for a in drops.tolist():
        lo, hi = max(a - window, 0), min(a + window, last)
        wa = w[a].copy()
        w[a] = 2.0 * wa  # the stamps' place as one period; each candidate as two (halved) given that
        local = gain[lo:hi + 1].copy()
        near = np.array([i for i in (a - 1, a + 1) if lo <= i <= hi and steps[i] == 1], dtype=np.int64)
        if near.size:  # beside the stamps' place the two changes overlap: exact, with w[a] doubled
            local[near - lo] = _move_gain(w, near)
        best = int(np.argmin(local))
        a_lo, a_hi = max(a - 1, 0), min(a + 1, last)
        undo = np.sum(np.diff(w[a_lo:a_hi + 1], axis=0) ** 2) - np.sum(change[a_lo:a_hi])
        delta = undo + local[best]
        typical = float(np.mean(change[lo:hi])) if hi > lo else 0.0
        # the positions must reject the stamps' place itself (undo < 0), or a drop placed right could be
        # moved onto a later drop's true place where the joint moves faster
        if not (np.isfinite(delta) and undo < 0.0 and delta < 0.0 and delta < -PLACE_MARGIN * typical):
            w[a] = wa
            continue
        s = lo + best
        w[s] *= 0.5
        if s > a:
            counts[a + 1:s + 1] -= 1
        else:
            counts[s + 1:a + 1] += 1
        steps[a], steps[s] = 1, 2
        for i in (a - 1, a, s - 1, s):
            if 0 <= i < change.size:
                change[i] = np.sum((w[i + 1] - w[i]) ** 2)
        touched = np.unique(np.clip([a - 1, a, a + 1, s - 1, s, s + 1], 0, last))
        gain[touched] = np.where(steps[touched] == 1, _move_gain(w, touched), np.inf)
    return counts


def fit_grid(t: np.ndarray, counts: np.ndarray) -> tuple[float, float]:
    """Start and period of the grid ``start + period * counts`` that the on-time stamps sit on.

    Least squares, repeated without the stamps further than
    :data:`OUTLIER_SCALE` robust standard deviations from the last fit (late
    stamps would pull the start later).

    Parameters
    ----------
    t : ndarray, shape (N,)
        Stamps in s.
    counts : ndarray, shape (N,)
        Periods elapsed (:func:`elapsed_periods`).

    Returns
    -------
    start, period : float
        s, s.
    """
    t = np.asarray(t, dtype=np.float64)
    c = np.asarray(counts, dtype=np.float64)
    if t.size < 2:
        return float(t[0]), 0.0
    use = None  # every stamp, in the first round
    start = period = 0.0
    for _ in range(3):
        cu, tu = (c, t) if use is None else (c[use], t[use])
        # centred, so the normal equations stay well conditioned on long logs
        c_mean = cu.mean()
        t_mean = tu.mean()
        dc = cu - c_mean
        # numpy's own sums, not np.dot: BLAS splits a long dot product between its threads (OpenBLAS past
        # 10 000 values), so its last bits followed the thread count, and a dask worker's one BLAS
        # thread gave other nominal times than --jobs' processes
        period = float(np.sum(dc * (tu - t_mean)) / np.sum(dc * dc))
        start = float(t_mean - period * c_mean)
        res = t - (start + period * c)
        med = np.median(res)
        distance = np.abs(res - med)
        scale = 1.4826 * np.median(distance)
        keep = distance <= OUTLIER_SCALE * scale + 1e-12 * period
        if keep.sum() < 2 or (keep.all() if use is None else np.array_equal(keep, use)):
            break
        use = keep
    return start, period


def nominal_times(t: np.ndarray, q: np.ndarray | None = None) -> tuple[np.ndarray, float, np.ndarray]:
    """Each sample's instant on the nominal period: ``start + period * elapsed periods``.

    A gap of two periods (a dropped sample) stays two periods; a late stamp
    is put back on its period. With the positions, a sample dropped during a
    recorder's backlog is put where the positions say
    (:func:`place_dropped`), not at the backlog's first sample.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Strictly increasing stamps in s.
    q : ndarray, shape (N, n), optional
        Joint positions in rad, sampled on the nominal period.

    Returns
    -------
    times : ndarray, shape (N,)
        s; equal to ``t`` (to rounding) on a log whose stamps have no jitter.
    period : float
        Fitted period in s (:func:`fit_grid`).
    counts : ndarray of int64, shape (N,)
        Periods elapsed since the first sample (:func:`elapsed_periods`).
    """
    t = np.asarray(t, dtype=np.float64)
    if t.size < 2:
        return t.copy(), 0.0, elapsed_periods(t)
    step = float(np.median(np.diff(t)))  # elapsed_periods' first estimate of the period, found once
    counts = elapsed_periods(t, step)
    if q is not None:
        counts = place_dropped(counts, q, max(1, round(PLACE_WINDOW_S / step)))
    start, period = fit_grid(t, counts)
    return start + period * counts.astype(np.float64), period, counts


def _centred(z: np.ndarray) -> np.ndarray:
    """z minus its centred 5-sample mean along axis 0 (the edges repeated): removes what changes slowly
    (acceleration)."""
    padded = np.concatenate([z[:1], z[:1], z, z[-1:], z[-1:]], axis=0)
    mean = (padded[:-4] + padded[1:-3] + padded[2:-2] + padded[3:-1] + padded[4:]) / 5.0
    return z - mean


def followed_share(t: np.ndarray, q: np.ndarray, counts: np.ndarray) -> tuple[float, float, int]:
    """Share of the stamps' jitter that the positions follow, and its standard error.

    For three samples one period apart, sampled at the stamps, the second
    difference of the position is ``v (h_k+1 - h_k)`` plus the acceleration
    term ``a h^2``; sampled at exact periods, it is ``a T^2`` alone, whatever
    the steps ``h`` of the stamps say. The slope of the second difference
    against ``v (h_k+1 - h_k)``, pooled over joints (v from the central
    difference), is therefore 1 for jittered sampling and 0 for uniform
    samples with jittered stamps. Both sides are first freed of their slowly
    changing part (minus a centred 5-sample mean: the acceleration term), which
    leaves the slope as it is. Only triples whose 5-sample neighbourhood
    has no dropped sample are used.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Stamps in s.
    q : ndarray, shape (N, n)
        Positions in rad.
    counts : ndarray, shape (N,)
        Periods elapsed (:func:`elapsed_periods`).

    Returns
    -------
    share : float
        The slope (nan when nothing moves or the stamps do not jitter).
    se : float
        Its standard error (heteroscedasticity-robust; inf when undefined).
    triples : int
        Triples used.
    """
    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    if q.ndim == 1:
        q = q[:, None]
    if t.size < 7:
        return float("nan"), float("inf"), 0
    h = np.diff(t)
    unit = np.diff(counts) == 1
    y = q[2:] - 2.0 * q[1:-1] + q[:-2]
    v = (q[2:] - q[:-2]) / (h[1:] + h[:-1])[:, None]
    x = v * (h[1:] - h[:-1])[:, None]
    # a triple is usable when it and its two neighbours on each side are (the 5-sample mean spans them)
    good = np.concatenate([[False, False], unit[1:] & unit[:-1], [False, False]])
    ok = good[:-4] & good[1:-3] & good[2:-2] & good[3:-1] & good[4:]
    xf = _centred(x)[ok]
    yf = _centred(y)[ok]
    sxx = float(np.sum(xf * xf))
    if not sxx > 0:
        return float("nan"), float("inf"), int(ok.sum())
    share = float(np.sum(xf * yf) / sxx)
    resid = yf - share * xf
    se = float(np.sqrt(np.sum(xf * xf * resid * resid)) / sxx)
    return share, se, int(ok.sum())


def sampling(t: np.ndarray, q: np.ndarray) -> dict[str, Any]:
    """How the log was sampled: uniform samples with jittered stamps, or jittered sampling.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Strictly increasing stamps in s.
    q : ndarray, shape (N, n)
        Joint positions in rad.

    Returns
    -------
    dict
        ``kind``: ``uniform`` (samples at exact periods, stamps jitter: the
        positions follow at most a quarter of the stamp jitter),
        ``jittered`` (the samples follow the stamps, within a quarter),
        ``regular`` (stamps on the grid within :data:`REGULAR_JITTER` of a
        period: nothing to tell, and both time bases agree) or
        ``undetermined`` (too little motion or jitter, or in between);
        ``followed_share`` and ``followed_share_se`` (:func:`followed_share`),
        ``triples``; ``period_s`` (fitted), ``missing_samples`` (by the
        period count, :func:`elapsed_periods`), ``stamp_offset_std_s`` and
        ``stamp_offset_max_s`` (stamps minus their nominal times: rms and
        latest).
    """
    t = np.asarray(t, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    out: dict[str, Any] = {"kind": "undetermined", "followed_share": None, "followed_share_se": None,
                           "triples": 0, "period_s": None, "missing_samples": 0,
                           "stamp_offset_std_s": None, "stamp_offset_max_s": None}
    if t.size < 3:
        return out
    times, period, counts = nominal_times(t, q)
    offset = t - times
    spread = float(np.std(offset))
    out.update(period_s=period, missing_samples=int(counts[-1] - (t.size - 1)),
               stamp_offset_std_s=spread, stamp_offset_max_s=float(offset.max()))
    if spread <= REGULAR_JITTER * period:
        out["kind"] = "regular"
        return out
    m = min(t.size, MAX_TEST_SAMPLES)
    share, se, triples = followed_share(t[:m], q[:m], counts[:m])
    out["triples"] = triples
    if np.isfinite(share):
        out["followed_share"] = share
        out["followed_share_se"] = se
        if se <= DECIDED_SE:
            if abs(share) <= DECIDED_BAND:
                out["kind"] = "uniform"
            elif abs(share - 1.0) <= DECIDED_BAND:
                out["kind"] = "jittered"
    return out


def on_time_base(log, time_base: str):
    """The log with its times on ``time_base`` (``stamps``, ``nominal`` or ``auto``).

    ``nominal`` replaces the times by :func:`nominal_times`; ``auto`` does
    so where :func:`sampling` finds uniform samples and keeps the stamps
    otherwise, deciding on the first :data:`MAX_TEST_SAMPLES` samples (the
    test itself looks at no more; on an hour's log the period count of
    every sample would be 1 s more). The result's ``metadata["time_base"]``
    says which was used (and ``metadata["nominal_period_s"]`` the period).

    Parameters
    ----------
    log : JointLog
    time_base : str

    Returns
    -------
    JointLog

    Raises
    ------
    LogError
        Unknown time base.
    """
    if time_base not in TIME_BASES:
        raise LogError(f"unknown time base '{time_base}' (choose {', '.join(TIME_BASES)})")
    if time_base == "stamps":
        return log
    head = slice(0, MAX_TEST_SAMPLES)
    if time_base == "auto" and sampling(log.t[head], log.q[head])["kind"] != "uniform":
        return replace(log, metadata={**log.metadata, "time_base": "stamps"})
    times, period, _ = nominal_times(log.t, log.q)
    return replace(log, t=times, metadata={**log.metadata, "time_base": "nominal", "nominal_period_s": period})
