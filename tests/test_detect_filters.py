"""Observer, rate residual and low-pass: vectorized scan vs a per-sample loop, and exactness.

Every test runs twice: with the compiled recurrences (arcollide/detect/_recurrences.c)
and with the numpy scans they replace where they are not built.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from arcollide.detect import filters
from arcollide.friction.standstill import play


@pytest.fixture(autouse=True)
def _both_implementations(recurrences):
    return recurrences


# ---------------------------------------------------------------- references
def _weights(kh: float) -> tuple[float, float, float]:
    """Exact first-order-hold step of y' = k (x - y), computed the plain way."""
    a = math.exp(-kh)
    if kh < 1e-4:
        w1 = kh / 2 - kh**2 / 6 + kh**3 / 24
    else:
        w1 = 1.0 - (1.0 - a) / kh
    return a, (1.0 - a) - w1, w1


def reference_observer(t, p, u, gains):
    """Per-sample loop: r' = K (p' - u - r), p and u linear between samples."""
    n_s, n = p.shape
    r = np.zeros((n_s, n))
    for i in range(n_s - 1):
        h = t[i + 1] - t[i]
        for j in range(n):
            a, w0, w1 = _weights(gains[j] * h)
            dpdt = (p[i + 1, j] - p[i, j]) / h
            r[i + 1, j] = a * r[i, j] + w0 * (dpdt - u[i, j]) + w1 * (dpdt - u[i + 1, j])
    return r


def reference_rate(t, p, u, r, gains, tc):
    """Per-sample loop: raw = K (mean(p' - u) - r), then 1/(1 + sT) with first-order hold."""
    n_s, n = p.shape
    raw = np.zeros((n_s, n))
    for i in range(1, n_s):
        h = t[i] - t[i - 1]
        for j in range(n):
            tau_raw = (p[i, j] - p[i - 1, j]) / h - 0.5 * (u[i - 1, j] + u[i, j])
            raw[i, j] = gains[j] * (tau_raw - r[i, j])
    y = np.zeros((n_s, n))
    for i in range(n_s - 1):
        h = t[i + 1] - t[i]
        for j in range(n):
            a, w0, w1 = _weights(h / tc)
            y[i + 1, j] = a * y[i, j] + w0 * raw[i, j] + w1 * raw[i + 1, j]
    return y


def expm_stack(a):
    """Matrix exponentials of a stack (N, m, m): Taylor series after scaling by 2^-s, squared back s times.

    Element-wise numpy (einsum) rather than scipy's expm, whose threaded BLAS crawls on a busy machine.
    """
    norm = float(np.abs(a).sum(axis=2).max())
    s = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0 else 0
    a = a / 2.0**s
    out = np.broadcast_to(np.eye(a.shape[1]), a.shape).copy()
    term = out.copy()
    for i in range(1, 18):  # |a| <= 0.5: the remainder is below 0.5^18 / 18!
        term = np.einsum("nij,njk->nik", term, a) / i
        out += term
    for _ in range(s):
        out = np.einsum("nij,njk->nik", out, out)
    return out


def reference_second_order(t, x, tc, y0):
    """Per-sample loop of y1' = (x - y1)/T, y2' = (y1 - y2)/T with x linear on each step: the state
    (y1, y2, x, x') advanced by the matrix exponential of its (constant) system matrix, column by column."""
    out = np.empty_like(x, dtype=float)
    for j in range(x.shape[1]):
        if tc[j] == 0:
            out[:, j] = x[:, j]
            continue
        k = 1.0 / tc[j]
        system = np.array([[-k, 0.0, k, 0.0], [k, -k, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]])
        h = np.diff(t)
        # one transition matrix per step; its first two rows advance (y1, y2)
        steps = expm_stack(system[None] * h[:, None, None])[:, :2, :].tolist()
        y1 = y2 = float(y0[j])
        out[0, j] = y0[j]
        xs, hs = x[:, j].tolist(), h.tolist()
        for i, ((a0, a1, a2, a3), (b0, b1, b2, b3)) in enumerate(steps):
            slope = (xs[i + 1] - xs[i]) / hs[i]
            y1, y2 = (a0 * y1 + a1 * y2 + a2 * xs[i] + a3 * slope, b0 * y1 + b1 * y2 + b2 * xs[i] + b3 * slope)
            out[i + 1, j] = y2
    return out


