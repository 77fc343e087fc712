"""First-order filters on non-uniform time, exact per step, vectorized.

Everything here is a pure function of arrays: time ``t`` (N,) in seconds and
signals (N, n). Settings (gains, time constants) are arguments, so tuning can
rerun the filters for many candidates on cached model terms.

Discretization
--------------
Every filter in this package is the first-order system

    y'(t) = k (x(t) - y(t)),            k > 0 [1/s],

solved *exactly* over each actual sample interval ``[t_i, t_i+1]`` of length
``h_i`` (jitter and dropped samples included) under the stated assumption
that the input is linear inside the interval (first-order hold), going from
``x_start`` at ``t_i`` to ``x_end`` at ``t_i+1``. With ``a = exp(-k h)`` and
``x = k h``:

    y_i+1 = a y_i + w0 x_start + w1 x_end,
    w1 = 1 - (1 - a) / x,   w0 = (1 - a) - w1.

(``w1`` is computed from its Taylor series for small ``k h`` to avoid
cancellation.) The interval inputs may jump at samples (``x_end`` of one
interval need not equal ``x_start`` of the next), which the momentum observer
needs. The recursion ``y_i+1 = a_i y_i + b_i`` with variable ``a_i`` is solved
by :func:`linear_recurrence`: a compiled loop where the package was built with
it, otherwise a blocked scan (see there), never a Python loop.

Second-order low-pass
---------------------
The band-limited rate estimate low-passes with ``1 / (1 + s T)^2``, the
critically damped second-order system (two equal real poles ``k = 1/T``: no
overshoot, so an impact's rate pulse keeps one sign). As two first-order
stages,

    y1' = k (x - y1),    y2' = k (y1 - y2),    output y2,

it is solved exactly over each interval with the input linear in it, as the
first-order system. The first stage is the step above. The second stage's
response over ``[0, h]`` is that of its own start value, ``a y2_i``, plus
that of the first stage's start value, whose free motion
``y1_i exp(-k s)`` reaches y2 as ``k h exp(-k h) y1_i``, plus the input's
through the cascade's impulse response ``g(u) = k^2 u exp(-k u)``: with
``x(h - u) = x_end - (x_end - x_start) u / h``,

    int_0^h g(u) x(h - u) du = I1 x_end - I2 (x_end - x_start),
    I1 = int_0^h g(u) du       = 1 - a (1 + x)            = P(2, x),
    I2 = int_0^h g(u) u/h du   = (2/x) (1 - a (1 + x + x^2/2)) = (2/x) P(3, x),

(``P`` the regularized lower incomplete gamma function, ``x = k h``), so

    y2_i+1 = a y2_i + x a y1_i + v0 x_start + v1 x_end,
    v0 = I2,   v1 = I1 - I2.

A constant input ``X`` with ``y1 = y2 = X`` stays there (``a + x a + I1 =
1``). Both weights start as ``x^2`` (``v0 = x^2 (1/3 - x/4 + ...)``, ``v1 =
x^2 (1/6 - x/12 + ...)``) and come from those series for small ``k h``,
where the direct formulas cancel. The second stage is the same recursion
``y2_i+1 = a_i y2_i + b_i`` with ``b_i`` known once the first stage is, so it
runs on the same blocked scan.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from arcollide import _compiled

# the backward difference on the actual steps (sample 0 repeats sample 1) under the filters' name for it:
# one implementation, which the observer's velocity (arcollide.logs.velocity) takes too
from arcollide.logs.derivative import backward_difference as derivative  # noqa: F401

# exp(-36) is below double precision relative to 1: a step that decays the
# state by more than this forgets it entirely, so clipping the per-step decay
# here changes nothing and keeps the in-block exponents bounded.
_MAX_STEP_DECAY = 36.0
# In-block decay span (log units) aimed for: the scale factors exp(c) stay
# far inside double range (overflow is at ~709); rounding of c costs about
# span * eps relative, far below anything that matters.
_BLOCK_SPAN = 200.0
_OVERFLOW_SPAN = 700.0
_MIN_BLOCK = 16
_MAX_BLOCK = 8192
# Rows processed at once, to keep the temporaries in cache.
_CHUNK_ROWS = 1 << 14
# Below this k h the first-order-hold weight uses its Taylor series (the
# direct formula loses about 2 eps / (k h) relative).
_SERIES_BELOW = 1e-4
# Below this k h the second stage's weights use their Taylor series: the direct
# formulas lose about 6 eps / (k h)^2 relative, the series through (k h)^5
# leaves (k h)^6 / 2000 relative; both are about 1e-12 at 0.035.
_SERIES2_BELOW = 0.035
RATE_ORDERS = (1, 2)
"""Orders of the rate low-pass: ``1 / (1 + s T)`` or ``1 / (1 + s T)^2``."""


def _as_2d(x: np.ndarray) -> tuple[np.ndarray, bool]:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        return x[:, None], True
    return x, False


def _carry_scan(a: np.ndarray, b: np.ndarray, y0: np.ndarray) -> np.ndarray:
    """States ``c_j`` *before* block j of ``c_j+1 = a_j c_j + b_j``, ``c_0 = y0``.

    A doubling (Hillis-Steele) scan over the block-level coefficients:
    log2(nb) vectorized passes, products of numbers in [0, 1] only, so no
    overflow and nothing lost to underflow that matters.
    """
    nb = a.shape[0]
    A = a.copy()
    B = b.copy()
    shift = 1
    while shift < nb:
        # compose element j with element j - shift (both use the old A)
        B[shift:] = A[shift:] * B[:-shift] + B[shift:]
        A[shift:] = A[shift:] * A[:-shift]
        shift *= 2
    out = np.empty_like(b)
    out[0] = y0
    out[1:] = A[:-1] * y0 + B[:-1]
    return out


def _block_length(h: np.ndarray, k_max: float) -> int:
    # A strided sample of the steps is enough for a typical step length. A high quantile of the
    # nonzero steps, not the median: on a travel clock (presliding) most steps are ~0 at
    # standstill, and blocks sized on them overflow wherever the joint moves fast, falling back to
    # the per-sample loop.
    sample = h[:: max(1, h.size // 4096)]
    sample = sample[sample > 0]
    per_step = float(np.quantile(sample, 0.95)) * k_max if sample.size else 0.0
    if per_step <= 0.0:
        return _MAX_BLOCK
    return int(min(_MAX_BLOCK, max(_MIN_BLOCK, _BLOCK_SPAN / per_step)))


def _sequential(decay: np.ndarray, b: np.ndarray, y0: np.ndarray) -> np.ndarray:
    a = np.exp(-np.minimum(decay, _MAX_STEP_DECAY))
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    y = np.array(y0, dtype=np.float64)
    for i in range(out.shape[0]):
        y = a[i] * y + b[i]
        out[i] = y
    return out


def _compact_gains(k: np.ndarray) -> np.ndarray:
    """``k`` as (1,) when every column shares it, so per-step work is 1-D."""
    return k[:1] if np.all(k == k[0]) else k


class _Scan:
    """Chunked solver of ``y_i = exp(-k h_i) y_i-1 + b_i`` (see linear_recurrence).

    The decay of step i in column j is ``k_j h_i``: one time grid for every
    column, so in-block cumulative decays are ``k_j * cumsum(h)`` (a 1-D
    scan) and columns sharing one k share their scale factors.
    """

    def __init__(self, n: int, k: np.ndarray, block: int, y0: np.ndarray | float) -> None:
        self.k = _compact_gains(np.broadcast_to(np.asarray(k, dtype=np.float64), (n,)))
        self.block = block
        self.rows = block * max(1, _CHUNK_ROWS // block)
        self.y = np.broadcast_to(np.asarray(y0, dtype=np.float64), (n,)).copy()

    def step(self, h: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Advance over ``len(b)`` (at most ``self.rows``) steps of lengths ``h`` [s].

        ``out`` (contiguous, shape of ``b``), when given, receives the states
        (saves a copy) and is returned.
        """
        kernel = _compiled.recurrences()
        if kernel is not None:
            return self._step_compiled(kernel, h, b, out)
        m, n = b.shape
        length = self.block
        nb = -(-m // length)
        pad = nb * length - m
        if pad:
            h = np.concatenate([h, np.zeros(pad)])
            b = np.concatenate([b, np.zeros((pad, n))])
        elapsed = np.cumsum(h.reshape(nb, length), axis=1)
        c = elapsed[:, :, None] * self.k  # in-block cumulative decay
        span = c[:, -1, :]
        bad = np.flatnonzero(span.max(axis=1) > _OVERFLOW_SPAN)
        if bad.size:
            span = np.broadcast_to(span, (nb, n)).copy()
            c[bad] = 0.0  # solved below by a loop
        scale = np.exp(c)  # 1 / prod(a) inside the block
        if out is not None and not pad and out.flags.c_contiguous:
            y = np.multiply(b.reshape(nb, length, n), scale, out=out.reshape(nb, length, n))
        else:
            y = b.reshape(nb, length, n) * scale
        np.cumsum(y, axis=1, out=y)
        # y_l = (carry + cumsum_l) / scale_l: the block's zero-start end state
        # feeds the carry scan, then one add and one divide finish the block
        local_end = y[:, -1, :] / scale[:, -1, :]
        for j in bad:
            # several long gaps in one block: exp(c) would overflow
            hj = h.reshape(nb, length)[j][:, None] * self.k
            y[j] = _sequential(hj, b.reshape(nb, length, n)[j], np.zeros(n))
            local_end[j] = y[j, -1]
            span[j] = np.minimum(hj, _MAX_STEP_DECAY).sum(axis=0)
        with np.errstate(under="ignore"):
            if nb > 1:
                carry = _carry_scan(np.broadcast_to(np.exp(-span), (nb, n)), local_end, self.y)
            else:
                carry = self.y[None, :]
            for j in bad:
                hj = h.reshape(nb, length)[j][:, None] * self.k
                y[j] += carry[j] * np.exp(-np.cumsum(np.minimum(hj, _MAX_STEP_DECAY), axis=0))
        if bad.size:
            good = np.ones(nb, dtype=bool)
            good[bad] = False
            y[good] += carry[good, None, :]
            y[good] /= scale[good]
        else:
            y += carry[:, None, :]
            y /= scale
        states = y.reshape(nb * length, n)[:m]
        self.y = states[-1].copy()
        if out is not None and not np.shares_memory(states, out):
            out[...] = states
            return out
        return states

    def _step_compiled(self, kernel, h: np.ndarray, b: np.ndarray, out: np.ndarray | None) -> np.ndarray:
        """:meth:`step` by the compiled sequential loop: exact per step, as :func:`_sequential`."""
        a = np.exp(-np.minimum(h[:, None] * self.k, _MAX_STEP_DECAY))
        b = np.ascontiguousarray(b, dtype=np.float64)
        if out is None or not out.flags.c_contiguous or out.shape != b.shape:
            target = np.empty(b.shape)
        else:
            target = out
        kernel.linear(a, b, self.y, target)
        if out is not None and target is not out:
            out[...] = target
            return out
        return target


def linear_recurrence(
    t: np.ndarray, k: np.ndarray | float, b: np.ndarray, y0: np.ndarray | float = 0.0
) -> np.ndarray:
    """Solve ``y_i+1 = exp(-k h_i) y_i + b_i`` on the steps ``h = diff(t)``.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s (any spacing).
    k : float or ndarray, shape (n,)
        Decay rate per column in 1/s, >= 0.
    b : ndarray, shape (N-1, n)
        Per-step input, any unit U.
    y0 : float or ndarray, shape (n,)
        State at ``t[0]``, unit U.

    Returns
    -------
    ndarray, shape (N-1, n)
        ``y_1 .. y_N-1`` in unit U.

    Notes
    -----
    Where the package was built with its compiled recurrences
    (:mod:`arcollide._compiled`), a plain loop over the samples in C, exact
    per step (one rounding each). Otherwise a blocked scan, no Python loop
    per sample, equal to the loop to a few units in the last place of the
    signal's scale. Inside a block the solution from
    a zero start is ``y_l = exp(-c_l) * cumsum(b_i exp(c_i))`` with ``c`` the
    in-block cumulative decay ``k * (elapsed time)``; blocks are sized so
    ``c`` spans about 200 log units (well inside double range; rounding of
    ``c`` costs ~span*eps relative, so the error stays a few eps times the
    signal's own scale, independent of the log length). Block start states
    come from a doubling scan over blocks and ``y += exp(-c) * carry``. A
    block whose span would overflow (long gaps) is solved by a plain loop.
    Work is done in chunks of rows so the temporaries stay in cache.
    """
    t = np.asarray(t, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return _recurrence(np.diff(t), k, b, y0, np.empty(b.shape))


def _recurrence(h: np.ndarray, k, b: np.ndarray, y0, out: np.ndarray) -> np.ndarray:
    """:func:`linear_recurrence` on the steps ``h`` (N-1,), into ``out`` (shape of ``b``, any strides)."""
    m, n = b.shape
    k = np.broadcast_to(np.asarray(k, dtype=np.float64), (n,))
    scan = _Scan(n, k, _block_length(h, float(k.max())), y0)
    for s in range(0, m, scan.rows):
        e = min(m, s + scan.rows)
        out[s:e] = scan.step(h[s:e], b[s:e])
    return out


def _hold_weights(h: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First-order-hold weights (1 - a, w0, w1) for steps ``h`` (C,) and poles ``k``.

    Shapes are (C, len(k)); pass ``k`` compacted (see ``_compact_gains``) so
    columns sharing a pole share the work.
    """
    kh = h[:, None] * k
    one_minus_a = -np.expm1(-kh)
    w1 = one_minus_a / kh
    np.subtract(1.0, w1, out=w1)
    if kh.min() < _SERIES_BELOW:
        small = kh < _SERIES_BELOW
        x = kh[small]
        w1[small] = x * (0.5 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x / 120.0)))
    w0 = one_minus_a - w1
    return one_minus_a, w0, w1


def _second_stage_weights(h: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Second-stage weights ``(x a, v0, v1)`` of the critically damped step (module docstring).

    ``h`` (C,) steps in s, ``k`` the compacted poles in 1/s; shapes (C, len(k)).
    """
    kh = h[:, None] * k
    a = np.exp(-kh)
    one_minus_a = -np.expm1(-kh)
    with np.errstate(divide="ignore", invalid="ignore"):
        i1 = one_minus_a - kh * a
        v0 = (2.0 / kh) * (one_minus_a - a * kh * (1.0 + 0.5 * kh))
    v1 = i1 - v0
    if kh.min() < _SERIES2_BELOW:
        small = kh < _SERIES2_BELOW
        x = kh[small]
        x2 = x * x
        # P(2, x) - (2/x) P(3, x) and (2/x) P(3, x): x^2 sum (-x)^j / (j! (j + 2)) and x^2 sum (-x)^j / (j! (j + 3))
        v0[small] = x2 * (1 / 3 - x * (1 / 4 - x * (1 / 10 - x * (1 / 36 - x * (1 / 168 - x / 960)))))
        v1[small] = x2 * (1 / 6 - x * (1 / 12 - x * (1 / 40 - x * (1 / 180 - x * (1 / 1008 - x / 6720)))))
    return kh * a, v0, v1


def second_order_lowpass(
    t: np.ndarray, x: np.ndarray, time_constant: np.ndarray | float, y0: np.ndarray | float | None = None
) -> np.ndarray:
    """Critically damped low-pass ``1 / (1 + s T)^2`` of a sampled signal, exact for linear interpolation.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s, strictly increasing (any spacing).
    x : ndarray, shape (N, n) or (N,)
        Input, unit U, taken as linear between samples.
    time_constant : float or ndarray, shape (n,)
        T of each of the two poles in s, >= 0; columns with T = 0 are
        returned unchanged (no filter).
    y0 : float or ndarray, optional
        Initial output, both stages settled there; default ``x[0]``.

    Returns
    -------
    ndarray, same shape as ``x``
        Filtered signal, unit U.

    Notes
    -----
    Two first-order stages solved exactly per interval (module docstring,
    Second-order low-pass); each is a blocked scan, no loop per sample.
    """
    x2, squeeze = _as_2d(x)
    n = x2.shape[1]
    tc = np.broadcast_to(np.asarray(time_constant, dtype=np.float64), (n,))
    if np.any(tc < 0) or not np.all(np.isfinite(tc)):
        raise ValueError(f"time constant must be finite and >= 0, got {tc}")
    if np.all(tc == 0.0):
        return np.array(x, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    k = 1.0 / np.where(tc > 0.0, tc, 1.0)
    start = np.broadcast_to(np.asarray(x2[0] if y0 is None else y0, dtype=np.float64), (n,))
    y1 = first_order_lowpass_segments(t, x2[:-1], x2[1:], k, start)
    out = np.empty((t.size, n))
    out[0] = start
    if t.size > 1:
        h = np.diff(t)
        scan = _Scan(n, k, _block_length(h, float(k.max())), start)
        for s in range(0, h.size, scan.rows):
            e = min(h.size, s + scan.rows)
            c1, v0, v1 = _second_stage_weights(h[s:e], scan.k)
            b = c1 * y1[s:e]
            b += v0 * x2[s:e]
            b += v1 * x2[s + 1 : e + 1]
            out[s + 1 : e + 1] = scan.step(h[s:e], b)
    if np.any(tc == 0.0):
        out[:, tc == 0.0] = x2[:, tc == 0.0]
    return out[:, 0] if squeeze else out


def first_order_lowpass_segments(
    t: np.ndarray,
    x_start: np.ndarray,
    x_end: np.ndarray,
    k: np.ndarray | float,
    y0: np.ndarray | float = 0.0,
) -> np.ndarray:
    """Exact response of ``y' = k (x - y)`` to an input linear in each interval.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s, strictly increasing (any spacing).
    x_start, x_end : ndarray, shape (N-1, n) or (N-1,)
        Input at the start and at the end of each interval ``[t_i, t_i+1]``,
        unit U; the input is linear in between and may jump at samples.
    k : float or ndarray, shape (n,)
        Filter pole (bandwidth) in 1/s, > 0; per column.
    y0 : float or ndarray, shape (n,)
        Output at ``t[0]``, unit U.

    Returns
    -------
    ndarray, shape (N, n) or (N,)
        Output at every sample, unit U (``y[0] = y0``).
    """
    t = np.asarray(t, dtype=np.float64)
    x_start, squeeze = _as_2d(x_start)
    x_end, _ = _as_2d(x_end)
    n = x_start.shape[1]
    k = np.broadcast_to(np.asarray(k, dtype=np.float64), (n,))
    h = np.diff(t)
    out = np.empty((t.size, n))
    out[0] = y0
    if t.size > 1:
        scan = _Scan(n, k, _block_length(h, float(k.max())), out[0])
        for s in range(0, h.size, scan.rows):
            e = min(h.size, s + scan.rows)
            _, w0, w1 = _hold_weights(h[s:e], scan.k)
            b = w0 * x_start[s:e]
            b += w1 * x_end[s:e]
            out[s + 1 : e + 1] = scan.step(h[s:e], b)
    return out[:, 0] if squeeze else out


def first_order_lowpass(
    t: np.ndarray, x: np.ndarray, time_constant: np.ndarray | float, y0: np.ndarray | float | None = None
) -> np.ndarray:
    """Low-pass ``1 / (1 + s T)`` of a sampled signal, exact for linear interpolation.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s.
    x : ndarray, shape (N, n) or (N,)
        Input, unit U, taken as linear between samples.
    time_constant : float or ndarray, shape (n,)
        T in s, >= 0; columns with T = 0 are returned unchanged (no filter).
    y0 : float or ndarray, optional
        Initial output; default ``x[0]`` (start settled, no start transient).

    Returns
    -------
    ndarray, same shape as ``x``
        Filtered signal, unit U.
    """
    x2, squeeze = _as_2d(x)
    n = x2.shape[1]
    tc = np.broadcast_to(np.asarray(time_constant, dtype=np.float64), (n,))
    if np.any(tc < 0) or not np.all(np.isfinite(tc)):
        raise ValueError(f"time constant must be finite and >= 0, got {tc}")
    if np.all(tc == 0.0):
        return np.array(x, dtype=np.float64)
    k = 1.0 / np.where(tc > 0.0, tc, 1.0)
    start = x2[0] if y0 is None else y0
    y = first_order_lowpass_segments(t, x2[:-1], x2[1:], k, start)
    if np.any(tc == 0.0):
        y[:, tc == 0.0] = x2[:, tc == 0.0]
    return y[:, 0] if squeeze else y


def lowpass_or_same(t: np.ndarray, x: np.ndarray, time_constant: float) -> np.ndarray:
    """:func:`first_order_lowpass` of ``x``, or ``x`` itself (no copy) when T = 0.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    x : ndarray, shape (N, n) or (N,)
        Input, unit U.
    time_constant : float
        T in s, >= 0.

    Returns
    -------
    ndarray, same shape as ``x``
        Unit U.
    """
    return first_order_lowpass(t, x, time_constant) if time_constant > 0 else np.asarray(x)


def observer_input(
    tau_m: np.ndarray, tau_f: np.ndarray, coriolis_t: np.ndarray, gravity: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """``u = tau_m - tau_F + C^T(q, dq) dq - g(q)``, the model part of ``dp/dt``.

    All arguments and the result are (N, n) arrays in N m; ``out``, when
    given, is written and returned (arcollide.detect.inputs fills ``u`` a
    block at a time).
    """
    if not all(np.shape(a) == np.shape(tau_m) and np.ndim(a) == 2 for a in (tau_f, coriolis_t, gravity)):
        u = np.subtract(tau_m, tau_f, out=out)
        u += coriolis_t
        u -= gravity
        return u
    u = np.empty(np.shape(tau_m)) if out is None else out
    # a block of rows at a time, in cache: one pass over memory, not three
    for s in range(0, u.shape[0], _CHUNK_ROWS):
        block = u[s : s + _CHUNK_ROWS]
        np.subtract(tau_m[s : s + _CHUNK_ROWS], tau_f[s : s + _CHUNK_ROWS], out=block)
        block += coriolis_t[s : s + _CHUNK_ROWS]
        block -= gravity[s : s + _CHUNK_ROWS]
    return u


def _rate_specs(n: int, rate_filters) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """(filtered columns, poles 1/T in 1/s, order) of each (time constant, order) of ``rate_filters``."""
    out = []
    for time_constant, order in rate_filters:
        tc = np.broadcast_to(np.asarray(time_constant, dtype=np.float64), (n,))
        if np.any(tc < 0) or not np.all(np.isfinite(tc)):
            raise ValueError(f"time constant must be finite and >= 0, got {tc}")
        if order not in RATE_ORDERS:
            raise ValueError(f"rate low-pass order must be one of {RATE_ORDERS}, got {order!r}")
        filtered = tc > 0.0
        out.append((filtered, 1.0 / np.where(filtered, tc, 1.0), int(order)))
    return out


def _observer_chunks(t, p, u, gains, rate_filters, r0, out=None):
    """Observer and, for each ``(time constant, order)`` of ``rate_filters``, the filtered rate.

    Chunk by chunk over the log: one pass over the data keeps every
    temporary in cache (the momentum difference, the observer step, the raw
    rate and its low-passes, every filter of the list fed by the same raw
    rate). Returns ``(r, [rate, ...])``.
    """
    t = np.asarray(t, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    n = p.shape[1]
    gains = np.broadcast_to(np.asarray(gains, dtype=np.float64), (n,))
    specs = _rate_specs(n, rate_filters)
    if out is not None:
        # caller's buffers (tuning reruns the filters many times: reusing
        # memory saves the page faults of fresh arrays)
        r, *rates = out
        if len(rates) != len(specs) or any(
            a is None or a.shape != (t.size, n) or not a.flags.c_contiguous for a in (r, *rates)
        ):
            raise ValueError(f"out buffers must be C-contiguous arrays of shape {(t.size, n)}")
    else:
        r = np.empty((t.size, n))
        rates = [np.empty((t.size, n)) for _ in specs]
    for rate in rates:
        rate[0] = 0.0
    r[0] = r0
    if t.size < 2:
        return r, rates
    h = np.diff(t)
    k_max = float(gains.max())
    for filtered, k_lp, _ in specs:
        if filtered.any():
            k_max = max(k_max, float(k_lp[filtered].max()))
    # one block length for every scan (the fastest pole sets it), so a chunk
    # of the observer is exactly one call of each low-pass scan
    block = _block_length(h, k_max)
    # a shared gain multiplies as a scalar (a per-joint row broadcasts slowly)
    gain_factor = float(gains[0]) if np.all(gains == gains[0]) else gains
    obs = _Scan(n, gains, block, r[0])
    # per filter: the first stage's scan, the second stage's (order 2) and the first stage's last state
    stages = [[_Scan(n, k_lp, block, 0.0), _Scan(n, k_lp, block, 0.0) if order == 2 else None, np.zeros(n)]
              for _, k_lp, order in specs]
    # a second-order filter's first stage is the first-order filter of the same T: where the list has
    # both (tune asks for every T in both orders), the second reads the first's output (the same numbers)
    first_stage = {}
    for i, (filtered, k_lp, order) in enumerate(specs):
        if order == 2:
            first_stage[i] = next((j for j, (f1, k1, o1) in enumerate(specs)
                                   if o1 == 1 and np.array_equal(f1, filtered) and np.array_equal(k1, k_lp)), None)
    sequence = sorted(range(len(specs)), key=lambda i: specs[i][2])  # first orders first
    raw_prev = np.zeros(n)
    for s in range(0, h.size, obs.rows):
        e = min(h.size, s + obs.rows)
        hc = h[s:e]
        dpdt = p[s + 1 : e + 1] - p[s:e]
        dpdt /= hc[:, None]
        u0 = u[s:e]
        u1 = u[s + 1 : e + 1]
        one_minus_a, w0, w1 = _hold_weights(hc, obs.k)
        # interval mean of the disturbance estimate, tau_raw = dp/h - (u0 + u1)/2;
        # with w0 + w1 = 1 - a the observer input w0 (dp/h - u0) + w1 (dp/h - u1)
        # is (1 - a) tau_raw + (w1 - w0)/2 (u0 - u1)
        tau_raw = u0 + u1
        tau_raw *= -0.5
        tau_raw += dpdt
        du = u0 - u1
        du *= 0.5 * (w1 - w0)
        b = one_minus_a * tau_raw
        b += du
        r_c = obs.step(hc, b, out=r[s + 1 : e + 1])
        if not specs:
            continue
        # raw rate at the samples ending each interval: K (tau_raw - r)
        raw = tau_raw
        raw -= r_c
        raw *= gain_factor
        for i in sequence:
            (filtered, _, order), stage, rate = specs[i], stages[i], rates[i]
            dest = rate[s + 1 : e + 1]
            if not filtered.any():
                dest[...] = raw
                continue
            lp, lp2, y1_prev = stage
            shared = first_stage.get(i)
            if shared is None:
                _, v0, v1 = _hold_weights(hc, lp.k)
                # first-order-hold input of the low-pass: v0 raw_(i-1) + v1 raw_i
                b_lp = v1 * raw
                b_lp[1:] += v0[1:] * raw[:-1]
                b_lp[0] += v0[0] * raw_prev
            if order == 1:
                y = lp.step(hc, b_lp, out=dest)
            else:
                # (its unfiltered columns hold the raw rate there: they are overwritten below all the same)
                y1 = lp.step(hc, b_lp) if shared is None else rates[shared][s + 1 : e + 1]
                # second stage: x a y1_(i-1) + v0 raw_(i-1) + v1 raw_i (module docstring)
                c1, x0w, x1w = _second_stage_weights(hc, lp2.k)
                b2 = x1w * raw
                b2[1:] += x0w[1:] * raw[:-1]
                b2[0] += x0w[0] * raw_prev
                b2[1:] += c1[1:] * y1[:-1]
                b2[0] += c1[0] * y1_prev
                stage[2] = y1[-1].copy()
                y = lp2.step(hc, b2, out=dest)
            if not filtered.all():
                y[:, ~filtered] = raw[:, ~filtered]
        raw_prev = raw[-1].copy()
    return r, rates


def momentum_observer(
    t: np.ndarray, p: np.ndarray, u: np.ndarray, gains: np.ndarray | float, r0: np.ndarray | float = 0.0
) -> np.ndarray:
    """Momentum-observer residual r, exact per (non-uniform) step.

    ``r = K [p(t) - p(0) - int_0^t (u + r) ds]``, i.e. ``r' = K (p' - u - r)``
    (docs/method.md, Momentum observer), with ``u`` from :func:`observer_input`.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s.
    p : ndarray, shape (N, n)
        Generalized momentum ``M(q) dq`` in N m s (kg m^2/s).
    u : ndarray, shape (N, n)
        ``tau_m - tau_F + C^T dq - g`` in N m.
    gains : float or ndarray, shape (n,)
        Observer gains K_O in 1/s, > 0.
    r0 : float or ndarray, shape (n,)
        Residual at ``t[0]``, N m (0: the observer starts at rest).

    Returns
    -------
    ndarray, shape (N, n)
        r in N m, the external joint torque seen through ``K/(s + K)``.

    Notes
    -----
    Between samples p and u are taken as linear (first-order hold). Then
    ``p'`` is the constant ``(p_i+1 - p_i)/h`` on the interval and the
    disturbance estimate ``d = p' - u`` is linear on it, so the integral
    equation is solved exactly on each step by the first-order-hold
    recursion of this module with ``x_start = dp/h - u_i`` and
    ``x_end = dp/h - u_i+1``. Because p enters through its difference over
    the step, the observer needs no acceleration and no differentiated
    velocity (the momentum form).
    """
    r, _ = _observer_chunks(t, p, u, gains, (), r0)
    return r


def observer_and_rate(
    t: np.ndarray,
    p: np.ndarray,
    u: np.ndarray,
    gains: np.ndarray | float,
    time_constant: np.ndarray | float,
    r0: np.ndarray | float = 0.0,
    out: tuple[np.ndarray, np.ndarray] | None = None,
    order: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Residual r and filtered rate residual r' in one pass (see the two functions).

    Parameters are those of :func:`momentum_observer` and
    :func:`rate_residual`; ``out`` optionally gives two C-contiguous (N, n)
    buffers to fill (reused across calls by tuning). Returns ``(r, rate)``,
    both (N, n), in N m and N m/s; identical to calling the two separately,
    about twice as fast.
    """
    r, rates = _observer_chunks(t, p, u, gains, [(time_constant, order)], r0, out=out)
    return r, rates[0]


def observer_and_rates(
    t: np.ndarray,
    p: np.ndarray,
    u: np.ndarray,
    gains: np.ndarray | float,
    rate_filters: Sequence[tuple[np.ndarray | float, int]],
    r0: np.ndarray | float = 0.0,
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Residual r and the rate residual through each of several low-passes, in one pass.

    Parameters
    ----------
    t, p, u, gains, r0
        As for :func:`momentum_observer`.
    rate_filters : sequence of (time constant, order)
        Time constant T in s (float or (n,) per joint, >= 0, 0: none) and
        order (1: ``1/(1 + sT)``, 2: ``1/(1 + sT)^2``) of each low-pass.

    Returns
    -------
    r : ndarray, shape (N, n)
        N m.
    rates : list of ndarray, shape (N, n)
        N m/s, one per filter, each identical to :func:`observer_and_rate`
        with that filter; the observer and the raw rate are computed once.
    """
    return _observer_chunks(t, p, u, gains, list(rate_filters), r0)


def raw_disturbance(t: np.ndarray, p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Unfiltered disturbance estimate ``tau_raw = dp/dt - u`` per sample.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s.
    p : ndarray, shape (N, n)
        Generalized momentum in N m s.
    u : ndarray, shape (N, n)
        Observer input (see :func:`observer_input`) in N m.

    Returns
    -------
    ndarray, shape (N, n)
        At sample i >= 1 the mean of ``p' - u`` over the interval that ends
        there, ``(p_i - p_i-1)/h_i - (u_i-1 + u_i)/2`` in N m (momentum
        difference over the actual step); sample 0 is 0 (no interval).
    """
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros_like(u, dtype=np.float64)
    if t.size < 2:
        return out
    h = np.diff(t)[:, None]
    out[1:] = np.diff(p, axis=0) / h - 0.5 * (u[:-1] + u[1:])
    return out


def rate_residual(
    t: np.ndarray,
    p: np.ndarray,
    u: np.ndarray,
    r: np.ndarray,
    gains: np.ndarray | float,
    time_constant: np.ndarray | float,
    order: int = 1,
) -> np.ndarray:
    """Change rate of the residual, ``r' = K (tau_raw - r)``, low-passed by ``1/(1+sT)`` (or its square).

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times in s.
    p, u : ndarray, shape (N, n)
        Momentum (N m s) and observer input (N m), as for the observer.
    r : ndarray, shape (N, n)
        Residual from :func:`momentum_observer` with the same gains, N m.
    gains : float or ndarray, shape (n,)
        K_O in 1/s.
    time_constant : float or ndarray, shape (n,)
        T of the extra low-pass in s, >= 0 (0: none).
    order : int
        1: the low-pass ``1/(1 + s T)``; 2: the critically damped
        ``1/(1 + s T)^2`` (the band-limited rate estimate).

    Returns
    -------
    ndarray, shape (N, n)
        Filtered r' in N m/s: tau_ext through the band-pass
        ``s K / ((s + K)(1 + s T)^order)``.

    Notes
    -----
    The raw rate at sample i >= 1 is ``K (tau_raw_i - r_i)`` with ``tau_raw``
    from :func:`raw_disturbance` (interval mean of ``p' - u`` over the step
    ending at i); at sample 0 it is 0 (the observer starts at rest). It is
    then low-passed by the first-order-hold exact step with pole ``1/T``
    (the rate taken as linear between samples), starting from 0, or by the
    two-stage exact step of :func:`second_order_lowpass`.
    """
    n = np.asarray(p).shape[1]
    gains = np.broadcast_to(np.asarray(gains, dtype=np.float64), (n,))
    raw = gains * (raw_disturbance(t, p, u) - r)
    raw[0] = 0.0
    if order not in RATE_ORDERS:
        raise ValueError(f"rate low-pass order must be one of {RATE_ORDERS}, got {order!r}")
    lowpass = first_order_lowpass if order == 1 else second_order_lowpass
    return lowpass(t, raw, time_constant, y0=0.0)


def presliding_state(q: np.ndarray, distance: np.ndarray | float, s0: np.ndarray | float = 0.0,
                     stuck: np.ndarray | None = None, stuck_step: np.ndarray | None = None) -> np.ndarray:
    """Presliding friction state ``s`` in [-1, 1], driven by joint displacement (Dahl).

    ``ds/dx = (sign(dx) - s) / distance`` over the joint's displacement x:
    ``s`` runs to ``+1`` over about ``distance`` of forward travel and to
    ``-1`` backward, and holds while the joint stands still. It is the
    rate-independent part of the LuGre bristle state (``s = sigma0 z / g(v)``,
    ``distance = g(0) / sigma0``), so friction turns smoothly through
    reversals and keeps the sign of the last motion at standstill, instead of
    following the sign of a velocity that crosses zero in noise.

    Parameters
    ----------
    q : ndarray, shape (N, n)
        Joint position in rad.
    distance : float or ndarray, shape (n,)
        Presliding distance per joint in rad, > 0.
    s0 : float or ndarray, shape (n,)
        State at the first sample (0: unknown, between the two directions).
    stuck : ndarray of bool, shape (N, n), optional
        Samples where the joint sticks: there displacement does not drive the
        state; it moves by ``stuck_step`` instead (a stuck joint's friction
        takes up whatever the applied torque changes by), and displacement
        drives it on from there.
    stuck_step : ndarray, shape (N, n), optional
        Change of the state into each sample, used where ``stuck``; needed
        with ``stuck``. The state may leave [-1, 1] on it: clipping is the
        caller's (what exceeds the breakaway level is not friction).

    Returns
    -------
    ndarray, shape (N, n)
        The state, dimensionless.

    Notes
    -----
    Each step is exact for a monotonic move between samples:
    ``s_i+1 = sign(dx) + (s_i - sign(dx)) exp(-|dx| / distance)``, the
    recursion of :func:`linear_recurrence` in travelled distance instead of
    time; a stuck step adds to the state without decay (no travel). Where
    the package was built with its compiled recurrences
    (:mod:`arcollide._compiled`), that loop itself in C, with its own
    ``expm1`` on two values at a time (within one unit in the last place of
    the C library's); otherwise the blocked scan over cumulative travel.
    """
    q, _ = _as_2d(q)
    n = q.shape[1]
    distance = np.broadcast_to(np.asarray(distance, dtype=np.float64), (n,))
    if not np.all(np.isfinite(distance) & (distance > 0)):
        raise ValueError(f"presliding distance must be positive and finite, got {distance}")
    if stuck is not None and stuck_step is None:
        raise ValueError("stuck_step is needed with stuck")
    s0 = np.broadcast_to(np.asarray(s0, dtype=np.float64), (n,))
    kernel = _compiled.recurrences()
    if kernel is not None:
        out = np.empty(q.shape)
        if q.shape[0]:
            extra = () if stuck is None else (np.ascontiguousarray(stuck, dtype=bool),
                                              np.ascontiguousarray(stuck_step, dtype=np.float64))
            kernel.presliding(np.ascontiguousarray(distance), np.ascontiguousarray(q), s0.copy(), out, *extra)
        return out
    out = np.empty_like(q)
    out[0] = s0
    if q.shape[0] < 2:
        return out
    # one joint at a time through buffers reused for every joint, the
    # elementwise steps in row chunks (an hour of one joint is 29 MB an array)
    m = q.shape[0] - 1
    travel, drive, arc, steps = np.empty(m), np.empty(m), np.empty(m + 1), np.empty(m)
    arc[0] = 0.0
    for j in range(n):
        for s in range(0, m, _CHUNK_ROWS):
            e = min(m, s + _CHUNK_ROWS)
            dx = q[s + 1 : e + 1, j] - q[s:e, j]
            np.abs(dx, out=travel[s:e])
            np.multiply(np.sign(dx), -np.expm1(-travel[s:e] / distance[j]), out=drive[s:e])
        walk, push = travel, drive
        if stuck is not None and stuck[1:, j].any():
            at = stuck[1:, j]
            walk = np.where(at, 0.0, travel)
            push = np.where(at, stuck_step[1:, j], drive)
        np.cumsum(walk, out=arc[1:])
        np.subtract(arc[1:], arc[:-1], out=steps)  # the recurrence's steps: np.diff(arc)
        _recurrence(steps, 1.0 / distance[j], push[:, None], s0[j], out[1:, j : j + 1])
    return out
