"""arcollide sensitivity: probability and 95 % force from hand-made outcomes, force limits, the CLI, the report page.

The end-to-end run uses the bundled detector (configs/ar10-detector.toml) on
the bundled collision-free logs with the nominal AR10 and a friction fit of
the bundled sweeps (fitted once per session).
"""

from __future__ import annotations

import json
import math

import matplotlib.image as mpimg
import numpy as np
import pytest

from arcollide.cli import main
from arcollide.detect.sensitivity import (
    ForceLimit,
    check_force_limits,
    detection_curve,
    force_at_level,
    parse_forces,
    read_force_limits,
    torque_curve,
)
from arcollide.errors import DetectError
from arcollide.logs import JointLog, write_log
from arcollide.robot.dynamics import gravity_torque

from .conftest import CONFIGS, DATA

ROBOT = CONFIGS / "ar10.toml"
DETECTOR = CONFIGS / "ar10-detector.toml"
FREE = [DATA / "free_01.mcap", DATA / "free_02.mcap"]


def _run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


# -- pure summaries against hand-made outcomes -------------------------------------------
def test_detection_curve_counts_and_delays():
    forces = np.array([10, 10, 10, 10, 20, 20, 20, 20, 40, 40], dtype=float)
    detected = np.array([0, 1, 0, 0, 1, 1, 0, 1, 1, 1], dtype=bool)
    delays = np.array([np.nan, 0.030, np.nan, np.nan, 0.010, 0.020, np.nan, 0.030, 0.004, 0.006])
    at = np.array([np.nan, 8.0, np.nan, np.nan, 15.0, 17.0, np.nan, 19.0, 30.0, 34.0])
    tau = np.array([1.0, 2.0, 3.0, 4.0, 2.0, 6.0, 4.0, 8.0, 9.0, 11.0])
    curve = detection_curve([10, 20, 40, 80], forces, detected, delays, at, tau)
    assert [(c["trials"], c["detected"]) for c in curve] == [(4, 1), (4, 3), (2, 2), (0, 0)]
    assert [c["probability"] for c in curve] == [0.25, 0.75, 1.0, None]
    assert curve[1]["delay_ms"]["median"] == pytest.approx(20.0)
    assert curve[1]["delay_ms"]["p95"] == pytest.approx(29.0)  # numpy's linear percentile of 10, 20, 30 ms
    assert curve[1]["force_at_detection_n"] == pytest.approx(17.0)
    assert curve[3]["delay_ms"] == {"median": None, "p95": None}
    assert curve[1]["peak_tau_ext_n_m"]["median"] == pytest.approx(5.0)  # of 2, 6, 4, 8 N m
    assert curve[2]["peak_tau_ext_n_m"]["p95"] == pytest.approx(10.9)
    assert curve[3]["peak_tau_ext_n_m"] is None


def _rows(pairs):
    return [{"force_n": f, "trials": n, "detected": k, "probability": k / n if n else None} for f, n, k in pairs]


def test_force_at_level_is_the_start_of_the_top_run():
    # 19/20 = 0.95 counts; a dip above an early hit moves the 95 % force up
    curve = _rows([(10, 20, 12), (20, 20, 19), (30, 20, 18), (50, 20, 20), (100, 20, 19)])
    got = force_at_level(curve)
    low = got.pop("probability_low")
    assert got == {"force_n": 50, "trials": 20, "detected": 20, "probability": 1.0, "trials_at_or_above": 40}
    assert low == pytest.approx(0.05 ** (1 / 20))  # Clopper-Pearson with every trial detected: alpha^(1/n)
    assert force_at_level(_rows([(10, 20, 19), (20, 20, 20)]))["force_n"] == 10
    # the largest force below 95 %: not reached
    assert force_at_level(_rows([(10, 20, 20), (20, 20, 18)])) is None
    # forces without trials are skipped, no trials at all is not reached
    assert force_at_level(_rows([(10, 20, 10), (20, 20, 20), (40, 0, 0)]))["force_n"] == 20
    assert force_at_level(_rows([(10, 0, 0)])) is None


def test_probability_lower_bound():
    from arcollide.detect.sensitivity import probability_lower_bound

    assert probability_lower_bound(10, 10) == pytest.approx(0.05 ** 0.1)
    assert probability_lower_bound(0, 7) == 0.0 and probability_lower_bound(0, 0) is None
    # one detection in n: the bound solves 1 - (1 - p)^n = 0.05
    assert probability_lower_bound(1, 20) == pytest.approx(1 - 0.95 ** (1 / 20))