def jittery_time(rng, n, dt=1e-3, jitter=0.15, drop=0.02, gaps=()):
    h = dt * np.clip(1.0 + jitter * rng.standard_normal(n - 1), 0.2, None)
    h[rng.random(n - 1) < drop] *= 2.0  # dropped samples: a double step
    for idx, length in gaps:
        h[idx] = length
    return np.concatenate(([0.0], np.cumsum(h)))


def rel_err(a, b):
    return float(np.abs(a - b).max() / np.abs(b).max())


@pytest.fixture(scope="module")
def rough_log():
    rng = np.random.default_rng(7)
    n = 6000
    t = jittery_time(rng, n, gaps=[(1500, 0.4), (4000, 2.5)])
    p = np.cumsum(rng.standard_normal((n, 4)), axis=0) * 1e-3 + np.sin(t)[:, None]
    u = rng.standard_normal((n, 4)) + 3.0 * np.cos(3 * t)[:, None]
    return t, p, u


# tiny K (series branch of the weight), moderate, large (short blocks, gaps
# that overflow a block's exponent range and take the loop fallback)
GAINS = np.array([0.05, 25.0, 250.0, 3000.0])


def test_observer_matches_per_sample_loop(rough_log):
    t, p, u = rough_log
    r = filters.momentum_observer(t, p, u, GAINS)
    ref = reference_observer(t, p, u, GAINS)
    for j in range(GAINS.size):
        assert rel_err(r[:, j], ref[:, j]) < 1e-9, f"gain {GAINS[j]}"


def test_rate_matches_per_sample_loop(rough_log):
    t, p, u = rough_log
    r_ref = reference_observer(t, p, u, GAINS)
    rate_ref = reference_rate(t, p, u, r_ref, GAINS, 0.01)
    r, rate = filters.observer_and_rate(t, p, u, GAINS, 0.01)
    rate_sep = filters.rate_residual(t, p, u, r, GAINS, 0.01)
    for j in range(GAINS.size):
        assert rel_err(rate[:, j], rate_ref[:, j]) < 1e-9
        assert rel_err(rate_sep[:, j], rate_ref[:, j]) < 1e-9
    assert rel_err(r, r_ref) < 1e-9


def test_second_order_lowpass_matches_a_matrix_exponential_loop():
    rng = np.random.default_rng(21)
    # steps around the series threshold of the weights (h/T near 0.035 for T = 28.6 ms), long gaps
    t = jittery_time(rng, 1500, jitter=0.3, gaps=[(700, 0.3), (1200, 4.0)])
    x = np.cumsum(rng.standard_normal((t.size, 4)), axis=0) + np.sin(7 * t)[:, None]
    tc = np.array([0.0286, 0.002, 0.1, 0.0])  # T = 0: passed through
    y = filters.second_order_lowpass(t, x, tc)
    ref = reference_second_order(t, x, tc, x[0])
    for j in range(tc.size):
        assert rel_err(y[:, j], ref[:, j]) < 1e-10, f"T {tc[j]}"
    assert np.array_equal(y[:, 3], x[:, 3])
    with pytest.raises(ValueError):
        filters.second_order_lowpass(t, x, -0.01)


def test_second_order_lowpass_of_a_ramp_lags_by_two_time_constants():
    # 1/(1 + sT)^2 of a ramp started at rest: t - 2T + (2T + t) exp(-t/T), exact for a linear input
    rng = np.random.default_rng(4)
    t = jittery_time(rng, 3000, jitter=0.4)
    tc = 0.02
    y = filters.second_order_lowpass(t, t, tc, y0=0.0)
    exact = t - 2 * tc + (2 * tc + t) * np.exp(-t / tc)
    assert np.abs(y - exact).max() < 1e-12 * t.max()


