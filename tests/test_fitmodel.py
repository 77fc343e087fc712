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
    assert (summary["time_base"], summary["velocity"]) == ("auto", "auto")  # as tune's, by default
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
    # the report's fit-model page takes the log as fit-model did, so its figures are the summary's
    from arcollide.friction import load_friction
    from arcollide.identify import RESIDUAL_GAIN
    from arcollide.report.fitmodel_page import model_residual, residual_settings, summary_reading

    page = model_residual(held[0], load_robot(nominal_path), model, load_friction(friction_path),
                          *residual_settings(summary, RESIDUAL_GAIN), reading=summary_reading(summary))
    np.testing.assert_allclose(page.rms_identified, residual["identified"]["rms"], rtol=1e-6)  # model file: rounded
    np.testing.assert_allclose(page.max_nominal, residual["nominal"]["max"], rtol=1e-6)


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

    from arcollide.identify.run import _unidentified_key_parameters
    from arcollide.identify.fit import KeyParameter, key_parameter_indices
    from arcollide.identify.regressor import parameter_labels

    model = load_robot(CONFIGS / "ar10.toml")
    labels = parameter_labels(model)
    weak = [KeyParameter(name=labels[k], label=labels[k], index=k, unit="", value=0.0, nominal=0.0,
                         standard_error=float("inf"), status="not excited") for k in key_parameter_indices(model)]
    missing = _unidentified_key_parameters(SimpleNamespace(key_parameters=weak), model)
    assert len(missing) == model.n + 1
    assert missing[0].startswith("payload.m: ") and "(move joints 2 and 3" in missing[0]
    assert all("accelerate and decelerate" in m for m in missing[1:])


def test_rotor_inertia_seen_only_with_its_link_is_reported_as_that_group(sim_set, capsys):
    """The shoulder lift's rotor trades one for one with link 2's inertia about the joint axis: fit-model
    flags the rotor as not identified and reports the group, which the logs recover within three of its
    standard errors (the elbow's rotor is identified on its own, within three standard errors too)."""
    from arcollide.identify.regressor import nominal_parameters, parameter_labels
    from arcollide.sim.sets import SAMPLE_ROBOT_SEED

    root, nominal_path, paths, friction_path, truth = sim_set
    held = [p for p in paths if p.name == "free_02.mcap"]
    summary_path = root / "grouped.json"
    code, stdout, err = _run(
        ["fit-model", *map(str, paths), "--holdout", str(held[0]), "--robot", str(nominal_path),
         "--friction", str(friction_path), "--out", str(root / "grouped.toml"), "--summary", str(summary_path)],
        capsys,
    )
    assert code == 0, err
    summary = json.loads(summary_path.read_text())
    nominal = load_robot(nominal_path)
    labels = parameter_labels(nominal)
    true_theta = nominal_parameters(make_true_robot(nominal, Perturbation(), robot_seed=SAMPLE_ROBOT_SEED).true_model)

    lift = summary["rotor_inertia"]["joint_2"]
    assert lift["status"] == "grouped" and lift["reflected_std"] is None
    group = lift["determined"]
    assert {"joint_2.rotor", "link_2.Izz"} <= set(group["terms"])
    assert group["terms"]["joint_2.rotor"] == 1.0 and group["terms"]["link_2.Izz"] == pytest.approx(1.0)
    true_group = sum(c * true_theta[labels.index(k)] for k, c in group["terms"].items())
    assert group["std"] > 0
    assert abs(group["value"] - true_group) < 3.0 * group["std"], (group, true_group)
    assert any(item.startswith("reflected rotor inertia of joint_2: not identified on its own")
               for item in summary["unidentified_key_parameters"])
    elbow = summary["rotor_inertia"]["joint_3"]
    assert elbow["status"] == "identified"
    assert abs(elbow["reflected"] - truth["rotor"]["reflected_inertia"][2]) < 3.0 * elbow["reflected_std"]
    # the text says the same: the group with its value, the rotor not identified
    assert "joint_2.rotor + link_2.Izz" in stdout
    assert "joint_2: " in stdout and "not identified on its own" in stdout
    from arcollide.report.fitmodel_page import summary_lines

    page = " ".join(" ".join(summary_lines(summary)).split())  # lines wrapped anywhere
    assert "joint_2 not identified on its own (grouped" in page and "joint_3 0." in page
    assert "reflected rotor inertia of joint_2: not identified on its own; the logs determine" in page
    # the written model is the fit's split of the group: its torques are what the fit found
    doc = tomllib.loads((root / "grouped.toml").read_text())
    assert doc["provenance"]["key_parameters"]["joint_2.rotor"]["status"] == "grouped"


