"""Standstill friction modes and the per-log terms cache."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from arcollide.detect import filters
from arcollide.detect.pipeline import FrictionSetting, LogTerms, TermCache
from arcollide.friction.standstill import presliding_travel
from arcollide.logs.resolution import velocity_resolution
from arcollide.friction import FrictionSet, JointFriction
from arcollide.logs.resolution import position_resolution


def _terms(dq, dq_ref):
    n = dq.shape[0]
    z = np.zeros_like(dq)
    fs = FrictionSet({"j1": JointFriction("j1", "coulomb_viscous", {"Fc": 2.0, "sigma2": 10.0})})
    return LogTerms(t=np.arange(n) * 1e-3, q=z, dq=dq, tau_m=z, dq_ref=dq_ref, p=z, gravity=z, coriolis_t=z,
                    joint_names=("j1",), source=None, metadata={}, model=None, friction=fs)


def test_standstill_modes():
    dq = np.array([[-0.5], [-0.004], [0.0], [0.002], [0.004], [0.5]])
    ref = np.array([[-0.5], [0.3], [0.3], [0.0], [-0.3], [0.5]])
    terms = _terms(dq, ref)
    db = np.array([0.01])
    edge = 2.0 + 10.0 * 0.01  # model value at the deadband edge
    plain = terms.friction_torque("velocity")
    assert np.allclose(plain[:, 0], np.sign(dq[:, 0]) * 2.0 + 10.0 * dq[:, 0])
    line = terms.friction_torque("deadband", db)
    assert np.allclose(line[[0, 5], 0], plain[[0, 5], 0])  # outside the deadband: the model
    assert np.allclose(line[1:5, 0], dq[1:5, 0] * edge / 0.01)  # inside: the line through 0
    target = terms.friction_torque("target", db)
    # inside the deadband: breakaway towards the target when it moves, else the line
    assert np.allclose(target[1:5, 0], [edge, edge, 0.002 * edge / 0.01, -edge])
    assert terms.friction_torque("deadband", db) is line  # cached


def test_plain_friction_is_computed_once_per_log(monkeypatch):
    """Deadband and target modes share the velocity mode's array; every setting is one cache entry."""
    dq = np.linspace(-0.5, 0.5, 200)[:, None]
    terms = _terms(dq, -dq)
    calls = []
    plain_torque = FrictionSet.torque

    def counting(self, names, velocity):
        calls.append(np.shape(velocity))
        return plain_torque(self, names, velocity)

    monkeypatch.setattr(FrictionSet, "torque", counting)
    for db in (np.array([0.01]), np.array([0.02]), np.array([0.01])):
        terms.friction_torque("deadband", db)
        terms.friction_torque("target", db)
    plain = terms.friction_torque("velocity")
    assert calls.count(dq.shape) == 1  # the whole log's friction, once
    assert len(calls) == 1 + 2 * 2  # plus the deadband edge (one row) per new (mode, deadband)
    assert terms.cache.friction[FrictionSetting.of("velocity")] is plain
    # keys keep only what a mode uses: a presliding distance does not split the velocity entry
    assert FrictionSetting.of("velocity", presliding=np.array([1e-4])) == FrictionSetting.of("velocity")
    assert FrictionSetting.of("deadband", np.array([0.1 + 1e-17])) == FrictionSetting.of("deadband", np.array([0.1]))
    with pytest.raises(ValueError, match="deadband needed"):
        FrictionSetting.of("target")


def test_velocity_resolution_quantum_and_noise():
    rng = np.random.default_rng(0)
    quantized = np.round(np.cumsum(rng.standard_normal((5000, 1)) * 1e-3, axis=0) / 1e-3) * 1e-3
    assert np.isclose(velocity_resolution(quantized)[0], 1e-3, rtol=0.2)
    noisy = 0.1 + 2e-3 * rng.standard_normal((20000, 1))
    assert np.isclose(velocity_resolution(noisy)[0], 2e-3, rtol=0.1)