def test_second_order_rate_matches_per_sample_loop(rough_log):
    t, p, u = rough_log
    r_ref = reference_observer(t, p, u, GAINS)
    raw = reference_rate(t, p, u, r_ref, GAINS, 1e-300)  # T -> 0: the raw rate itself
    tc = np.array([0.01, 0.05, 0.002, 0.02])
    checked = [1, 3]  # a moderate gain, and the gain whose gaps take the loop fallback
    rate_ref = reference_second_order(t, raw[:, checked], tc[checked], np.zeros(len(checked)))
    r, rate = filters.observer_and_rate(t, p, u, GAINS, tc, order=2)
    rate_sep = filters.rate_residual(t, p, u, r, GAINS, tc, order=2)
    for i, j in enumerate(checked):
        assert rel_err(rate[:, j], rate_ref[:, i]) < 1e-9, f"gain {GAINS[j]}"
        assert rel_err(rate_sep[:, j], rate_ref[:, i]) < 1e-9
    with pytest.raises(ValueError):
        filters.observer_and_rate(t, p, u, GAINS, tc, order=3)


def test_several_rate_filters_in_one_pass_equal_one_pass_each(rough_log):
    t, p, u = rough_log
    specs = [(0.01, 1), (0.05, 2), (np.array([0.0, 0.02, 0.1, 0.01]), 1), (np.array([0.1, 0.0, 0.02, 0.05]), 2)]
    r, rates = filters.observer_and_rates(t, p, u, GAINS, specs)
    assert len(rates) == len(specs)
    for (tc, order), rate in zip(specs, rates):
        r_one, rate_one = filters.observer_and_rate(t, p, u, GAINS, tc, order=order)
        assert np.array_equal(r, r_one)
        assert rel_err(rate, rate_one) < 1e-13
    # per-joint T: each column as if that T were every joint's
    tc = specs[3][0]
    for j in range(GAINS.size):
        _, alone = filters.observer_and_rate(t, p, u, GAINS, tc[j], order=2)
        assert rel_err(rates[3][:, j], alone[:, j]) < 1e-12
    r_only, none = filters.observer_and_rates(t, p, u, GAINS, [])
    assert none == [] and np.array_equal(r_only, r)
    # a second order's first stage taken from the first order of the same T: the same numbers as alone
    for tc in (0.02, np.array([0.0, 0.02, 0.1, 0.01])):
        _, (first, second) = filters.observer_and_rates(t, p, u, GAINS, [(tc, 2), (tc, 1)])
        assert np.array_equal(second, filters.observer_and_rate(t, p, u, GAINS, tc, order=1)[1])
        assert np.array_equal(first, filters.observer_and_rate(t, p, u, GAINS, tc, order=2)[1])


def test_many_gaps_in_one_block_use_the_loop_and_stay_exact():
    rng = np.random.default_rng(3)
    n = 3000
    gaps = [(i, 0.5) for i in range(100, 140)]  # 40 gaps of 0.5 s with K=3000: span >> 700
    t = jittery_time(rng, n, gaps=gaps)
    p = rng.standard_normal((n, 2))
    u = rng.standard_normal((n, 2))
    for gains in (np.array([3000.0, 40.0]), np.array([3000.0, 3000.0])):  # per joint and shared
        r = filters.momentum_observer(t, p, u, gains)
        assert np.all(np.isfinite(r))
        assert rel_err(r, reference_observer(t, p, u, gains)) < 1e-9