def test_torque_curve_bins():
    tau = np.array([0.5, 1.9, 2.0, 7.0, 9.99, 10.0, 60.0, 250.0])
    det = np.array([0, 1, 1, 0, 1, 1, 1, 1], dtype=bool)
    curve = torque_curve(tau, det, edges=(0.0, 2.0, 10.0, 100.0, math.inf))
    assert [(c["low_n_m"], c["high_n_m"], c["trials"], c["detected"]) for c in curve] == [
        (0.0, 2.0, 2, 1), (2.0, 10.0, 3, 2), (10.0, 100.0, 2, 2), (100.0, None, 1, 1)]
    assert force_at_level(curve, key="low_n_m")["low_n_m"] == 10.0


def test_force_limits_met_when_the_95_percent_force_is_at_or_below(ar10):
    limits = [ForceLimit("hand", 5, "quasi-static", 140.0), ForceLimit("hand", 5, "transient", 100.0),
              ForceLimit("forearm", 2, "quasi-static", 150.0), ForceLimit("chest", 3, "transient", 280.0)]
    f95 = {(5, "soft"): {"force_n": 140.0}, (5, "hard"): {"force_n": 150.0}, (2, "soft"): None,
           (3, "hard"): {"force_n": 75.0}}
    got = check_force_limits(limits, f95)
    assert [(r["region"], r["kind"], r["force_95_n"], r["met"]) for r in got] == [
        ("hand", "quasi-static", 140.0, True), ("hand", "transient", 150.0, False),
        ("forearm", "quasi-static", None, False), ("chest", "transient", 75.0, True)]


def test_force_limits_table_csv_and_toml(ar10, tmp_path):
    csv_path = tmp_path / "limits.csv"
    csv_path.write_text("region,link,kind,max_force\nhand,end_effector,transient,280\nforearm,link_3,quasi-static,160\n"
                        "upper arm,1,quasi-static,150\n")
    got = read_force_limits(csv_path, ar10)
    assert got == [ForceLimit("hand", 5, "transient", 280.0), ForceLimit("forearm", 2, "quasi-static", 160.0),
                   ForceLimit("upper arm", 1, "quasi-static", 150.0)]
    toml_path = tmp_path / "limits.toml"
    toml_path.write_text('[[limit]]\nregion = "hand"\nlink = "link_6"\nkind = "transient"\nmax_force = 280.0\n')
    assert read_force_limits(toml_path, ar10) == [ForceLimit("hand", 5, "transient", 280.0)]
    for text, fragment in (("region,link,kind,max_force\nhand,forearm,transient,280\n", "'forearm' is not a link"),
                           ("region,link,kind,max_force\nhand,9,transient,280\n", "'9' is not a link"),
                           ("region,link,kind,max_force\nhand,5,sliding,280\n", "not transient or quasi-static"),
                           ("region,link,kind,max_force\nhand,5,transient,-3\n", "max_force"),
                           ("region,link,kind\nhand,5,transient\n", "missing ['max_force']")):
        csv_path.write_text(text)
        with pytest.raises(DetectError, match="limits.csv") as exc:
            read_force_limits(csv_path, ar10)
        assert fragment in str(exc.value)


def test_parse_forces():
    assert parse_forces("50, 10,20,10") == (10.0, 20.0, 50.0)
    for text in ("", " , ", "10,0", "10,-5", "nan", "inf", "ten"):
        with pytest.raises(DetectError, match="--forces"):
            parse_forces(text)


# -- end to end -----------------------------------------------------------------------------
@pytest.fixture(scope="session")
def sweep_friction(tmp_path_factory):
    """A friction fit of the bundled sweeps, made once per session."""
    path = tmp_path_factory.mktemp("sensitivity_friction") / "friction.toml"
    with pytest.raises(SystemExit) as exc:
        main(["fit-friction", *map(str, sorted(DATA.glob("sweep_joint_*.mcap"))), "--robot", str(ROBOT),
              "--out", str(path)])
    assert exc.value.code == 0
    return path


