"""fit-model on simulated logs of a perturbed arm with a payload and unmodelled rotor inertia."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from arcollide.cli import main
from arcollide.friction import FrictionSet, JointFriction, write_friction
from arcollide.robot import load_robot
from arcollide.sim import Perturbation, make_true_robot, read_truth, simulate_collision_log, write_simulated
from arcollide.sim.sets import SAMPLE_ROBOT_SEED

from .conftest import CONFIGS, DATA


def _run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


@pytest.fixture(scope="module")
def sim_set(tmp_path_factory):
    """The bundled simulated logs, and a friction file from the truth's steady-state curves.

    The true arm has masses off by up to 20 %, an unknown 1.9 kg payload and
    rotor inertias off by up to 15 % (data/README.md).
    """
    root = tmp_path_factory.mktemp("fitmodel")
    nominal_path = CONFIGS / "ar10.toml"
    nominal = load_robot(nominal_path)
    paths = sorted(DATA.glob("free_*.mcap")) + sorted(DATA.glob("collisions_*.mcap"))
    if len(paths) < 3:
        pytest.skip("bundled data/ not present")
    truth = read_truth(paths[0].with_suffix(".truth.toml"))
    fr = truth["friction"]
    friction = FrictionSet(
        {j: JointFriction(j, "stribeck", {"Fc": fr[j]["fc"], "Fs": fr[j]["fs"], "vs": fr[j]["vs"],
                                          "delta": fr[j]["delta"], "sigma2": fr[j]["sigma2"]})
         for j in nominal.joint_names},
        {},
    )
    friction_path = write_friction(root / "friction.toml", friction)
    return root, nominal_path, paths, friction_path, truth


def test_fit_model_shrinks_residual_on_held_apart_log(sim_set, capsys):
    root, nominal_path, paths, friction_path, truth = sim_set
    out = root / "fitted.toml"
    held = [p for p in paths if p.name == "free_02.mcap"]
    code, stdout, err = _run(
        ["fit-model", *map(str, paths), "--holdout", str(held[0]), "--robot", str(nominal_path),
         "--friction", str(friction_path), "--out", str(out), "--json"], capsys,
    )
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["holdout_logs"] == [str(held[0])]
    residual = summary["residual"]["holdout"]
    assert summary["residual"]["friction"] == "presliding"
    for joint in (1, 2):  # shoulder and elbow: joint_2, joint_3
        for stat in ("rms", "max"):
            before, after = residual["nominal"][stat][joint], residual["identified"][stat][joint]
            assert after * 3.0 <= before, (joint, stat, before, after)
    # Without logs of the unloaded arm the payload mass leans on the prior (it
    # aliases with the wrist links' masses); a loose regression guard only.
    assert summary["payload"]["mass"] == pytest.approx(truth["payload"]["mass"], rel=0.5)
    assert "--unloaded" in summary["payload_mass_source"]
    true_reflected = np.array(truth["rotor"]["reflected_inertia"])
    fitted = np.array([v["reflected"] for v in summary["rotor_inertia"].values()])
    assert np.all(np.abs(fitted / true_reflected - 1.0) < 0.3), fitted / true_reflected
    # The written model is a model every command accepts, with the identified payload in it.
    model = load_robot(out)
    assert model.joint_names == load_robot(nominal_path).joint_names
    doc = tomllib.loads(out.read_text())
    assert doc["payload"]["mass"] == pytest.approx(summary["payload"]["mass"], rel=1e-6)
    assert doc["provenance"]["nominal"]["sha256"]


@pytest.fixture(scope="module")
def unloaded_log(tmp_path_factory):
    """20 s of collision-free motion of the bundled true arm with its payload taken off."""
    nominal = load_robot(CONFIGS / "ar10.toml")
    robot = make_true_robot(nominal, Perturbation(payload_mass=0.0), robot_seed=SAMPLE_ROBOT_SEED)
    sim = simulate_collision_log(robot, duration=20.0, n_collisions=0, seed=77)
    return write_simulated(sim, tmp_path_factory.mktemp("unloaded"), "unloaded_01", "mcap", labeled=True)


def test_bar_with_unloaded_logs(sim_set, unloaded_log, capsys):
    """Issue 8's bar on the small set: with logs of the same arm without its payload, the
    payload mass is within 10 % and every reflected rotor inertia within 15 % of the truth,
    and the held-apart residual (RMS and max) is at least 3x smaller on shoulder and elbow."""
    root, nominal_path, paths, friction_path, truth = sim_set
    held = [p for p in paths if p.name == "free_02.mcap"]
    code, stdout, err = _run(
        ["fit-model", *map(str, paths), "--holdout", str(held[0]), "--unloaded", str(unloaded_log),
         "--robot", str(nominal_path), "--friction", str(friction_path), "--out", str(root / "unl.toml"),
         "--json"], capsys,
    )
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["unloaded_logs"] == [str(unloaded_log)]
    assert summary["payload"]["mass"] == pytest.approx(truth["payload"]["mass"], rel=0.10)
    true_reflected = np.array(truth["rotor"]["reflected_inertia"])
    fitted = np.array([v["reflected"] for v in summary["rotor_inertia"].values()])
    assert np.all(np.abs(fitted / true_reflected - 1.0) < 0.15), fitted / true_reflected
    residual = summary["residual"]["holdout"]
    for joint in (1, 2):
        for stat in ("rms", "max"):
            before, after = residual["nominal"][stat][joint], residual["identified"][stat][joint]
            assert after * 3.0 <= before, (joint, stat, before, after)
    assert summary["residual"]["unloaded"]["identified"]["rms"][1] < summary["residual"]["unloaded"]["nominal"]["rms"][1]


def test_unloaded_log_given_twice_is_refused(sim_set, capsys, tmp_path):
    root, nominal_path, paths, friction_path, truth = sim_set
    code, _, err = _run(["fit-model", *map(str, paths), "--unloaded", str(paths[0]), "--robot", str(nominal_path),
                         "--friction", str(friction_path), "--out", str(tmp_path / "m.toml")], capsys)
    assert code == 2
    assert err.count("\n") == 1 and str(paths[0]) in err and "--unloaded" in err
    assert not (tmp_path / "m.toml").exists()


def test_too_little_motion_names_the_parameters(sim_set, tmp_path, capsys):
    root, nominal_path, paths, friction_path, _ = sim_set
    from arcollide.logs import read_log, write_log

    log = read_log(paths[0])
    still = log.take(slice(0, 1500))  # a second and a half: far too little motion
    short = write_log(still, tmp_path / "still.csv")
    code, _, err = _run(
        ["fit-model", str(short), "--robot", str(nominal_path), "--friction", str(friction_path),
         "--out", str(tmp_path / "m.toml")], capsys,
    )
    assert code == 2
    assert "collision-free moving time" in err or "too little motion" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.toml").exists()


def test_model_joints_must_match_the_logs(sim_set, capsys, tmp_path):
    root, _, paths, friction_path, _ = sim_set
    code, _, err = _run(
        ["fit-model", str(paths[0]), "--robot", str(CONFIGS / "ur5e.urdf"), "--friction", str(friction_path),
         "--out", str(tmp_path / "m.urdf")], capsys,
    )
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "shoulder_pan_joint" in err
    assert not (tmp_path / "m.urdf").exists()


def test_inconsistent_nominal_model_is_named(sim_set, capsys, tmp_path):
    root, nominal_path, paths, friction_path, _ = sim_set
    bad = tmp_path / "bad.toml"
    text = nominal_path.read_text().replace("inertia = [0.0066199, 0.002625, 0.0066199", "inertia = [0.0001, 0.002625, 0.0066199")
    bad.write_text(text)
    code, _, err = _run(
        ["fit-model", str(paths[0]), "--robot", str(bad), "--friction", str(friction_path),
         "--out", str(tmp_path / "m.toml")], capsys,
    )
    assert code == 2 and "link_4" in err and "physically" in err


def test_unidentified_parameters_say_what_motion_would_excite_them():
    from types import SimpleNamespace

    from arcollide.fitmodel import _unidentified_key_parameters
    from arcollide.robot.regressor import n_parameters

    model = load_robot(CONFIGS / "ar10.toml")
    nothing = SimpleNamespace(identified=lambda: np.zeros(n_parameters(model), dtype=bool))
    missing = _unidentified_key_parameters(nothing, model)
    assert len(missing) == model.n + 1
    assert missing[0].startswith("payload mass (move joints 2 and 3")
    assert all("accelerate and decelerate" in m for m in missing[1:])