def test_observer_exact_for_linear_inputs_on_nonuniform_steps():
    # p = c t and u = alpha + beta t make d = p' - u linear in t, which the
    # first-order hold represents exactly: r must equal the ODE's solution.
    rng = np.random.default_rng(1)
    t = jittery_time(rng, 4000, jitter=0.3, gaps=[(2000, 0.05)])
    k, c, alpha, beta = 37.0, 2.0, 0.5, -1.5
    p = (c * t)[:, None]
    u = (alpha + beta * t)[:, None]
    r = filters.momentum_observer(t, p, u, k)[:, 0]
    d0, d1 = c - alpha, -beta  # d(t) = d0 + d1 t
    e = np.exp(-k * t)
    exact = d0 * (1 - e) + d1 * (t - (1 - e) / k)
    assert np.abs(r - exact).max() < 1e-11 * np.abs(exact).max()


def test_lowpass_exact_for_a_ramp():
    rng = np.random.default_rng(2)
    t = jittery_time(rng, 3000, jitter=0.4)
    tc = 0.02
    y = filters.first_order_lowpass(t, t, tc, y0=0.0)
    exact = t - tc * (1 - np.exp(-t / tc))
    assert np.abs(y - exact).max() < 1e-12 * t.max()


def test_lowpass_zero_time_constant_is_identity_and_negative_rejected():
    x = np.arange(10.0)[:, None] * [1.0, 2.0]
    t = np.arange(10.0) * 0.1
    y = filters.first_order_lowpass(t, x, [0.0, 0.05])
    assert np.array_equal(y[:, 0], x[:, 0])
    assert not np.array_equal(y[:, 1], x[:, 1])
    with pytest.raises(ValueError):
        filters.first_order_lowpass(t, x, -1.0)


def test_pendulum_residual_is_filtered_external_torque():
    # 1-DOF pendulum, its own p and g: I q'' + m g l sin q = tau_m + tau_ext.
    # With tau_ext = A sin(w t), r solves r' = K (tau_ext - r), r(0) = 0.
    rng = np.random.default_rng(5)
    t = jittery_time(rng, 5000, jitter=0.2)
    inertia, mgl, k, amp, w = 0.8, 12.0, 40.0, 3.0, 9.0
    q = 0.7 * np.sin(1.3 * t)
    dq = 0.7 * 1.3 * np.cos(1.3 * t)
    ddq = -0.7 * 1.3**2 * np.sin(1.3 * t)
    tau_ext = amp * np.sin(w * t)
    tau_m = inertia * ddq + mgl * np.sin(q) - tau_ext
    p = (inertia * dq)[:, None]
    u = filters.observer_input(tau_m[:, None], np.zeros((t.size, 1)), np.zeros((t.size, 1)),
                               (mgl * np.sin(q))[:, None])
    r = filters.momentum_observer(t, p, u, k)[:, 0]
    exact = amp * k / (k**2 + w**2) * (k * np.sin(w * t) - w * np.cos(w * t) + w * np.exp(-k * t))
    # only the piecewise-linear approximation of smooth p and u remains: O(h^2)
    assert np.abs(r - exact).max() < 1e-3 * amp
    # the rate residual is the band-pass s K / ((s + K)(1 + s T)) of tau_ext
    tc = 0.01
    _, rate = filters.observer_and_rate(t, p, u, k, tc)
    late = t > 1.0
    gain = amp * w * k / math.sqrt(k**2 + w**2) / math.sqrt(1 + (w * tc) ** 2)
    assert abs(np.abs(rate[late, 0]).max() / gain - 1.0) < 0.02
    # and the band-limited one s K / ((s + K)(1 + s T)^2): one more factor 1 / |1 + i w T|
    _, rate2 = filters.observer_and_rate(t, p, u, k, tc, order=2)
    ratio = np.abs(rate2[late, 0]).max() / np.abs(rate[late, 0]).max()
    assert abs(ratio * math.sqrt(1 + (w * tc) ** 2) - 1.0) < 0.005


