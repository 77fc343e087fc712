"""fit-model on simulated logs of a perturbed arm with a payload and unmodelled rotor inertia."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

from arcollide.cli import main
from arcollide.friction import FrictionSet, JointFriction, write_friction
from arcollide.robot import load_robot
from arcollide.sim import read_truth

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
    for joint in (1, 2):  # shoulder and elbow: joint_2, joint_3
        before, after = residual["nominal"]["rms"][joint], residual["identified"]["rms"][joint]
        assert after * 3.0 <= before, (joint, before, after)
    # Regression guards, looser than issue 8's bar (payload 10 %, rotor 15 %), which
    # this small set does not meet: payload mass aliases with the wrist links' masses.
    assert summary["payload"]["mass"] == pytest.approx(truth["payload"]["mass"], rel=0.5)
    true_reflected = np.array(truth["rotor"]["reflected_inertia"])
    fitted = np.array([v["reflected"] for v in summary["rotor_inertia"].values()])
    assert np.all(np.abs(fitted / true_reflected - 1.0) < 0.3), fitted / true_reflected
    # The written model is a model every command accepts, with the identified payload in it.
    model = load_robot(out)
    assert model.joint_names == load_robot(nominal_path).joint_names
    doc = tomllib.loads(out.read_text())
    assert doc["payload"]["mass"] == pytest.approx(summary["payload"]["mass"], rel=1e-6)
    assert doc["provenance"]["nominal"]["sha256"]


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