@pytest.mark.parametrize("samples, what", [(500, "0.5 s"), (2000, "2.0 s")])
def test_short_log_is_named_with_the_time_fit_model_needs(sim_set, tmp_path, capsys, samples, what):
    """0.5 s used to end in "no collision-free sample to estimate from" and 2 s in a message that named the
    robot file; both now name the log and say how much fit-model needs."""
    from arcollide.logs import read_log, write_log

    root, nominal_path, paths, friction_path, _ = sim_set
    short = write_log(read_log(paths[0]).take(slice(0, samples)), tmp_path / "short.csv")
    code, _, err = _run(["fit-model", str(short), "--robot", str(nominal_path), "--friction", str(friction_path),
                         "--out", str(tmp_path / "m.toml")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    message = err.strip().removeprefix("arcollide: error: ")
    assert message.startswith(f"{short}: too short")
    assert str(nominal_path) not in message
    assert f"in {what} of log" in message
    # the settings the code uses: 5 s of moving time in all, 1 s of observer start-up per log
    assert "at least 5 s of collision-free moving time" in message and "longer than 1 s" in message
    assert not (tmp_path / "m.toml").exists()


def test_presliding_estimate_at_the_edge_of_its_range_is_a_warning(sim_set, tmp_path, capsys, monkeypatch):
    """A search range far below the arm's presliding distances ends every estimate on its top point:
    fit-model says so in its text and in its JSON."""
    from arcollide.detect import presliding

    monkeypatch.setattr(presliding, "GRID_RAD", np.geomspace(1e-8, 1e-7, 3))
    root, nominal_path, paths, friction_path, _ = sim_set
    summary_path = tmp_path / "fit.json"
    code, stdout, err = _run(["fit-model", *map(str, paths[:3]), "--holdout", str(paths[2]),
                              "--robot", str(nominal_path), "--friction", str(friction_path),
                              "--out", str(tmp_path / "m.toml"), "--summary", str(summary_path)], capsys)
    assert code == 0, err
    summary = json.loads(summary_path.read_text())
    edges = summary["residual"]["presliding"]["at_search_edge"]
    assert edges == {j: "top" for j in summary["joints"]}
    assert len(summary["warnings"]) == len(summary["joints"])
    assert all("the top of the range searched" in w for w in summary["warnings"])
    assert stdout.count("warning: presliding distance of joint_") == len(summary["joints"])
    from arcollide.report.fitmodel_page import summary_lines

    page = " ".join(" ".join(summary_lines(summary)).split())  # lines wrapped anywhere
    assert page.count("warning: presliding distance of joint_") == len(summary["joints"])


def test_an_output_in_the_other_format_is_refused_before_the_fit(tmp_path, capsys):
    """A URDF's fitted model is written as a URDF: --out model.toml ends at once, naming --out and the
    nominal file (not after the fit, nor naming the temporary file it writes to)."""
    friction = tmp_path / "friction.toml"
    model = load_robot(CONFIGS / "ur5e.urdf")
    write_friction(friction, FrictionSet({j: JointFriction(j, "coulomb_viscous", {"Fc": 1.0, "sigma2": 0.5})
                                          for j in model.joint_names}))
    out = tmp_path / "model.toml"
    code, _, err = _run(["fit-model", str(DATA / "free_01.mcap"), "--robot", str(CONFIGS / "ur5e.urdf"),
                         "--friction", str(friction), "--out", str(out)], capsys)
    assert code == 2
    assert err.strip() == (f"arcollide: error: --out {out}: the model came from a URDF "
                           f"({CONFIGS / 'ur5e.urdf'}), so the output must be .urdf")
    assert not out.exists() and not list(tmp_path.glob(".model*"))