def test_linear_recurrence_against_loop():
    rng = np.random.default_rng(11)
    t = jittery_time(rng, 20000)
    k = np.array([10.0, 900.0])
    b = rng.standard_normal((t.size - 1, 2))
    y = filters.linear_recurrence(t, k, b, y0=[1.0, -2.0])
    ref = np.empty_like(b)
    state = np.array([1.0, -2.0])
    h = np.diff(t)
    for i in range(b.shape[0]):
        state = np.exp(-k * h[i]) * state + b[i]
        ref[i] = state
    assert rel_err(y, ref) < 1e-11


def test_derivative_uses_actual_steps():
    t = np.array([0.0, 0.1, 0.3, 0.35])
    x = 2.0 * t
    assert np.allclose(filters.derivative(t, x), 2.0)


def test_observer_and_rate_into_reused_buffers(rough_log):
    t, p, u = rough_log
    r_new, rate_new = filters.observer_and_rate(t, p, u, GAINS, 0.01)
    bufs = (np.full(p.shape, np.nan), np.full(p.shape, np.nan))
    r, rate = filters.observer_and_rate(t, p, u, GAINS, 0.01, out=bufs)
    assert r is bufs[0] and rate is bufs[1]
    assert np.array_equal(r, r_new) and np.array_equal(rate, rate_new)
    with pytest.raises(ValueError):
        filters.observer_and_rate(t, p, u, GAINS, 0.01, out=(bufs[0][:-1], bufs[1]))


# ------------------------------------------------------------- presliding
def reference_presliding(q, distance, s0=0.0, stuck=None, stuck_step=None):
    """Per-sample loop of the Dahl state: s -> sign(dx) + (s - sign(dx)) exp(-|dx| / distance),
    and into a stuck sample s -> s + step."""
    n_s, n = q.shape
    s = np.zeros((n_s, n))
    s[0] = s0
    for i in range(n_s - 1):
        for j in range(n):
            if stuck is not None and stuck[i + 1, j]:
                s[i + 1, j] = s[i, j] + stuck_step[i + 1, j]
                continue
            dx = q[i + 1, j] - q[i, j]
            sgn = math.copysign(1.0, dx) if dx != 0 else 0.0
            s[i + 1, j] = sgn + (s[i, j] - sgn) * math.exp(-abs(dx) / distance[j]) if dx != 0 else s[i, j]
    return s


def _three_joint_motion(rng):
    """20 s at 1 kHz: reversals, standstill and encoder-like noise on three joints (rad),
    and a presliding distance per joint (rad)."""
    t = np.arange(20_000) * 1e-3
    q = np.column_stack([0.3 * np.sin(2.0 * t), np.where(t < 10, 0.2 * np.sin(5 * t), 0.0),
                         0.05 * np.sin(0.7 * t) + 2e-5 * rng.standard_normal(t.size)])
    return t, q, np.array([3e-4, 1e-4, 2e-3])


def test_presliding_state_matches_the_per_sample_loop():
    _, q, distance = _three_joint_motion(np.random.default_rng(3))
    got = filters.presliding_state(q, distance, s0=0.25)
    want = reference_presliding(q, distance, s0=0.25)
    # the scan runs on cumulative travel: its rounding, ~eps x total travel / distance, is what is left
    assert np.max(np.abs(got - want)) < 1e-9


def test_presliding_state_with_stuck_runs_matches_the_per_sample_loop():
    rng = np.random.default_rng(4)
    t, q, distance = _three_joint_motion(rng)
    # stuck runs of random length, one starting at the first sample, one reaching the end
    stuck = np.zeros(q.shape, dtype=bool)
    for j in range(3):
        for start in rng.integers(0, t.size, 12):
            stuck[start:start + rng.integers(1, 400), j] = True
    stuck[:50, 0] = True
    stuck[-30:, 2] = True
    step = 1e-3 * rng.standard_normal(q.shape)
    got = filters.presliding_state(q, distance, 0.25, stuck, step)
    want = reference_presliding(q, distance, 0.25, stuck, step)
    assert np.max(np.abs(got - want)) < 1e-9
    # no stuck sample: the plain state
    none = np.zeros(q.shape, dtype=bool)
    assert np.array_equal(filters.presliding_state(q, distance, stuck=none, stuck_step=step),
                          filters.presliding_state(q, distance))
    with pytest.raises(ValueError):
        filters.presliding_state(q, distance, stuck=stuck)


