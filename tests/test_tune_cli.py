"""`arcollide tune`: the search on a small simulated set, the accuracy bar as far as a
small set can show it, evaluate reproducing the recorded figures, exit 2 on bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from arcollide.cli import main
from arcollide.detect import load_detector
from arcollide.friction import write_friction
from arcollide.robot import load_robot
from arcollide.sim import simulate_collision_log, write_simulated
from tests.true_friction import true_steady_friction

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "ar10.toml"
# small, fast search space: every family, a few values each
SPACE = ["--gains", "25,50", "--rate-filters", "0.02,0.05", "--rate-estimates", "first_order,second_order",
         "--standstill", "presliding,deadband",
         "--velocity-error-thresholds", "0.01", "--target-accel-thresholds", "0.05",
         "--holds", "0.3", "--debounce", "1,3", "--rises", "0,1", "--max-candidates", "200"]


def _run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return exc.value.code, out, err


@pytest.fixture(scope="session")
def simset(tmp_path_factory, true_ar10):
    """Training and held-out logs of one true arm (truth seed 0), other seeds for held-out.

    The friction file is the true LuGre steady-state curve (fit-friction is
    tested on its own): identification error is not what these tests are about.
    """
    root = tmp_path_factory.mktemp("tune_sim")
    robot = true_ar10  # conftest: the simulator's default true AR10
    write_friction(root / "friction.toml", true_steady_friction(robot))
    sets = {}
    for split, seed in (("train", 101), ("test", 202)):
        d = root / split
        paths = []
        for i in range(2):
            sim = simulate_collision_log(robot, duration=13.0, n_collisions=3, seed=seed, index=i,
                                         force_range=(20.0, 150.0))
            paths.append(write_simulated(sim, d, f"collisions_{i + 1:02d}", "mcap", labeled=True))
        sim = simulate_collision_log(robot, duration=10.0, n_collisions=0, seed=seed + 1, index=0)
        paths.append(write_simulated(sim, d, "free_01", "mcap", labeled=True))
        sets[split] = [Path(p) for p in paths]
    return {"root": root, "friction": Path(root / "friction.toml"), **sets}


@pytest.fixture(scope="session")
def tuned(simset, tmp_path_factory):
    out = tmp_path_factory.mktemp("tuned") / "detector.toml"
    summary = out.with_suffix(".json")
    argv = ["tune", *simset["train"], "--robot", ROBOT, "--friction", simset["friction"], "--out", out,
            "--summary", summary, *sum((["--holdout", p] for p in simset["test"]), []), *SPACE]
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    assert exc.value.code == 0
    return out, json.loads(summary.read_text())


def test_output_file_has_provenance_metrics_and_ablation(tuned, simset):
    out, summary = tuned
    cfg = load_detector(out)
    prov = cfg.provenance
    assert prov["created_by"] == "arcollide tune"
    assert len(prov["inputs"]["logs"]) == 3 and all(len(e["sha256"]) == 64 for e in prov["inputs"]["logs"])
    assert "detectors" in prov["search_space"]
    assert cfg.training["training"]["false_alarms"] == 0
    families = {row["family"] for row in cfg.training["ablation"]}
    assert {"torque", "residual", "rate-ungated"} <= families
    assert {row["family"] for row in summary["ablation"]} == families
    # the rate filter choices within the selected family: one T or one per joint, first or second order
    choices = [row for row in summary["ablation"] if "name" in row]
    selected = summary["selected"]["candidate"]
    assert choices and len({row["family"] for row in choices}) == 1
    if selected["kind"] in ("rate", "rate+residual"):
        assert choices[0]["family"] == selected["family"]
    for row in choices:
        assert row["name"].startswith(row["family"] + ", ")
        assert row["rate_estimate"] == row["candidate"]["rate_estimate"]
        gain, tc = row["candidate"]["gain"], row["candidate"]["rate_filter_s"]
        assert row["per_joint_filters"] == (isinstance(gain, list) or isinstance(tc, list))
        for values, allowed in ((gain, {25.0, 50.0}), (tc, {0.02, 0.05})):
            values = values if isinstance(values, list) else [values] * len(load_robot(ROBOT).joint_names)
            assert len(values) == len(load_robot(ROBOT).joint_names) and set(values) <= allowed
    assert len({(row["rate_estimate"], row["per_joint_filters"]) for row in choices}) == len(choices)
    assert summary["search"]["per_joint_filter_candidates"] > 0
    assert cfg.settle_s > 0
    # tuned on the nominal period where the samples are uniform (the default), and written so
    assert summary["search"]["time_base"] == cfg.time_base == "auto"
    assert 'time_base = "auto"' in out.read_text()
    # --velocity auto (the default): the bundled (clean) drives' velocity is the quieter on every joint of
    # every log, and the detector says so (no key: the log's velocity)
    assert summary["search"]["velocity"] == "auto"
    assert set(summary["search"]["velocity_per_joint"].values()) == {"log"}
    assert summary["search"]["velocity_written"] == cfg.velocity == "log"
    assert "velocity =" not in out.read_text()
    # every threshold positive and per joint
    for crit, thr in cfg.thresholds.items():
        assert set(thr) == set(load_robot(ROBOT).joint_names) and min(thr.values()) > 0
    # the summary states a soft gate's factor as the detector file has it (null: hard or no gate)
    factors = cfg.closed_factors(load_robot(ROBOT).joint_names)
    doc = summary["selected"]["closed_factor"]
    if cfg.gate.kind == "none" or np.all(np.isinf(factors)):
        assert doc is None
    else:
        assert list(doc.values()) == factors.tolist() and min(doc.values()) >= 1


def test_no_training_false_alarm_by_construction(tuned):
    _, summary = tuned
    assert summary["selected"]["training"]["false_alarms"] == 0
    for row in summary["ablation"]:
        assert row["training"]["false_alarms"] == 0
    assert all(r["false_alarms"] == 0 for r in summary["selected"]["training_per_log"])


def test_evaluate_reproduces_recorded_figures(tuned, simset, capsys):
    out, _ = tuned
    cfg = load_detector(out)
    for key, logs in (("training", simset["train"]), ("holdout", simset["test"])):
        code, text, err = _run(["evaluate", *logs, "--robot", ROBOT, "--friction", simset["friction"],
                                "--detector", out, "--json"], capsys)
        assert code == 0, err
        totals = json.loads(text)["totals"]
        rec = cfg.training[key]
        for name in ("collisions", "detected", "false_alarms"):
            assert totals[name] == rec[name], (key, name)
        assert totals["delay_ms"]["median"] == pytest.approx(rec["delay_ms"]["median"])


def test_bar_on_small_held_out_set(tuned):
    """The issue's bar as far as a small set can show it, on logs the thresholds were not
    set on: every collision of at least 20 N m peak external torque found, 90 % of those
    of 10-20 N m, no false alarm, hard impacts found within 15 ms (median) / 40 ms (p95)."""
    _, summary = tuned
    held = summary["selected"]["holdout"]
    bins = held["recall_by_peak_tau_ext"]
    big = [bins[b] for b in ("20-50", ">50") if bins[b]["collisions"]]
    assert big, "the set should contain collisions of at least 20 N m"
    assert held["false_alarms"] == 0
    assert sum(b["detected"] for b in big) == sum(b["collisions"] for b in big)
    mid = bins["10-20"]
    assert mid["detected"] >= 0.9 * mid["collisions"]
    hard = held["hard_impact_delay_ms"]
    if hard is not None:
        assert hard["median"] <= 15.0 and hard["p95"] <= 40.0


def test_held_out_figures_are_real_detections(tuned):
    """Held-out figures come from logs the thresholds never saw: every detection lies
    in a label window and has a delay inside it (plus tolerance)."""
    _, summary = tuned
    held = summary["selected"]["holdout"]
    assert held["collisions"] == 6 and held["detected"] >= 1
    assert held["delay_ms"]["max"] <= 1000.0 * (max(0.0, 2.0) + 0.1)


def test_summary_bins_and_phases_count_every_collision(tuned):
    _, summary = tuned
    for key in ("training", "holdout"):
        fig = summary["selected"][key]
        assert sum(b["collisions"] for b in fig["recall_by_peak_tau_ext"].values()) == fig["collisions"]
        assert sum(p["collisions"] for p in fig["recall_by_phase"].values()) == fig["collisions"]
        assert "unknown" not in fig["recall_by_phase"]


def test_json_summary_and_text(simset, tmp_path, capsys):
    out = tmp_path / "d.toml"
    base = ["tune", *simset["train"][:1], simset["train"][2], "--robot", ROBOT, "--friction", simset["friction"],
            "--out", out, "--detectors", "rate", "--gates", "none", "--gains", "50", "--rate-filters", "0.01",
            "--rate-estimates", "first_order",
            "--standstill", "deadband", "--deadbands", "auto", "--debounce", "1", "--rises", "0",
            "--margin", "1.2"]
    code, text, err = _run([*base, "--json"], capsys)
    assert code == 0, err
    doc = json.loads(text)
    assert doc["search"]["candidates"] == 1
    assert doc["selected"]["candidate"]["kind"] == "rate"
    assert doc["selected"]["cross_validation"] is not None  # two logs: leave-one-log-out possible
    # joints no training collision reaches are switched off: null in the summary, inf in the file
    off = doc["selected"]["switched_off"]["rate"]
    assert off and doc["search"]["switch_off_unreached"] is True
    assert all(doc["selected"]["thresholds"]["rate"][j] is None for j in off)
    assert all(load_detector(out).thresholds["rate"][j] == float("inf") for j in off)
    code, text, err = _run(base, capsys)
    assert code == 0 and "recall by peak external joint torque" in text and "ablation" in text
    assert "off" in next(l for l in text.splitlines() if l.startswith("thresholds:"))
    assert "remain on the training logs" not in text  # no training false alarm left
    # the threshold-raising check ran out of steps: the text says so
    from arcollide.tune import format_summary

    doc["selected"]["training"]["false_alarms"] = 2
    assert "warning: 2 false alarm(s) remain on the training logs" in format_summary(doc)
    code, text, err = _run([*base, "--json", "--watch-all-joints"], capsys)
    assert code == 0, err
    watched = json.loads(text)
    assert watched["selected"]["switched_off"]["rate"] == []
    assert all(v is not None for v in watched["selected"]["thresholds"]["rate"].values())


# -- bad input: exit 2, one line ------------------------------------------------


def _bad(argv, capsys):
    code, out, err = _run(argv, capsys)
    assert code == 2, (out, err)
    lines = [l for l in err.strip().splitlines() if l]
    assert len(lines) == 1, err
    return lines[0]


def test_no_labeled_log(simset, tmp_path, capsys):
    log = tmp_path / "unlabeled.mcap"
    shutil.copy(simset["train"][0], log)
    line = _bad(["tune", log, "--robot", ROBOT, "--friction", simset["friction"], "--out", tmp_path / "x.toml"], capsys)
    assert "no labeled log" in line and not (tmp_path / "x.toml").exists()


def test_no_collision_free_time(simset, tmp_path, capsys):
    log = tmp_path / "covered.mcap"
    shutil.copy(simset["train"][0], log)
    (tmp_path / "covered.labels.csv").write_text("start,end\n0.0,12.99\n")
    line = _bad(["tune", log, "--robot", ROBOT, "--friction", simset["friction"], "--out", tmp_path / "x.toml",
                 *SPACE], capsys)
    assert "no collision-free time" in line


def test_label_window_longer_than_log(simset, tmp_path, capsys):
    log = tmp_path / "long.mcap"
    shutil.copy(simset["train"][0], log)
    (tmp_path / "long.labels.csv").write_text("start,end\n0.5,40.0\n")
    line = _bad(["tune", log, "--robot", ROBOT, "--friction", simset["friction"], "--out", tmp_path / "x.toml"], capsys)
    assert "long.labels.csv" in line and "longer than its log" in line


@pytest.mark.parametrize("option,value,word", [("--detectors", "rate,magic", "unknown detector 'magic'"),
                                               ("--gates", "none,psychic", "unknown gate 'psychic'"),
                                               ("--gate-scopes", "arm,wrist", "unknown scope 'wrist'"),
                                               ("--margin", "0.9", "margin"),
                                               ("--gains", "50,abc", "--gains")])
def test_unknown_search_space_values(simset, tmp_path, capsys, option, value, word):
    line = _bad(["tune", simset["train"][2], "--robot", ROBOT, "--friction", simset["friction"],
                 "--out", tmp_path / "x.toml", option, value], capsys)
    assert word in line


def test_jobs_give_the_same_detector(simset, tmp_path, capsys):
    common = [*simset["train"], "--robot", ROBOT, "--friction", simset["friction"], "--detectors", "rate,residual",
              "--gates", "none,target", "--gains", "50", "--rate-filters", "0.02", "--standstill", "deadband",
              "--target-accel-thresholds", "0.05", "--holds", "0.3", "--debounce", "1", "--rises", "0", "--json"]
    docs = []
    for jobs in (1, 2):
        code, text, err = _run(["tune", *common, "--out", tmp_path / f"d{jobs}.toml", "--jobs", jobs], capsys)
        assert code == 0, err
        docs.append(json.loads(text)["selected"])
    assert docs[0]["candidate"] == docs[1]["candidate"]
    assert docs[0]["thresholds"] == docs[1]["thresholds"]
    assert docs[0]["training"]["detected"] == docs[1]["training"]["detected"]


def test_summary_warns_when_the_quiet_time_is_short(tuned):
    from arcollide.tune.run import QUIET_TIME_ADVISED_S, quiet_time_warnings

    _, summary = tuned
    quiet = summary["search"]["quiet_s"]
    assert quiet < QUIET_TIME_ADVISED_S  # the test set is a few seconds long
    assert summary["warnings"] == quiet_time_warnings(quiet)
    assert f"{quiet / 60:.1f} min of quiet time" in summary["warnings"][0]
    assert quiet_time_warnings(QUIET_TIME_ADVISED_S) == []


def test_presliding_estimate_at_the_edge_of_its_range_is_a_warning(simset, tmp_path, capsys, monkeypatch):
    """A search range far below the arm's presliding distances ends every estimate on its top point:
    tune warns in its text and its JSON, and the report repeats it beside the distances."""
    from arcollide.detect import presliding

    monkeypatch.setattr(presliding, "GRID_RAD", np.geomspace(1e-8, 1e-7, 3))
    out, summary_path = tmp_path / "detector.toml", tmp_path / "summary.json"
    code, stdout, err = _run(["tune", *simset["train"], "--robot", ROBOT, "--friction", simset["friction"],
                              "--out", out, "--summary", summary_path, "--detectors", "rate", "--gains", "25",
                              "--rate-filters", "0.02", "--standstill", "presliding", "--gates", "none",
                              "--debounce", "1", "--rises", "0", "--margin", "1.2", "--max-candidates", "4"],
                             capsys)
    assert code == 0, err
    summary = json.loads(summary_path.read_text())
    names = list(load_robot(ROBOT).joint_names)
    assert summary["search"]["presliding"]["at_search_edge"] == {j: "top" for j in names}
    edge = [w for w in summary["warnings"] if w.startswith("presliding distance of ")]
    assert len(edge) == len(names) and all("the top of the range searched" in w for w in edge)
    assert stdout.count("warning: presliding distance of joint_") == len(names)


def test_report_warns_beside_presliding_distances_at_the_edge_of_the_search():
    """The report's detector settings show the distances; one at the top of the range searched (10 mrad)
    gets a warning line, one inside it none."""
    from arcollide.detect.presliding import GRID_RAD
    from arcollide.report.summary import detector_lines

    config = load_detector(ROOT / "configs" / "ar10-detector.toml")
    names = list(load_robot(ROBOT).joint_names)
    inside = {j: 3e-4 for j in names}
    assert not [line for line in detector_lines(config.with_changes(presliding=inside), names) if "warning" in line]
    edge = dict(inside, joint_3=float(GRID_RAD[-1]))
    lines = detector_lines(config.with_changes(presliding=edge), names)
    warned = [line for line in lines if line.startswith("warning:")]
    assert len(warned) == 1 and "joint_3 is 10 mrad, the top of the range searched" in warned[0]
