"""Simulated log files: formats, labels, truth, determinism, CLI, and the bundled data."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from arcollide.cli import cli
from arcollide.logs.labels import read_labels
from arcollide.logs.readwrite import read_log
from arcollide.sim import (
    PHASES,
    make_sample_data,
    read_manifest,
    read_truth,
    simulate_collisions,
)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def nominal(ar10):
    return ar10


@pytest.fixture(scope="module")
def robot(true_ar10):
    return true_ar10


@pytest.fixture(scope="module")
def collision_dir(robot, tmp_path_factory):
    out = tmp_path_factory.mktemp("coll")
    simulate_collisions(robot, out, n_logs=1, duration=8.0, n_collisions=1, seed=11, progress=False)
    return out


def test_collision_log_labels_and_truth_agree(collision_dir, nominal):
    path = collision_dir / "collisions_01.mcap"
    log = read_log(path)
    assert log.joint_names == nominal.joint_names
    assert log.dq_ref is not None and log.q_ref is not None
    assert 7900 < log.n_samples <= 8000  # 1 kHz, a few dropped samples at most
    steps = np.diff(log.t)
    assert steps.min() > 0 and 0.0009 < np.median(steps) < 0.0011
    labels = read_labels(path)
    truth = read_truth(collision_dir / "collisions_01.truth.toml")
    assert len(labels) == len(truth["collisions"]) == 1
    for i, row in enumerate(truth["collisions"]):
        assert labels.start[i] == pytest.approx(row["start"])
        assert labels.end[i] == pytest.approx(row["end"])
        assert row["kind"] in ("impact", "push")
        assert row["phase"] in PHASES
        assert 5.0 <= row["peak_force"] <= 150.0
        assert row["peak_tau_ext_max"] == pytest.approx(max(row["peak_tau_ext"]))
        assert len(row["peak_tau_ext"]) == nominal.n
        duration = row["end"] - row["start"]
        assert (0.01 <= duration <= 0.05) if row["kind"] == "impact" else (0.2 <= duration <= 2.0)
    assert labels.column("peak_tau_ext") is not None
    # truth: friction per joint, model error, payload, rotor inertia
    assert set(truth["friction"]) >= set(nominal.joint_names)
    assert truth["friction"]["joint_2"]["fs"] > truth["friction"]["joint_2"]["fc"]
    assert 1.0 <= truth["payload"]["mass"] <= 2.0
    assert len(truth["rotor"]["reflected_inertia"]) == nominal.n
    assert set(truth["links"]) == set(nominal.joint_names)


def test_same_seed_same_bytes_other_seed_other_bytes(robot, collision_dir, tmp_path):
    simulate_collisions(robot, tmp_path / "a", n_logs=1, duration=8.0, n_collisions=1, seed=11, progress=False)
    simulate_collisions(robot, tmp_path / "b", n_logs=1, duration=8.0, n_collisions=1, seed=12, progress=False)
    for name in ("collisions_01.mcap", "collisions_01.labels.csv", "collisions_01.truth.toml"):
        assert _sha(tmp_path / "a" / name) == _sha(collision_dir / name)
    assert _sha(tmp_path / "b" / "collisions_01.mcap") != _sha(collision_dir / "collisions_01.mcap")


def test_cli_free_logs_as_csv_and_bad_input(tmp_path):
    runner = CliRunner()
    robot = str(ROOT / "configs" / "ar10.toml")
    result = runner.invoke(cli, ["simulate", "collisions", "--free", "--n-logs", "1", "--duration", "6",
                                 "--format", "csv", "--robot", robot, "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    log = read_log(tmp_path / "free_01.csv")
    assert log.duration > 5.9
    labels = read_labels(tmp_path / "free_01.csv")
    assert labels is not None and labels.collision_free
    # user mistakes are one-line errors (exit 2 through the console entry point)
    from arcollide.cli import main

    for args in (["simulate", "sweeps", "--joints", "joint_9", "--robot", robot, "--out", str(tmp_path)],
                 ["simulate", "sweeps", "--speeds", "fast", "--robot", robot, "--out", str(tmp_path)],
                 ["simulate", "collisions", "--duration", "8", "--collisions", "9", "--robot", robot,
                  "--out", str(tmp_path)],
                 ["simulate", "collisions", "--log-rate", "300", "--robot", robot, "--out", str(tmp_path)],
                 ["simulate", "collisions", "--mass-error", "1.5", "--robot", robot, "--out", str(tmp_path)]):
        with pytest.raises(SystemExit) as exc:
            main(args)
        assert exc.value.code == 2


def test_bundled_files_match_their_manifest():
    """MANIFEST is the integrity check of the committed files (no computation, so no CPU dependence)."""
    manifest = read_manifest(DATA)
    on_disk = {p.name for p in DATA.iterdir() if p.is_file() and p.name not in ("MANIFEST", "README.md")}
    assert set(manifest) == on_disk
    for name, digest in manifest.items():
        assert _sha(DATA / name) == digest, name
    total = sum(p.stat().st_size for p in DATA.iterdir() if p.is_file())
    assert total < 20e6


# Regeneration on another CPU (or with other numpy/scipy builds) is not bit for bit: vectorized exp/sin
# kernels differ in the last bit, and the closed loop (controller, plant, LuGre) carries that along. On
# this machine, disabling numpy's AVX-512 kernels moves positions by up to 13 encoder counts, velocities by
# 3e-4 rad/s and torques by up to 0.30 N m (0.9 of the shoulder's noise sigma, 0.33 N m) over 62 s. What
# must not move at all is what is drawn from the seed: sample times, dropped samples, the trajectory, the
# collisions. The tolerances are physical, from the log's own truth file:
POSITION_COUNTS = 50  # encoder steps: 15 urad on the shoulder, 1.5 % of a typical tracking error
VELOCITY_COUNTS = 20  # position steps per velocity-filter time constant (the velocity's resolution)
TORQUE_SIGMAS = 4.0   # torque noise sigmas (plus two current steps) for one sample, 0.5 sigma in RMS


def _assert_close_tree(a, b, where):
    """Truth documents: structure, strings, integers equal; floats to 1e-4 relative (closed-loop peaks)."""
    if isinstance(a, dict):
        assert set(a) == set(b), where
        for k in a:
            _assert_close_tree(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_close_tree(x, y, f"{where}[{i}]")
    elif isinstance(a, float):
        assert b == pytest.approx(a, rel=1e-4, abs=1e-9), where
    else:
        assert a == b, where


@pytest.mark.parametrize("stem", ["free_02", "collisions_01"])
def test_bundled_data_regenerates_within_physical_tolerances(nominal, tmp_path, stem):
    """Regenerating a bundled log gives the same samples, labels and truth, up to the closed loop's last bits."""
    make_sample_data(nominal, tmp_path, only=stem, progress=False)
    truth = read_truth(DATA / f"{stem}.truth.toml")
    _assert_close_tree(truth, read_truth(tmp_path / f"{stem}.truth.toml"), stem)

    ref, new = read_labels(DATA / f"{stem}.mcap"), read_labels(tmp_path / f"{stem}.mcap")
    assert len(ref) == len(new)
    np.testing.assert_array_equal(ref.start, new.start)  # collision times come from the seed alone
    np.testing.assert_array_equal(ref.end, new.end)
    for col in ("kind", "link", "site", "phase", "peak_force"):
        np.testing.assert_array_equal(ref.column(col), new.column(col), err_msg=col)
    if len(ref):
        np.testing.assert_allclose(new.column("peak_tau_ext"), ref.column("peak_tau_ext"), rtol=1e-4, atol=2e-3)

    a, b = read_log(DATA / f"{stem}.mcap"), read_log(tmp_path / f"{stem}.mcap")
    assert a.n_samples == b.n_samples and a.joint_names == b.joint_names  # dropped samples: seed
    np.testing.assert_allclose(b.t, a.t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.q_ref, a.q_ref, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.dq_ref, a.dq_ref, rtol=0, atol=1e-9)
    sensors = truth["sensors"]
    step = np.asarray(sensors["position_step"])
    sigma = np.asarray(sensors["torque_noise"])
    assert np.all(np.abs(b.q - a.q) <= POSITION_COUNTS * step), "q"
    assert np.all(np.abs(b.dq - a.dq) <= VELOCITY_COUNTS * step / sensors["velocity_tau"]), "dq"
    dtau = np.abs(b.tau - a.tau)
    assert np.all(dtau <= TORQUE_SIGMAS * sigma + 2 * np.asarray(sensors["torque_step"])), "tau"
    assert np.all(np.sqrt(np.mean(dtau**2, axis=0)) <= 0.5 * sigma), "tau rms"