def test_position_resolution_is_one_encoder_count():
    rng = np.random.default_rng(1)
    count = 2.0 * np.pi / (2**17 * 100)
    t = np.arange(60_000) * 1e-3
    # moving, then resting with sub-count noise (toggling); creeping with noise
    moving = np.where(t < 30, 0.5 * np.sin(0.2 * np.pi * t), 0.0) + 2e-7 * rng.standard_normal(t.size)
    creep = 0.01 * np.sin(0.1 * t) + 1e-6 * rng.standard_normal(t.size)
    q = np.round(np.column_stack([moving, creep]) / count) * count
    assert np.allclose(position_resolution(q), count, rtol=1e-6)
    assert np.allclose(position_resolution(q[:, 0]), count, rtol=1e-6)   # one joint, 1-D
    assert position_resolution(np.zeros((100, 1)))[0] == 0.0   # never moves
    # only ever moving fast (0.5-1.5 rad/s, no rest): the smallest steps are ~1000 counts and
    # the others no whole multiples of them, so no count is claimed (a play that wide would
    # swallow real motion); nor for unquantized noisy positions
    fast = np.round((t + 0.5 * np.sin(t)) / count) * count
    assert position_resolution(fast)[0] == 0.0
    assert position_resolution(np.cumsum(1e-6 * rng.standard_normal(5000)))[0] == 0.0


def test_the_encoder_counts_percentile_is_numpys():
    from arcollide.logs.resolution import _lower_percentile

    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 999, 1000, 1001, 1002, 12_345, 600_000):
        x = rng.exponential(size=n)
        for p in (0.0, 0.1, 1.0, 50.0, 99.9, 100.0):
            assert _lower_percentile(x.copy(), p) == np.percentile(x, p, method="lower"), (n, p)


def test_encoder_dither_does_not_ratchet_presliding_friction():
    """A joint at rest between two counts: the raw reading walks the state to 0, its travel does not."""
    count = 5e-7
    distance = 5e-5
    forward = np.arange(1001) * count                     # 100 presliding distances forward
    dither = forward[-1] - count * (np.arange(3000) % 2)   # then 3000 samples toggling between two counts
    q = np.concatenate([forward, dither])[:, None]
    raw = filters.presliding_state(q, distance)
    held = filters.presliding_state(presliding_travel(q), distance)
    assert raw[1000, 0] > 0.99 and held[1000, 0] > 0.99
    assert raw[-1, 0] < 0.01                               # friction ratcheted away at rest
    assert held[-1, 0] == pytest.approx(held[1000, 0])     # friction holds its direction


def _stick_plant():
    """One joint (inertia 0.5 kg m^2): forward, stuck while the applied torque winds up, backward.

    While stuck the plant's friction is whatever balances the applied torque;
    once it moves, friction is the Dahl state (from that value) times the
    Stribeck level, computed in a per-sample loop. Returns the terms, the
    stuck phase (s) and the friction parameters.
    """
    import math

    params = {"Fc": 5.0, "Fs": 7.0, "vs": 0.05, "delta": 2.0, "sigma2": 2.0}
    distance = 3e-4
    t = np.arange(6000) * 1e-3
    forward = np.where(t < 1.0, 0.2 * np.sin(np.pi * t) ** 2, 0.0)
    dq = forward - np.where((t >= 4.0) & (t < 5.0), 0.2 * np.sin(np.pi * (t - 4.0)) ** 2, 0.0)
    q = np.concatenate([[0.0], np.cumsum(dq[1:] * 1e-3)])
    ddq = np.gradient(dq, t)
    speed = np.abs(dq)
    level = params["Fc"] + (params["Fs"] - params["Fc"]) * np.exp(-((speed / params["vs"]) ** params["delta"]))
    stuck = (t >= 1.2) & (t < 4.0)
    # applied torque while stuck: winds from the forward friction level to -0.8 Fs (a controller
    # pulling back before the backward move)
    wind = np.interp(t, [1.2, 4.0], [params["Fs"], -0.8 * params["Fs"]])
    s = np.zeros_like(t)
    tau_f = np.zeros_like(t)
    for i in range(1, t.size):
        if stuck[i]:
            s[i] = wind[i] / level[i]
        else:
            dx = q[i] - q[i - 1]
            sgn = math.copysign(1.0, dx) if dx != 0 else 0.0
            s[i] = sgn + (s[i - 1] - sgn) * math.exp(-abs(dx) / distance) if dx != 0 else s[i - 1]
        tau_f[i] = s[i] * level[i] + params["sigma2"] * dq[i]
    inertia = 0.5
    tau_m = inertia * ddq + tau_f
    col = lambda x: x[:, None]
    terms = LogTerms(
        t=t, q=col(q), dq=col(dq), tau_m=col(tau_m), dq_ref=None, p=col(inertia * dq),
        gravity=np.zeros((t.size, 1)), coriolis_t=np.zeros((t.size, 1)), joint_names=("j",), source=None,
        metadata={}, model=None, friction=FrictionSet({"j": JointFriction("j", "stribeck", params)}),
    )
    return terms, distance, params


