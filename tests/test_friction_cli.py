"""`arcollide fit-friction`: friction file, --json summary, plots, exit 2 on bad input."""

import json
from pathlib import Path

import numpy as np
import pytest

from arcollide.cli import main
from arcollide.friction import evaluate, load_friction
from arcollide.friction.synthetic import relative_rms_error, sweep_log
from arcollide.logs import write_log
from arcollide.robot import load_robot
from arcollide.robot.dynamics import gravity_torque

ROBOT = Path(__file__).resolve().parents[1] / "configs" / "ar10.toml"
DIP = {"Fc": 11.0, "Fs": 20.0, "vs": 0.08, "delta": 1.5, "sigma2": 12.0}
LINEAR = {"Fc": 0.6, "Fs": 0.7, "vs": 0.1, "delta": 2.0, "sigma2": 5.0}
HOME = [0.0, -0.5, 1.0, -0.5, 0.6, 0.0]


@pytest.fixture(scope="module")
def robot():
    return load_robot(ROBOT)


def _sweep(robot, joint, truth, **kw):
    return sweep_log(
        "stribeck", truth, joint=joint, n_joints=6, joint_names=robot.joint_names,
        held=HOME, q_range=(HOME[joint] - 0.5, HOME[joint] + 0.5),
        gravity=lambda q: gravity_torque(robot, q), **kw,
    )


@pytest.fixture(scope="module")
def logs(tmp_path_factory, robot):
    d = tmp_path_factory.mktemp("sweeps")
    paths = {}
    j2 = _sweep(robot, 1, DIP, seed=1)
    j5 = _sweep(robot, 4, LINEAR, seed=2)
    paths["j2"] = write_log(j2, d / "sweep_joint_2.parquet") or d / "sweep_joint_2.parquet"
    paths["j5"] = write_log(j5, d / "sweep_joint_5.csv") or d / "sweep_joint_5.csv"
    first_negative = np.flatnonzero(j2.dq_ref[:, 1] < 0)[0]
    paths["one_way"] = d / "one_way.parquet"
    write_log(j2.take(slice(0, first_negative)), paths["one_way"])
    paths["few"] = d / "few.parquet"
    write_log(_sweep(robot, 1, DIP, seed=3, speeds=[0.1, 0.5]), paths["few"])
    paths["short"] = d / "short.parquet"
    write_log(sweep_log("stribeck", DIP, joint=1, n_joints=6, joint_names=robot.joint_names,
                        held=HOME, speeds=[0.4, 0.6, 0.8, 1.0], q_range=(-0.54, -0.46),
                        accel=20.0, seed=4), paths["short"])
    return {k: Path(v) for k, v in paths.items()}


def _run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def test_fit_two_joints_json_and_plots(logs, tmp_path, capsys):
    out = tmp_path / "friction.toml"
    plots = tmp_path / "plots"
    code, stdout, err = _run(
        ["fit-friction", logs["j2"], logs["j5"], "--robot", ROBOT, "--out", out,
         "--plots", plots, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(stdout)
    assert set(doc["joints"]) == {"joint_2", "joint_5"}
    for name, truth in (("joint_2", DIP), ("joint_5", LINEAR)):
        j = doc["joints"][name]
        assert {"model", "params", "rms", "r2", "n_plateaus", "points"} <= set(j)
        assert j["n_plateaus"] == 20 and len(j["points"]) == 10
        for p in j["points"]:
            assert {"v", "measured", "spread", "fitted"} <= set(p)
            assert p["fitted"] == pytest.approx(evaluate(j["model"], j["params"], np.array([p["v"]]))[0])
        assert relative_rms_error(j["model"], j["params"], "stribeck", truth, 0.01, 1.5) < 0.03
        # The data were made with the model's own gravity.
        assert j["gravity"]["rms"] < 0.15
    fs = load_friction(out)
    assert fs.joint_names == ("joint_2", "joint_5")
    assert fs.joints["joint_2"].params == doc["joints"]["joint_2"]["params"]
    assert fs.joints["joint_2"].gravity_check["rms"] == doc["joints"]["joint_2"]["gravity"]["rms"]
    prov = fs.provenance
    assert [Path(i["path"]).name for i in prov["inputs"]] == ["sweep_joint_2.parquet", "sweep_joint_5.csv"]
    assert all(len(i["sha256"]) == 64 for i in prov["inputs"])
    assert prov["robot"]["sha256"] and prov["toolkit_version"]
    names = sorted(p.name for p in plots.iterdir())
    assert names == sorted(f"{j}_{k}.png" for j in ("joint_2", "joint_5")
                           for k in ("sweep", "friction", "gravity"))
    assert all(p.stat().st_size > 10_000 for p in plots.iterdir())


def test_model_option_and_human_output(logs, tmp_path, capsys):
    out = tmp_path / "f.toml"
    code, stdout, err = _run(
        ["fit-friction", logs["j5"], "--robot", ROBOT, "--out", out, "--model", "coulomb_viscous",
         "--joints", "joint_5"], capsys)
    assert code == 0, err
    assert stdout.startswith("joint_5: coulomb_viscous (user)")
    assert load_friction(out).joints["joint_5"].model == "coulomb_viscous"


@pytest.mark.parametrize(
    "key, extra, message",
    [
        ("one_way", ["--joints", "joint_2"], "never reverses"),
        ("few", ["--model", "stribeck"], "found 2 speed levels .*needs at least 6"),
        ("short", ["--joints", "joint_2"], "plateaus too short"),
        ("j2", ["--joints", "joint_3"], "joint joint_3 does not move"),
        ("j2", ["--joints", "elbow"], "not joints of"),
    ],
)
def test_bad_input_exit_2_one_line_no_file(logs, tmp_path, capsys, key, extra, message):
    out = tmp_path / "friction.toml"
    code, stdout, err = _run(["fit-friction", logs[key], "--robot", ROBOT, "--out", out, *extra], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    import re

    assert re.search(message, lines[0]), lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_no_overlap_via_manual_segments(logs, tmp_path, capsys):
    from arcollide.friction import find_plateaus
    from arcollide.logs import read_log

    log = read_log(logs["j5"])
    rows = ["joint,start,end"]
    for p in find_plateaus(log, "joint_5").plateaus:
        half = p.q < 0.55 if p.direction > 0 else p.q > 0.65
        rows.append(f"joint_5,{p.t[half][0]},{p.t[half][-1]}")
    seg = tmp_path / "segments.csv"
    seg.write_text("\n".join(rows) + "\n")
    out = tmp_path / "friction.toml"
    code, _, err = _run(["fit-friction", logs["j5"], "--robot", ROBOT, "--out", out,
                         "--segments", seg], capsys)
    assert code == 2 and "do not overlap in position" in err
    assert not out.exists()


def test_missing_robot_is_one_line_exit_2(logs, tmp_path, capsys):
    # --robot is required here; newer click runs a required option's callback with None instead of
    # stopping, which once ended in a traceback from Path(None)
    out = tmp_path / "friction.toml"
    code, _, err = _run(["fit-friction", logs["j2"], "--out", out], capsys)
    assert code == 2 and "Traceback" not in err
    assert err.strip().splitlines() == ["arcollide: error: arcollide fit-friction: Missing option '--robot'."]
    assert not out.exists()