@pytest.fixture(scope="module")
def end_effector_run(sweep_friction, tmp_path_factory):
    """One run of the command on the end effector: exit code, the JSON it wrote, its --out directory."""
    out = tmp_path_factory.mktemp("sensitivity_out")
    limits = out / "limits.csv"
    limits.write_text("region,link,kind,max_force\nhand,end_effector,quasi-static,140\n"
                      "hand,end_effector,transient,20\n")
    argv = ["sensitivity", *FREE, "--robot", ROBOT, "--friction", sweep_friction, "--detector", DETECTOR,
            "--links", "end_effector", "--seed", "0", "--force-limits", limits, "--out", out]
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    return exc.value.code, json.loads((out / "sensitivity.json").read_text()), out


def test_end_effector_95_percent_force(end_effector_run):
    """Measured: soft 20-30 N, hard 150-200 N (seeds 0-2): impacts while the gate is closed need the backstop."""
    code, doc, _ = end_effector_run
    rows = {r["kind"]: r for r in doc["force_95"]}
    assert set(rows) == {"hard", "soft"} and all(r["link"] == 5 for r in rows.values())
    soft = rows["soft"]["force_95"]
    assert soft is not None and 10.0 <= soft["force_n"] <= 75.0
    assert soft["trials"] == 20 and soft["trials_at_or_above"] >= 20
    hard = rows["hard"]["force_95"]
    hard_force = math.inf if hard is None else hard["force_n"]
    assert hard_force > soft["force_n"]
    curve = doc["by_link"][0]["kinds"]["hard"]["curve"]
    assert np.mean([c["probability"] for c in curve if c["force_n"] >= 150.0]) >= 0.85
    # exit 1: the transient limit of 20 N is not met
    assert code == 1 and doc["passed"] is False
    limits = {r["kind"]: r for r in doc["force_limits"]}
    assert limits["quasi-static"]["met"] is True and limits["transient"]["met"] is False


def test_cli_json_keys_and_out_file(end_effector_run):
    _, doc, out = end_effector_run
    for key in ("format", "inputs", "settings", "links", "joints", "trials", "passes", "by_link", "force_95",
                "by_phase", "by_joint", "overall", "false_alarms", "force_limits", "gates", "passed"):
        assert key in doc, key
    assert doc["trials"] == 9 * 2 * 20  # default grid, end effector, both kinds
    assert doc["false_alarms"]["untouched"]["alarms"] == 0
    assert set(doc["by_phase"]["hard"]) == {"standstill", "accelerating", "decelerating", "constant", "reversal"}
    saved = doc
    assert len(saved["trial_rows"]) == doc["trials"]
    row = saved["trial_rows"][0]
    for key in ("log", "kind", "shape", "link", "phase", "start", "duration_s", "peak_force_n", "peak_tau_ext",
                "detected", "delay_ms", "force_at_detection_n"):
        assert key in row, key
    # the curves count the trial rows
    hard = [r for r in saved["trial_rows"] if r["kind"] == "hard" and r["peak_force_n"] == 100.0]
    c100 = next(c for c in doc["by_link"][0]["kinds"]["hard"]["curve"] if c["force_n"] == 100.0)
    assert (c100["trials"], c100["detected"]) == (len(hard), sum(r["detected"] for r in hard))


def test_report_has_the_sensitivity_page(end_effector_run, sweep_friction, tmp_path, capsys):
    _, _, out = end_effector_run
    code, _, err = _run(["report", "--robot", ROBOT, "--friction", sweep_friction, "--detector", DETECTOR,
                         "--sensitivity", out, "--out", tmp_path / "rep", "--format", "png"], capsys)
    assert code == 0, err
    image = mpimg.imread(tmp_path / "rep" / "sensitivity.png")
    assert image.shape[0] > 500 and image.shape[1] > 800
    assert image[..., :3].std() > 0.05  # something is drawn
    assert (tmp_path / "rep" / "sensitivity_table.png").is_file()
    code, _, err = _run(["report", "--robot", ROBOT, "--friction", sweep_friction, "--detector", DETECTOR,
                         "--sensitivity", DETECTOR, "--out", tmp_path / "rep2"], capsys)
    assert code == 2 and "not a JSON sensitivity result" in err and len(err.strip().splitlines()) == 1


