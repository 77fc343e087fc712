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
from arcollide.robot import load_robot
from arcollide.sim import (
    PHASES,
    Perturbation,
    make_sample_data,
    make_true_robot,
    read_manifest,
    read_truth,
    simulate_collisions,
)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def nominal():
    return load_robot(ROOT / "configs" / "ar10.toml")


@pytest.fixture(scope="module")
def robot(nominal):
    return make_true_robot(nominal, Perturbation(), robot_seed=0)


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


def test_bundled_data_regenerates_bit_for_bit(nominal, tmp_path):
    """Regenerating the shortest bundled log gives the committed bytes (MANIFEST)."""
    manifest = read_manifest(DATA)
    assert "free_02.mcap" in manifest
    make_sample_data(nominal, tmp_path, only="free_02", progress=False)
    for name in ("free_02.mcap", "free_02.labels.csv", "free_02.truth.toml"):
        assert _sha(tmp_path / name) == manifest[name], name
        assert _sha(DATA / name) == manifest[name], name
    total = sum(p.stat().st_size for p in DATA.iterdir() if p.is_file())
    assert total < 20e6
