"""Uniform samples with jittered stamps versus jittered sampling, and the nominal time base."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from arcollide._windows import ahead_min
from arcollide.errors import LogError
from arcollide.logs import JointLog
from arcollide.logs.timebase import (
    elapsed_periods,
    followed_share,
    nominal_times,
    on_time_base,
    place_dropped,
    sampling,
)
from arcollide.sim import REALISTIC
from arcollide.sim.sensors import late_stamps, stamps_and_keep

PERIOD = 1e-3
STEP = 3e-7  # encoder count, rad


def _motion(times: np.ndarray) -> np.ndarray:
    """Three joints of smooth motion (rad), read by a 3e-7 rad encoder."""
    q = np.stack([0.8 * np.sin(2 * np.pi * 0.3 * times), 0.5 * np.sin(2 * np.pi * 0.45 * times + 1.0),
                  0.3 * np.cos(2 * np.pi * 0.2 * times)], axis=1)
    return np.round(q / STEP) * STEP


def _grid_and_stamps(n: int, seed: int, drops=(), jitter=0.2e-3):
    """True sample instants on the grid (some dropped) and their jittered stamps."""
    rng = np.random.default_rng(seed)
    k = np.delete(np.arange(n), list(drops))
    grid = k * PERIOD
    stamps = grid + np.clip(rng.normal(0.0, jitter, k.size), -0.45 * PERIOD, 0.45 * PERIOD)
    stamps[0] = 0.0
    return k, grid, stamps


def test_numpy_window_filters_match_scipy_ndimage():
    """The timebase's window filters are numpy (info reads logs without scipy's start-up): against scipy's."""
    from scipy.ndimage import median_filter, minimum_filter1d, uniform_filter1d

    from arcollide.logs.timebase import _centred, _running_median

    rng = np.random.default_rng(4)
    for n in (1, 2, 14, 15, 16, 200):
        x = rng.standard_normal(n)
        for size in {1, 2, 5, 14, 15, min(n, 15)}:
            size = min(size, n)
            np.testing.assert_array_equal(_running_median(x, size), median_filter(x, size=size, mode="nearest"))
        for size in (1, 3, 8, 40):
            np.testing.assert_array_equal(ahead_min(x, size),
                                          minimum_filter1d(x, min(size, n), origin=-(min(size, n) // 2),
                                                           mode="nearest"))
    z = rng.standard_normal((300, 3))
    np.testing.assert_allclose(_centred(z), z - uniform_filter1d(z, 5, axis=0, mode="nearest"), rtol=0, atol=1e-14)


def test_dropped_samples_keep_their_gap():
    k, grid, stamps = _grid_and_stamps(5000, seed=1, drops=(100, 2000, 2001, 4000))
    counts = elapsed_periods(stamps)
    np.testing.assert_array_equal(counts, k)  # a gap of two periods stays two, of three stays three
    times, period, counts = nominal_times(stamps)
    np.testing.assert_allclose(period, PERIOD, rtol=1e-5)
    np.testing.assert_allclose(times, grid, rtol=0, atol=5e-6)  # back on the instants, not the stamps
    assert np.abs(stamps - grid).max() > 0.3e-3


def test_nominal_time_equals_stamps_without_jitter():
    k = np.delete(np.arange(4000), [7, 1500, 1501, 3999 - 2])
    stamps = 12.5 + k * 2e-3  # a log that starts at 12.5 s, 500 Hz, drops included
    times, period, counts = nominal_times(stamps)
    np.testing.assert_allclose(times, stamps, rtol=0, atol=1e-12 * 20)
    np.testing.assert_array_equal(counts, k)
    assert sampling(stamps, _motion(stamps - 12.5))["kind"] == "regular"


def test_late_stamps_are_not_dropped_samples():
    rng = np.random.default_rng(5)
    n = 30_000
    arrival, keep = stamps_and_keep(n, PERIOD, REALISTIC, rng)
    stamps = late_stamps(arrival[keep], PERIOD, REALISTIC, rng)
    steps = np.diff(stamps)
    assert (steps > 1.5e-3).sum() > 20 * (~keep).sum()  # most long steps are late stamps, not gaps
    truth = np.flatnonzero(keep)
    counts = elapsed_periods(stamps)
    assert counts[-1] == truth[-1]
    # a sample dropped while the recorder works off a backlog cannot be placed within the backlog
    # from the stamps: those samples may be one period off, no others
    wrong = counts != truth
    lateness = stamps - truth * PERIOD
    assert wrong.sum() < 1e-3 * stamps.size
    assert np.all(lateness[wrong] > 0.5e-3)
    times, _, _ = nominal_times(stamps)
    np.testing.assert_allclose(times[~wrong], truth[~wrong] * PERIOD, rtol=0, atol=2e-6)


def test_the_positions_place_the_drops_the_stamps_misplace():
    # the first realistic recording (30 s) whose stamps alone put some drop a period off: found by
    # search, not by a fixed seed, so another numpy's random streams cannot leave the test without one
    for seed in range(5, 60):
        rng = np.random.default_rng(seed)
        arrival, keep = stamps_and_keep(30_000, PERIOD, REALISTIC, rng)
        stamps = late_stamps(arrival[keep], PERIOD, REALISTIC, rng)
        truth = np.flatnonzero(keep)
        counts = elapsed_periods(stamps)
        wrong = counts != truth
        if wrong.any():
            break
    assert wrong.sum() > 0  # the stamps alone misplace some of the drops
    # the positions, sampled on the period, say where each of those drops was
    q = _motion(truth * PERIOD)
    times, _, placed = nominal_times(stamps, q)
    np.testing.assert_array_equal(placed, truth)
    np.testing.assert_allclose(times, truth * PERIOD, rtol=0, atol=2e-6)
    # at standstill they cannot tell: the stamps' count stays
    np.testing.assert_array_equal(nominal_times(stamps, np.zeros((stamps.size, 3)))[2], counts)


def test_place_dropped_moves_a_drop_to_the_double_step():
    truth = np.delete(np.arange(200), 120)  # sample 120 dropped
    q = _motion(truth * PERIOD)
    counts = truth.copy()
    counts[110:120] += 1  # as the stamps count it: at the backlog's first sample, ten samples early
    np.testing.assert_array_equal(place_dropped(counts, q, window=40), truth)
    np.testing.assert_array_equal(place_dropped(counts, q, window=5), counts)  # beyond the window: kept
    # a step of three periods is left as it is, and no drop moves onto it
    three = np.delete(np.arange(200), [146, 150, 151])
    misplaced = three.copy()
    misplaced[141:146] += 1  # the single drop before it counted five samples early
    placed = place_dropped(misplaced, _motion(three * PERIOD), window=40)
    np.testing.assert_array_equal(placed, three)


def test_place_dropped_keeps_a_drop_the_stamps_placed_right():
    # two drops, the first where the stamps put it, the second 22 samples late where the joint moves faster:
    # the first must not be moved onto the second's true place
    steps = np.ones(799, dtype=np.int64)
    steps[[100, 330]] = 2
    truth = np.concatenate([[0], np.cumsum(steps)])
    stamped = steps.copy()
    stamped[330], stamped[352] = 1, 2
    counts = np.concatenate([[0], np.cumsum(stamped)])
    t = truth * PERIOD
    q = np.round((0.5 * 5.0 * t**2 + 0.2 * t)[:, None] / STEP) * STEP  # accelerating
    np.testing.assert_array_equal(place_dropped(counts, q, window=250), truth)


def test_followed_share_closed_form_on_a_ramp():
    _, grid, stamps = _grid_and_stamps(2000, seed=2)
    counts = np.arange(2000)
    # a constant speed: the second difference is exactly v (h_k+1 - h_k) at the stamps, exactly 0 on the grid
    share, se, triples = followed_share(stamps, 0.5 * stamps[:, None], counts)
    assert share == pytest.approx(1.0, abs=1e-9) and triples > 1900
    share, se, _ = followed_share(stamps, 0.5 * grid[:, None], counts)
    assert share == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("jitter", [20e-6, 0.2e-3])
def test_hand_made_logs_of_each_kind(jitter):
    k, grid, stamps = _grid_and_stamps(20_000, seed=3, drops=(500, 9000), jitter=jitter)
    uniform = sampling(stamps, _motion(grid))
    assert uniform["kind"] == "uniform", uniform
    assert abs(uniform["followed_share"]) < 0.05 and uniform["missing_samples"] == 2
    jittered = sampling(stamps, _motion(stamps))
    assert jittered["kind"] == "jittered", jittered
    assert abs(jittered["followed_share"] - 1.0) < 0.05
    standing = sampling(stamps, np.zeros((stamps.size, 3)))
    assert standing["kind"] == "undetermined" and standing["followed_share"] is None


@pytest.fixture(scope="module")
def simulated(sensor_model_logs):
    return sensor_model_logs


@pytest.mark.parametrize("name", ["clean", "realistic"])
def test_both_sensor_models_sample_uniformly(simulated, name):
    # the simulator records the drives' values at exact control instants in both models; only the
    # stamps jitter (20 us in the clean model, late stamps in the realistic one)
    log = simulated[name]
    found = sampling(log.t, log.q)
    assert found["kind"] == "uniform", found
    assert found["missing_samples"] == log.metadata["dropped_samples"]
    assert found["followed_share_se"] < 0.01


def test_on_time_base(simulated):
    log = simulated["realistic"]
    assert on_time_base(log, "stamps") is log
    nominal = on_time_base(log, "nominal")
    np.testing.assert_allclose(nominal.t, nominal_times(log.t)[0], rtol=0, atol=0)
    assert nominal.metadata["time_base"] == "nominal"
    np.testing.assert_array_equal(nominal.q, log.q)
    assert on_time_base(log, "auto").metadata["time_base"] == "nominal"
    k, grid, stamps = _grid_and_stamps(5000, seed=4)
    jittered = JointLog(t=stamps, q=_motion(stamps), dq=np.zeros((stamps.size, 3)), tau=np.zeros((stamps.size, 3)),
                        joint_names=("a", "b", "c"))
    auto = on_time_base(jittered, "auto")
    assert auto.metadata["time_base"] == "stamps"
    np.testing.assert_array_equal(auto.t, stamps)
    with pytest.raises(LogError, match="unknown time base 'grid'"):
        on_time_base(log, "grid")


def test_info_says_which_sampling(tmp_path, capsys):
    import json

    from arcollide.cli import main
    from arcollide.logs import write_log

    k, grid, stamps = _grid_and_stamps(6000, seed=6, drops=(3000,))
    zeros = np.zeros((stamps.size, 3))
    for name, q in (("uniform", _motion(grid)), ("jittered", _motion(stamps))):
        write_log(JointLog(t=stamps, q=q, dq=zeros, tau=zeros, joint_names=("a", "b", "c")), tmp_path / f"{name}.csv")
    with pytest.raises(SystemExit) as exc:
        main(["info", str(tmp_path / "uniform.csv"), str(tmp_path / "jittered.csv")])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    # the share is noise about 0 (1e-6 here): its sign and last digits follow the CPU's sin, so a band
    followed = re.search(r"Sampling:    uniform samples, jittered stamps \(positions follow ([-+]?[0-9.]+)", text)
    assert followed is not None and abs(float(followed.group(1))) < 0.05
    assert "Sampling:    jittered sampling (the samples follow the stamps)" in text
    assert "Nominal:     period 1.000000 ms; 1 samples missing by it" in text
    with pytest.raises(SystemExit) as exc:
        main(["info", str(tmp_path / "uniform.csv"), str(tmp_path / "jittered.csv"), "--json"])
    doc = json.loads(capsys.readouterr().out)
    found = {Path(entry["path"]).stem: entry["sampling"] for entry in doc["logs"]}
    assert found["uniform"]["kind"] == "uniform" and found["jittered"]["kind"] == "jittered"
    assert found["uniform"]["missing_samples"] == 1


def test_a_log_slower_than_the_look_ahead_is_counted_sample_by_sample():
    # at 1 Hz the 0.25 s look-ahead holds no further sample: each sample's window is itself
    t = np.arange(50) * 1.0 + np.random.default_rng(0).normal(0.0, 0.01, 50)
    np.testing.assert_array_equal(elapsed_periods(t), np.arange(50))
    np.testing.assert_array_equal(nominal_times(t)[2], np.arange(50))


_THREADS_PROBE = """
import hashlib
import numpy as np
from arcollide.logs.timebase import nominal_times
rng = np.random.default_rng(5)
t = 3.0 + np.arange(20_000) * 1e-3 + np.abs(rng.normal(0.0, 2e-4, 20_000))  # differed in its last bit
times, period, _ = nominal_times(t)
print(repr(period), hashlib.sha256(times.tobytes()).hexdigest())
"""


def test_nominal_times_do_not_follow_the_blas_thread_count():
    # a dask worker runs one BLAS thread, a --jobs process as many as the machine has cores: the time
    # base (and so every event time) must be the same to the bit in both
    import os
    import subprocess
    import sys

    def run(threads):
        env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads),
                   MKL_NUM_THREADS=str(threads))
        res = subprocess.run([sys.executable, "-c", _THREADS_PROBE], capture_output=True, text=True, env=env,
                             timeout=120)
        assert res.returncode == 0, res.stderr
        return res.stdout.split()

    assert run(1) == run(2)