def test_stiction_friction_balances_a_stuck_joint():
    from arcollide.detect import filters
    from arcollide.detect.pipeline import STICK_BALANCE_FILTER_S
    from arcollide.friction.standstill import STICK_TRAVEL, sticking

    terms, distance, params = _stick_plant()
    d = np.array([distance])

    def residual(friction):
        u = filters.observer_input(terms.tau_m, friction, terms.coriolis_t, terms.gravity)
        return filters.momentum_observer(terms.t, terms.p, u, np.array([50.0]))[:, 0]

    held = residual(terms.friction_torque("presliding", presliding=d))
    stiction = residual(terms.friction_torque("stiction", presliding=d, stick_s=0.03))
    t = terms.t
    # the presliding state holds the forward friction at standstill: the wind-up looks like 12.6 N m
    # of external torque, and is released at breakaway
    assert np.abs(held[(t > 3.5) & (t < 4.0)]).max() > 10.0
    # with stiction the stuck joint's friction takes up the wind-up, and the backward move starts
    # from there; what is left is the 20 ms low-pass on the taken-up torque lagging a wind-up of
    # 12.6 N m in 2.8 s
    assert np.abs(stiction).max() < 1.2 * STICK_BALANCE_FILTER_S * 12.6 / 2.8
    # 3 N m applied beyond the breakaway level, and the joint still stuck: something holds it,
    # -3 N m of external torque
    push = (t >= 2.0) & (t < 2.5)
    over = terms.tau_m.copy()
    over[push, 0] = params["Fs"] + 3.0
    pushed = dataclasses.replace(terms, tau_m=over, cache=TermCache())
    u = filters.observer_input(over, pushed.friction_torque("stiction", presliding=d, stick_s=0.03),
                               pushed.coriolis_t, pushed.gravity)
    r = filters.momentum_observer(t, pushed.p, u, np.array([50.0]))[:, 0]
    assert r[(t > 2.2) & (t < 2.5)].mean() == pytest.approx(-3.0, abs=0.05)
    # stuck = less than STICK_TRAVEL of the presliding distance travelled over the trailing 30 ms
    st = sticking(t, terms.q, d, 0.03)[:, 0]
    q = terms.q[:, 0]
    span = np.array([np.ptp(q[max(0, k - 30):k + 1]) for k in range(t.size)])
    assert np.array_equal(st[30:], span[30:] < STICK_TRAVEL * distance)
    assert st.any() and not st.all()
    # a window of one sample has no travel to judge by, one longer than the log is never full
    assert not sticking(t, terms.q, d, 0.0004).any()
    assert not sticking(t, terms.q, d, 1e9).any()
    assert not st[:30].any()