def test_cli_exit_0_json_and_text(sweep_friction, capsys, tmp_path):
    argv = ["sensitivity", FREE[1], "--robot", ROBOT, "--friction", sweep_friction, "--detector", DETECTOR,
            "--links", "4", "--kinds", "soft", "--forces", "300", "--trials", "4", "--max-detectable-force", "300",
            "--soft-durations", "0.5,0.6", "--soft-shapes", "clamp"]
    code, out, err = _run(argv + ["--json", "--out", tmp_path], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["passed"] is True and "trial_rows" not in doc and doc["trials"] == 4
    assert doc["gates"][0]["name"] == "max_detectable_force" and doc["gates"][0]["value"] == 300.0
    assert doc["settings"]["soft_duration_s"] == [0.5, 0.6] and doc["settings"]["soft_shapes"] == ["clamp"]
    assert doc["settings"]["hard_duration_s"] == [0.005, 0.05]  # the default
    rows = json.loads((tmp_path / "sensitivity.json").read_text())["trial_rows"]
    assert {r["shape"] for r in rows} == {"clamp"} and all(0.5 <= r["duration_s"] <= 0.6 for r in rows)
    code, out, err = _run(argv, capsys)
    assert code == 0, err
    assert "95 % force" in out and "false alarms on the untouched logs" in out


# -- bad input: exit 2, one line naming the file or option ------------------------------------
def _standstill_log(model, path):
    t = np.arange(0.0, 5.0, 1e-3)
    q = np.tile([0.0, -0.5, 1.0, -0.5, 0.6, 0.0], (t.size, 1))
    zeros = np.zeros_like(q)
    write_log(JointLog(t=t, q=q, dq=zeros, tau=gravity_torque(model, q), joint_names=model.joint_names,
                       dq_ref=zeros), path)
    return path


def test_bad_input_exit_2(ar10, sweep_friction, tmp_path, capsys):
    still = _standstill_log(ar10, tmp_path / "still.csv")
    other = tmp_path / "other-detector.toml"
    other.write_text(DETECTOR.read_text().replace("joint_", "axis_"))
    limits = tmp_path / "limits.csv"
    limits.write_text("region,link,kind,max_force\nhand,gripper,transient,280\n")
    base = ["--robot", ROBOT, "--friction", sweep_friction]
    cases = [
        (["sensitivity", still, *base, "--detector", DETECTOR], "every log is at standstill"),
        (["sensitivity", FREE[0], *base, "--detector", other], str(other)),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--force-limits", limits], "'gripper' is not a link"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--forces", ""], "--forces"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--forces", "10,0"], "--forces"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--forces", "-20"], "--forces"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--forces", "nan"], "--forces"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--links", "7"], "--links"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--phases", "sprinting"], "--phases"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--hard-durations", "0.05,0.01"], "--hard-durations"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--hard-durations", "0,0.01"], "--hard-durations"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--soft-durations", "1"], "--soft-durations"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--soft-durations", "a,b"], "--soft-durations"),
        (["sensitivity", FREE[0], *base, "--detector", DETECTOR, "--soft-shapes", "shove"], "--soft-shapes"),
        (["sensitivity", DATA / "collisions_01.mcap", *base, "--detector", DETECTOR], "collisions_01.labels.csv"),
    ]
    for argv, fragment in cases:
        code, _, err = _run(argv, capsys)
        assert code == 2, (argv, err)
        assert len(err.strip().splitlines()) == 1, err
        assert fragment in err, (fragment, err)
    # standstill alone is allowed when asked for
    code, _, err = _run(["sensitivity", still, *base, "--detector", DETECTOR, "--phases", "standstill",
                         "--links", "5", "--forces", "50", "--trials", "2"], capsys)
    assert code == 0, err


def test_a_sensitivity_file_of_a_newer_format_version_is_refused(end_effector_run, tmp_path):
    from arcollide.detect.sensitivity import FORMAT_VERSION, load_result
    from arcollide.errors import DetectError

    _, doc, out = end_effector_run
    assert load_result(out)["format_version"] == FORMAT_VERSION
    newer = tmp_path / "sensitivity.json"
    newer.write_text(json.dumps({**doc, "format_version": FORMAT_VERSION + 1}))
    with pytest.raises(DetectError, match="newer than this arcollide reads"):
        load_result(newer)


def test_report_titles_say_the_contacts_drawn():
    from arcollide.report.sensitivity_page import kind_title

    assert kind_title("hard", {}) == "hard impacts (half-sine, 5-50 ms)"  # a file from before the settings
    assert kind_title("soft", {}) == "soft pushes and clamps (0.3-2 s)"
    custom = {"hard_duration_s": [0.01, 0.05], "soft_duration_s": [0.2, 2.0], "soft_shapes": ["push"]}
    assert kind_title("hard", custom) == "hard impacts (half-sine, 10-50 ms)"
    assert kind_title("soft", custom) == "soft pushes (0.2-2 s)"