def test_presliding_state_saturates_when_sliding_and_holds_at_standstill():
    q = np.concatenate([np.linspace(0.0, 0.01, 101), np.full(50, 0.01), np.linspace(0.01, 0.0, 101)])[:, None]
    s = filters.presliding_state(q, 1e-4)
    assert s[100, 0] == pytest.approx(1.0, abs=1e-12)     # 0.01 rad forward = 100 distances
    assert np.all(s[100:151, 0] == s[100, 0])             # standstill keeps the last direction
    assert s[-1, 0] == pytest.approx(-1.0, abs=1e-12)
    # a reversal takes about the presliding distance to turn: 1e-4 rad back is 1 - 2/e
    back = 151 + 1                                          # 1e-4 rad after the reversal
    assert s[back, 0] == pytest.approx(1.0 - 2.0 * (1.0 - math.exp(-1.0)), abs=1e-9)
    with pytest.raises(ValueError):
        filters.presliding_state(q, 0.0)


def reference_play(x, w):
    """Per-sample loop of the play operator: y_i = clip(y_i-1, x_i - w, x_i + w), y_0 = x_0."""
    y = np.empty_like(x)
    y[0] = x[0]
    for i in range(1, x.shape[0]):
        y[i] = np.minimum(np.maximum(y[i - 1], x[i] - w), x[i] + w)
    return y


def test_play_matches_the_per_sample_loop():
    rng = np.random.default_rng(5)
    # random walks on 4 columns, 5001 rows (not a power of two), band 0 to wider than most steps
    x = np.cumsum(rng.standard_normal((5001, 4)), axis=0) * 1e-3
    w = np.array([0.0, 1e-4, 1e-3, 5e-3])
    got = play(x, w)
    assert np.array_equal(got, reference_play(x, w))
    assert np.array_equal(got[:, 0], x[:, 0])                # zero band: the input itself
    assert np.array_equal(play(x[:, 2], 1e-3), got[:, 2])   # 1-D in, 1-D out
    with pytest.raises(ValueError):
        play(x, -1e-3)


def test_play_goes_on_from_a_start_value():
    """A log played in parts, each from the last output of the one before, is the whole log played."""
    rng = np.random.default_rng(6)
    x = np.cumsum(rng.standard_normal((3000, 3)), axis=0) * 1e-3
    w = np.array([1e-4, 1e-3, 5e-3])
    whole = play(x, w)
    parts, start = [], None
    for s in range(0, x.shape[0], 700):
        parts.append(play(x[s : s + 700], w, start=start))
        start = parts[-1][-1]
    assert np.array_equal(np.concatenate(parts), whole)
    # from a start outside the first sample's band, the first output is its clamp into the band
    assert np.array_equal(play(x[:5], w, start=x[0] + 1.0)[0], x[0] + w)


def test_play_holds_through_dither_and_passes_motion():
    count = 5e-7
    # forward 40 counts, then dithering between two adjacent counts, then back 40 counts
    ramp = np.arange(41) * count
    dither = ramp[-1] - count * (np.arange(200) % 2)
    x = np.concatenate([ramp, dither, ramp[-1] - ramp])
    y = play(x, count)
    assert np.all(y[41:241] == y[40])                        # the dither is not motion
    assert np.max(np.abs(y - x)) <= count * (1 + 1e-9)       # real motion passes, at most a count late
    assert y[-1] == pytest.approx(x[-1] + count)


def test_play_keeps_numpy_nan_rule(recurrences):
    x = np.array([0.0, 1.0, np.nan, 2.0, 2.5])
    assert np.isnan(play(x, 0.1)[2:]).all()  # min(max(y, NaN), NaN) is NaN, and stays NaN
