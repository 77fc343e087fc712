"""The sensor models: the clean one unchanged, the realistic one at a real arm's levels.

The realistic levels are checked by the measure they were taken with on the
real log (standard deviation of the signal minus a 31-sample cubic
Savitzky-Golay fit), against the real log's band widened by a factor of 2.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.signal import savgol_filter

from arcollide.errors import SimError
from arcollide.sim import REALISTIC, SensorConfig, SimSettings, sensor_model
from arcollide.sim.sensors import (
    drive_filter,
    late_stamps,
    recorder_queue,
    stamps_and_keep,
    velocity_noise,
)

ROBOT = Path(__file__).resolve().parents[1] / "configs" / "ar10.toml"
# the real log's levels (Franka Panda, 1 kHz, collision-free exciting trajectory)
REAL_VELOCITY_NOISE = (5e-3, 7e-3)  # rad/s, every joint
REAL_TORQUE_NOISE = (0.03, 0.25)  # N m, over the joints
REAL_STEP_STD = 0.2e-3  # s
REAL_GAPS_PER_S = 504 / 20.5


def sg_noise(x: np.ndarray) -> np.ndarray:
    return np.std(x - savgol_filter(x, 31, 3, axis=0), axis=0)


@pytest.fixture(scope="module")
def logs(sensor_model_logs):
    return sensor_model_logs


def test_clean_model_is_the_default_config():
    assert sensor_model("clean") == SensorConfig()
    assert not SensorConfig().realistic_parts
    assert REALISTIC.realistic_parts
    assert sensor_model("realistic", jitter=None) == REALISTIC  # None keeps the model's value
    assert sensor_model("realistic", drop_prob=0.0).drop_prob == 0.0


def test_drive_filter_matches_a_per_sample_loop():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((500, 3))
    y0 = np.array([0.5, -1.0, 2.0])
    beta = 1.0 / 3.0
    expected = np.empty_like(x)
    y = y0.copy()
    for k in range(x.shape[0]):
        y = y + beta * (x[k] - y)
        expected[k] = y
    np.testing.assert_allclose(drive_filter(x, beta, y0), expected, rtol=1e-12, atol=1e-12)


def test_recorder_queue_matches_a_per_sample_loop():
    rng = np.random.default_rng(1)
    arrival = np.arange(2000) * 1e-3 + np.where(rng.random(2000) < 0.05, rng.uniform(0, 8e-3, 2000), 0.0)
    expected = np.empty_like(arrival)
    last = -np.inf
    for k, a in enumerate(arrival):
        last = max(a, last + 0.7e-3)
        expected[k] = last
    np.testing.assert_allclose(recorder_queue(arrival, 0.7e-3), expected, rtol=0, atol=1e-12)


def test_velocity_noise_has_the_stated_std_and_sg_level():
    rng = np.random.default_rng(2)
    noise = velocity_noise(200_000, 2, 1e-3, REALISTIC, rng)
    np.testing.assert_allclose(noise.std(axis=0), REALISTIC.velocity_noise, rtol=0.03)
    # the drive filter's correlation (about 2.5 samples): the SG measure keeps 0.80 of the std
    assert np.all((sg_noise(noise) > 5.6e-3) & (sg_noise(noise) < 6.4e-3))
    # started stationary: the first samples are as noisy as the rest
    many = velocity_noise(50, 4000, 1e-3, REALISTIC, np.random.default_rng(3))
    np.testing.assert_allclose(many[0].std(), REALISTIC.velocity_noise, rtol=0.05)


def test_realistic_velocity_noise_lands_in_the_real_band(logs):
    lo, hi = REAL_VELOCITY_NOISE
    level = sg_noise(logs["realistic"].dq)
    assert np.all((level > lo) & (level < hi)), level  # inside the real band itself
    assert np.all(sg_noise(logs["clean"].dq) < lo / 10)  # the clean model: motion, hardly noise


def test_torque_noise_within_a_factor_2_of_the_real_band(logs):
    lo, hi = REAL_TORQUE_NOISE
    for name in ("clean", "realistic"):
        level = sg_noise(logs[name].tau)
        assert np.all((level > lo / 2) & (level < 2 * hi)), (name, level)


def test_realistic_stamps_late_on_uniform_samples(logs):
    log = logs["realistic"]
    steps = np.diff(log.t)
    assert REAL_STEP_STD / 2 < steps.std() < 2 * REAL_STEP_STD
    assert steps.min() >= 0.7e-3 - 1e-9  # the recorder's catch-up step
    gaps_per_s = (steps > 1.5 * np.median(steps)).sum() / log.duration
    assert REAL_GAPS_PER_S / 2 < gaps_per_s < 2 * REAL_GAPS_PER_S
    assert 2e-3 < steps.max() <= 8e-3 + 1.3e-3  # several ms late, at most late_max plus a period
    clean = np.diff(logs["clean"].t)
    assert clean.std() < 0.05e-3 and clean.min() > 0.5e-3


def test_late_stamps_come_back_to_the_samples_instants():
    rng = np.random.default_rng(4)
    n = 20_000
    arrival, keep = stamps_and_keep(n, 1e-3, REALISTIC, rng)
    t = late_stamps(arrival[keep], 1e-3, REALISTIC, rng)
    lateness = t - np.arange(n)[keep] * 1e-3
    assert lateness.min() > -0.3e-3 - 1e-12  # never earlier than the clean jitter's clip
    assert 4e-3 < lateness.max() <= REALISTIC.late_max + 0.3e-3 + 1e-9
    # most stamps are on time: the backlog clears within tens of samples
    assert np.mean(lateness < 0.1e-3) > 0.8
    assert np.all(np.diff(t) >= REALISTIC.catch_up_step - 1e-12)


def test_sensor_model_errors():
    with pytest.raises(SimError, match="unknown sensor model 'noisy'"):
        sensor_model("noisy")
    with pytest.raises(SimError, match="late-stamp probability"):
        sensor_model("realistic", late_prob=0.7)
    with pytest.raises(SimError, match="velocity-noise must not be negative"):
        sensor_model("clean", velocity_noise=-1.0)
    with pytest.raises(SimError, match="late-max"):
        SensorConfig(late_min=2e-3, late_max=1e-3)
    with pytest.raises(SimError, match="catch-up step"):
        SimSettings(sensors=sensor_model("realistic", catch_up_step=1.5e-3)).decimation()
    with pytest.raises(SimError, match="catch-up step"):
        late_stamps(np.arange(10) * 1e-3, 1e-3, sensor_model("realistic", catch_up_step=1e-3),
                    np.random.default_rng(0))


def _main(args, capsys):
    from arcollide.cli import main

    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def test_cli_realistic_sensors_and_bad_values(tmp_path, capsys):
    from arcollide.logs import inspect_log
    from arcollide.sim import read_truth

    code, out, err = _main(["simulate", "collisions", "--free", "--n-logs", "1", "--duration", "5",
                            "--sensors", "realistic", "--robot", ROBOT, "--out", tmp_path], capsys)
    assert code == 0, err
    truth = read_truth(tmp_path / "free_01.truth.toml")["sensors"]
    assert truth["velocity_noise"] == REALISTIC.velocity_noise and truth["late_prob"] == REALISTIC.late_prob
    assert truth["drop_prob"] == REALISTIC.drop_prob
    info = inspect_log(tmp_path / "free_01.mcap")
    assert info["sampling"]["kind"] == "uniform"
    for args, fragment in (
        (["--sensors", "noisy"], "'--sensors'"),
        (["--sensors", "realistic", "--late-prob", "0.7"], "late-stamp probability"),
        (["--velocity-noise", "nan"], "not a finite number"),
        (["--velocity-noise", "-0.01"], "velocity-noise must not be negative"),
    ):
        code, out, err = _main(["simulate", "collisions", "--free", "--n-logs", "1", "--duration", "5",
                                "--robot", ROBOT, "--out", tmp_path / "bad", *args], capsys)
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1, err
        assert fragment in err, err
        assert not (tmp_path / "bad").exists() or not any((tmp_path / "bad").iterdir())
