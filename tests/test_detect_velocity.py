"""The observer's velocity: the log's, or the backward difference of the positions."""

from __future__ import annotations

import numpy as np
import pytest

from arcollide.detect import DetectorConfig, compute_signals, load_detector, prepare_log, write_detector
from arcollide.errors import DetectError, LogError
from arcollide.friction import FrictionSet, JointFriction
from arcollide.logs import Reading
from arcollide.logs.derivative import backward_difference
from arcollide.logs.velocity import on_velocity, velocity_noise


def test_backward_difference_matches_a_per_sample_loop():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.5e-3, 2e-3, 300))
    q = rng.standard_normal((300, 2))
    first = np.array([0.1, -0.2])
    expected = np.empty_like(q)
    expected[0] = first
    for k in range(1, t.size):
        expected[k] = (q[k] - q[k - 1]) / (t[k] - t[k - 1])
    np.testing.assert_allclose(backward_difference(t, q, first), expected, rtol=1e-12, atol=0)


def test_velocity_noise_sees_noise_not_motion():
    t = np.arange(20_000) * 1e-3
    motion = np.sin(2 * np.pi * 0.5 * t)[:, None] * np.array([1.0, 0.0])
    noise = np.random.default_rng(1).normal(0.0, 1e-3, motion.shape)
    assert velocity_noise(motion).max() < 1e-7  # a cubic follows 0.5 Hz over 31 ms
    np.testing.assert_allclose(velocity_noise(motion + noise), 1e-3, rtol=0.1)
    assert np.isnan(velocity_noise(motion[:10])).all()


@pytest.fixture(scope="module")
def nominal_logs(sensor_model_logs):
    return {name: Reading("nominal").apply(log) for name, log in sensor_model_logs.items()}


def test_auto_takes_the_encoder_where_the_drive_velocity_is_noisy(nominal_logs):
    realistic = on_velocity(nominal_logs["realistic"], "auto")
    assert set(realistic.metadata["observer_velocity"].values()) == {"positions"}
    for figures in realistic.metadata["velocity_noise"].values():
        assert figures["positions"] < 0.05 * figures["log"]  # 7.5 mrad/s of drive noise, a 3e-7 rad encoder
    np.testing.assert_array_equal(realistic.dq[1:], np.diff(realistic.q, axis=0) / np.diff(realistic.t)[:, None])
    np.testing.assert_array_equal(realistic.dq_ref, nominal_logs["realistic"].dq_ref)
    # the clean drive's velocity is its filtered encoder difference: already the quieter one
    clean = on_velocity(nominal_logs["clean"], "auto")
    assert set(clean.metadata["observer_velocity"].values()) == {"log"}
    np.testing.assert_array_equal(clean.dq, nominal_logs["clean"].dq)
    assert on_velocity(clean, "log") is clean
    assert set(on_velocity(clean, "positions").metadata["observer_velocity"].values()) == {"positions"}
    with pytest.raises(LogError, match="unknown velocity source 'encoder'"):
        on_velocity(clean, "encoder")


def test_the_encoder_difference_quiets_the_rate_residual(sensor_model_logs, ar10):
    """On the realistic sensors the rate residual of collision-free motion is mostly drive velocity noise."""
    log = sensor_model_logs["realistic"]
    friction = FrictionSet({j: JointFriction(j, "coulomb_viscous", {"Fc": 0.0, "sigma2": 0.0})
                            for j in ar10.joint_names})
    config = DetectorConfig(kind="rate+residual", gain=50.0, thresholds={"rate": 1e3, "residual": 10.0},
                            rate_filter_s=0.01)
    quiet = log.t > 0.5
    peaks = {}
    for velocity in ("log", "auto"):
        terms = prepare_log(log, ar10, friction, Reading("nominal", velocity))
        peaks[velocity] = np.abs(compute_signals(terms, config).rate[quiet]).max(axis=0)
    # shoulder and elbow carry the most inertia, so the most drive noise (p = M dq); joint 1's peak
    # here is the nominal model's error on the true arm, the same with either velocity
    assert np.all(peaks["auto"][1:3] < peaks["log"][1:3] / 3), peaks
    assert np.all(peaks["auto"] < peaks["log"]), peaks


def test_the_detector_file_carries_its_velocity(tmp_path):
    config = DetectorConfig(kind="rate", gain=50.0, thresholds={"rate": 100.0}, velocity="auto")
    write_detector(tmp_path / "auto.toml", config)
    assert 'velocity = "auto"' in (tmp_path / "auto.toml").read_text()
    loaded = load_detector(tmp_path / "auto.toml")
    assert loaded.velocity == "auto" and loaded.reading == Reading("stamps", "auto")
    write_detector(tmp_path / "log.toml", DetectorConfig(kind="rate", gain=50.0, thresholds={"rate": 100.0}))
    assert "velocity =" not in (tmp_path / "log.toml").read_text()  # the default: written as before the key
    assert load_detector(tmp_path / "log.toml").velocity == "log"
    bad = tmp_path / "bad.toml"
    bad.write_text((tmp_path / "auto.toml").read_text().replace('velocity = "auto"', 'velocity = "encoder"'))
    with pytest.raises(DetectError, match=r"\[observer\] velocity 'encoder' is unknown"):
        load_detector(bad)


def test_tune_writes_the_velocity_its_logs_took():
    from arcollide.tune.run import velocity_choice

    names = ("a", "b")
    encoder = {"a": "positions", "b": "positions"}
    assert velocity_choice("auto", [encoder, encoder], names) == ("positions", encoder)
    assert velocity_choice("auto", [None, None], names) == ("log", {"a": "log", "b": "log"})
    mixed = {"a": "positions", "b": "log"}
    assert velocity_choice("auto", [mixed, mixed], names) == ("auto", mixed)
    assert velocity_choice("auto", [encoder, mixed], names) == ("auto", {"a": "positions", "b": "mixed"})
    assert velocity_choice("log", [encoder], names)[0] == "log"  # asked for: kept