def test_friction_for_a_stiction_config():
    from arcollide.detect import DetectorConfig
    from arcollide.detect.pipeline import friction_for

    terms, distance, _ = _stick_plant()
    cfg = DetectorConfig(kind="residual", thresholds={"residual": 1.0}, standstill="stiction",
                         presliding={"j": distance}, stick_s=0.05)
    want = terms.friction_torque("stiction", presliding=np.array([distance]), stick_s=0.05)
    assert friction_for(terms, cfg) is want  # the same cached array
    assert not np.array_equal(want, terms.friction_torque("stiction", presliding=np.array([distance]), stick_s=0.03))


def _noise_terms(seed: int, n: int = 3000) -> LogTerms:
    """Two frictionless joints with random motor torque and momentum on jittered 1 ms steps (no model)."""
    rng = np.random.default_rng(seed)
    names = ("j1", "j2")
    zero = np.zeros((n, 2))
    fs = FrictionSet({j: JointFriction(j, "coulomb_viscous", {"Fc": 0.0, "sigma2": 0.0}) for j in names})
    t = np.cumsum(rng.uniform(0.0008, 0.0012, n))
    return LogTerms(t=t, q=zero, dq=zero, tau_m=rng.normal(size=(n, 2)), dq_ref=None,
                    p=np.cumsum(rng.normal(size=(n, 2)), axis=0) * 1e-3, gravity=zero, coriolis_t=zero,
                    joint_names=names, source=None, metadata={}, model=None, friction=fs)


def test_signals_with_a_rate_filter_per_joint_and_of_second_order():
    """A per-joint rate filter runs each joint on its own T; a table of one value is the number itself."""
    from arcollide.detect.config import DetectorConfig
    from arcollide.detect.pipeline import compute_signals

    terms = _noise_terms(2)
    t = terms.t
    base = dict(kind="rate", gain=30.0, thresholds={"rate": 1e9})
    one = compute_signals(terms, DetectorConfig(**base, rate_filter_s=0.02))
    table = compute_signals(terms, DetectorConfig(**base, rate_filter_s={"j1": 0.02, "j2": 0.02}))
    assert np.array_equal(one.rate, table.rate)
    mixed = compute_signals(terms, DetectorConfig(**base, rate_filter_s={"j1": 0.1, "j2": 0.02},
                                                  rate_estimate="second_order"))
    u = terms.tau_m  # no friction, gravity or C^T q': the observer input is the motor torque
    for j, tc in enumerate((0.1, 0.02)):
        _, want = filters.observer_and_rate(t, terms.p, u, 30.0, tc, order=2)
        np.testing.assert_allclose(mixed.rate[:, j], want[:, j], rtol=0, atol=1e-12 * np.abs(want[:, j]).max())


def test_the_residual_criterion_watches_the_residual_through_its_low_pass(tmp_path):
    """residual_filter_s low-passes what the residual criterion (and its plots) see; r itself is unchanged."""
    from arcollide.detect.config import DetectorConfig, load_detector, write_detector
    from arcollide.detect.pipeline import compute_signals
    from arcollide.errors import DetectError

    terms = _noise_terms(3)
    t = terms.t
    base = dict(kind="rate+residual", gain=30.0, thresholds={"rate": 1e9, "residual": 1e9})
    plain = compute_signals(terms, DetectorConfig(**base))
    assert plain.residual_criterion is None and plain.signal("residual") is plain.residual
    cfg = DetectorConfig(**base, residual_filter_s=0.1)
    low = compute_signals(terms, cfg)
    np.testing.assert_array_equal(low.residual, plain.residual)
    np.testing.assert_array_equal(low.signal("residual"), filters.first_order_lowpass(t, plain.residual, 0.1))
    # the white part of r falls through 1/(1 + s 0.1)
    assert np.std(np.diff(low.signal("residual"), axis=0)) < 0.1 * np.std(np.diff(plain.residual, axis=0))
    write_detector(tmp_path / "d.toml", cfg)
    assert "residual_filter_s = 0.1" in (tmp_path / "d.toml").read_text()
    assert load_detector(tmp_path / "d.toml").residual_filter_s == 0.1
    write_detector(tmp_path / "plain.toml", DetectorConfig(**base))
    assert "residual_filter_s" not in (tmp_path / "plain.toml").read_text()  # older files read as they were
    with pytest.raises(DetectError, match=r"residual_filter_s"):
        DetectorConfig(**base, residual_filter_s=-0.1)


def test_gate_and_thresholds_beside_the_observer_give_the_same_signals(monkeypatch):
    """workers=2 makes the gate, thresholds and saturation in a second thread: the same arrays."""
    import threading

    from arcollide.detect import pipeline
    from arcollide.detect.config import DetectorConfig, GateSettings

    import types

    from arcollide.errors import DetectError

    terms = _noise_terms(4)
    terms.dq_ref = terms.p * 10.0
    terms.dq = terms.p * 10.0 + np.where(np.arange(terms.n_samples) % 1000 < 100, 0.1, 0.0)[:, None]
    terms.model = types.SimpleNamespace(tau_max=np.array([3.0, 3.5]))  # effort limits: drive saturation is judged
    cfg = DetectorConfig(kind="rate+residual", gain=30.0, thresholds={"rate": 50.0, "residual": 5.0},
                         threshold_rise={"rate": 2.0}, rise_source="all", rise_hold_s=0.05, residual_filter_s=0.05,
                         gate=GateSettings(kind="velocity_error", threshold=0.05, hold_s=0.1))
    ran_in = []
    made = pipeline._gate_and_thresholds
    monkeypatch.setattr(pipeline, "_gate_and_thresholds",
                        lambda *a: ran_in.append(threading.current_thread().name) or made(*a))
    monkeypatch.setattr(pipeline, "PARALLEL_SIGNALS_MIN_SAMPLES", 1000)
    one = pipeline.compute_signals(terms, cfg)
    two = pipeline.compute_signals(dataclasses.replace(terms, cache=TermCache()), cfg, workers=2)
    assert ran_in[0] == threading.main_thread().name and ran_in[1].startswith("gate-thresholds")
    for name in ("residual", "residual_criterion", "rate", "suppressed", "saturated"):
        assert np.array_equal(getattr(one, name), getattr(two, name))
    assert np.array_equal(one.threshold_values("rate"), two.threshold_values("rate"))
    assert one.suppressed.any() and not one.suppressed.all()
    assert one.saturated.any() and not one.saturated.all()
    # an error in the second thread reaches the caller

    def failing(*args):
        raise DetectError("gate failed")

    monkeypatch.setattr(pipeline, "_gate_and_thresholds", failing)
    with pytest.raises(DetectError, match="gate failed"):
        pipeline.compute_signals(dataclasses.replace(terms, cache=TermCache()), cfg, workers=2)


def test_the_terms_of_one_detector_let_the_model_torques_go_and_detect_the_same(ar10):
    """detect of one log (run_one) drops g and C^T dq once u is formed: the same signals and events."""
    from arcollide.detect.config import load_detector
    from arcollide.detect.pipeline import detect_log
    from arcollide.logs import read_log

    from .conftest import CONFIGS, DATA

    log = read_log(DATA / "collisions_03.mcap", robot=ar10)
    fs = FrictionSet({j: JointFriction(j, "coulomb_viscous", {"Fc": 1.0, "sigma2": 0.5}) for j in ar10.joint_names})
    config = load_detector(CONFIGS / "ar10-detector.toml")  # presliding friction, rising thresholds
    kept = detect_log(log, ar10, fs, config)
    lean = detect_log(log, ar10, fs, config, keep_model_torques=False)
    assert kept.terms.gravity is not None and lean.terms.gravity is None and lean.terms.coriolis_t is None
    assert lean.events == kept.events and len(kept.events) > 0
    for name in ("residual", "rate", "suppressed"):
        assert np.array_equal(getattr(lean.signals, name), getattr(kept.signals, name))
    with pytest.raises(ValueError, match="no g\\(q\\) and C\\^T dq left"):
        lean.terms.observer_input(FrictionSetting.of("velocity"))
    assert lean.terms.observer_input(next(iter(lean.terms.cache.observer_input))) is not None  # its own: kept
