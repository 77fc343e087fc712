"""arcollide report: page count, every PNG a valid image, the PDF readable, atomic outputs, bad input.

Uses two logs and the sweeps of the bundled data/ with a hand-written
detector (tune is not under test here), so the expected pages follow from
the labels files and from ``arcollide.detect.run`` independently of the
report code.
"""

import json
import shutil
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

from arcollide.cli import main
from arcollide.errors import LogError, ReportError

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
ROBOT = ROOT / "configs" / "ar10.toml"
LOGS = [DATA / "collisions_03.mcap", DATA / "free_02.mcap"]
SWEEPS = sorted(DATA.glob("sweep_joint_*.mcap"))
MAX_ZOOMS = 1
DPI = 40  # PNG resolution of the tests: validity, not looks

DETECTOR = """\
format = "arcollide-detector"
format_version = 1
[detector]
kind = "rate+residual"
debounce = 3
refractory_s = 0.3
[observer]
gain = 50.0
rate_filter_s = 0.01
[thresholds]
rate = 900.0
residual = 25.0
[gate]
kind = "velocity_error"
threshold = 0.05
hold_s = 0.2
applies_to = ["rate"]
"""

# tune's summary layout (arcollide.tune.run): selected and ablation rows per set
TUNE_SUMMARY = {
    "warnings": ["the thresholds are set on 0.7 min of quiet time"],
    "selected": {"training": {"recall": 0.5, "false_alarms_per_hour": 0.0, "collisions": 8, "detected": 4,
                              "false_alarms": 0, "delay_ms": {"median": 14.0, "p95": 90.0}},
                 "holdout": {"recall": 1.0, "false_alarms_per_hour": 0.0, "collisions": 4, "detected": 4,
                             "false_alarms": 0, "delay_ms": {"median": 39.0, "p95": 93.0}}},
    "ablation": [
        {"family": "residual", "training": {"recall": 0.375, "false_alarms_per_hour": 0.0,
                                            "delay_ms": {"median": 12.0, "p95": 128.0}},
         "holdout": {"recall": 0.75, "false_alarms_per_hour": 0.0, "delay_ms": {"median": 79.0, "p95": 86.0}}},
        {"family": "rate-ungated", "holdout": {"recall": 0.75, "false_alarms_per_hour": 12.5,
                                               "delay_ms": {"median": 31.0, "p95": 45.0}}},
    ],
}

pytestmark = pytest.mark.skipif(not all(p.is_file() for p in LOGS) or len(SWEEPS) < 6,
                                reason="bundled data/ not present")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    from arcollide.friction import fit_friction, robot_gravity, write_friction
    from arcollide.logs import read_log
    from arcollide.robot import load_robot

    d = tmp_path_factory.mktemp("report_inputs")
    robot = load_robot(ROBOT)
    analysis = fit_friction([read_log(p, robot=robot) for p in SWEEPS], gravity=robot_gravity(robot))
    write_friction(d / "friction.toml", analysis.friction_set)
    (d / "detector.toml").write_text(DETECTOR)
    (d / "tune.json").write_text(json.dumps(TUNE_SUMMARY))
    return {"dir": d, "friction": d / "friction.toml", "detector": d / "detector.toml", "tune": d / "tune.json",
            "analysis": analysis}


def _expected_log_pages(inputs):
    """1 overview + capped zooms per log, from the labels and detect.run (not the report code)."""
    from arcollide.detect.run import run_files
    from arcollide.logs import read_labels

    outcomes = run_files(LOGS, ROBOT, inputs["friction"], inputs["detector"], evaluate=True)
    names = []
    for o in outcomes:
        n_labels = len(read_labels(o.path))
        names.append(f"log_{o.path.stem}")
        names += [f"zoom_{o.path.stem}_collision{i + 1:02d}" for i in range(min(n_labels, MAX_ZOOMS))]
        names += [f"zoom_{o.path.stem}_false_alarm{i + 1:02d}"
                  for i in range(min(o.metrics.false_alarms, MAX_ZOOMS))]
    return names


@pytest.fixture(scope="module")
def report(inputs):
    from arcollide.report import ReportInputs, build_report

    out = inputs["dir"] / "out"
    rin = ReportInputs(logs=LOGS, robot=ROBOT, friction=inputs["friction"], detector=inputs["detector"],
                       sweeps=SWEEPS, tune_summary=inputs["tune"], friction_analysis=inputs["analysis"])
    return build_report(rin, out, ("pdf", "png"), max_zooms=MAX_ZOOMS, dpi=DPI), out


def test_pages_pngs_and_pdf(inputs, report):
    from pypdf import PdfReader

    result, out = report
    paper = ["fig01_residual_joint3", "fig02_rate_joint3", "fig03_sweep_joint_2", "fig04_friction_joint_2",
             "fig05_friction_joint_5", "fig08_joints2-5_collisions", "fig09_velocity_error"]
    expected = (["summary_inputs", "summary_metrics"] + paper + ["friction_all_joints", "friction_gravity_check"]
                + _expected_log_pages(inputs))
    assert sorted(result.pages) == sorted(expected)
    assert len(PdfReader(out / "report.pdf").pages) == len(expected)
    for name in expected:
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        img = mpimg.imread(png)
        assert img.shape[0] > 250 and img.shape[1] > 400, name
        assert float(np.std(img[..., :3])) > 0.01, f"{name} is blank"
    doc = json.loads((out / "report.json").read_text())
    assert doc["pages"] == result.pages
    assert not list(out.glob(".report-*")), "staging directory left behind"


def test_metrics_rows_match_evaluate_and_carry_the_ablation(inputs, report):
    from arcollide.detect.run import evaluate_outcomes, run_files

    result, _ = report
    ev = evaluate_outcomes(run_files(LOGS, ROBOT, inputs["friction"], inputs["detector"], evaluate=True))
    total = result.rows[0]
    assert (total.collisions, total.detected, total.false_alarms) == (
        ev.totals.collisions, ev.totals.detected, ev.totals.false_alarms)
    assert total.delay_median_ms == pytest.approx(ev.totals.delay_ms()["median"])
    names = [(r.name, r.source.rsplit(", ", 1)[-1]) for r in result.rows]
    assert ("ablation: residual", "holdout") in names and ("ablation: rate-ungated", "holdout") in names
    assert ("tune: selected", "training") in names
    row = next(r for r in result.rows if r.name == "ablation: rate-ungated")
    assert row.false_alarms_per_hour == 12.5 and row.delay_p95_ms == 45.0


def test_metrics_page_repeats_tune_warnings(report):
    from pypdf import PdfReader

    result, out = report
    page = PdfReader(out / "report.pdf").pages[result.pages.index("summary_metrics")]
    assert "tune warned: the thresholds are set on 0.7 min of quiet time" in " ".join(page.extract_text().split())


def test_fig8_picks_collisions_by_the_link_column(report):
    from arcollide.report.figures import pick_fig8_collisions

    result, _ = report
    picks = pick_fig8_collisions(result.logs)
    n = len(result.logs[0].joint_names)
    links = [int(w.label["link"]) for _, w in picks]
    labelled = [int(r["link"]) for d in result.logs for r in (d.labels or [])]
    assert set(links) <= {n - 1, 2}
    assert (n - 1 in labelled) == (n - 1 in links) and (2 in labelled) == (2 in links)


def test_failure_leaves_the_output_directory_as_it_was(inputs, report, tmp_path, monkeypatch):
    from arcollide.report import ReportInputs, build_report, figures

    _, out = report
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    bad = tmp_path / "broken.csv"
    bad.write_text("t,q_joint_1\n0,0\n")
    rin = ReportInputs(logs=[LOGS[1], bad], robot=ROBOT, friction=inputs["friction"], detector=inputs["detector"])
    with pytest.raises(LogError, match="broken.csv"):
        build_report(rin, out, ("pdf", "png"))
    # a failure while drawing, after the first pages went to the staging area
    monkeypatch.setattr(figures, "fig08", lambda logs: (_ for _ in ()).throw(ReportError("drawing failed")))
    rin = ReportInputs(logs=[LOGS[1]], robot=ROBOT, friction=inputs["friction"], detector=inputs["detector"])
    with pytest.raises(ReportError, match="drawing failed"):
        build_report(rin, out, ("pdf", "png"), max_zooms=0, dpi=DPI)
    after = {p.name: p.read_bytes() for p in out.iterdir()}
    assert after == before
    fresh = tmp_path / "fresh"
    with pytest.raises(ReportError):
        build_report(rin, fresh, ("pdf",), max_zooms=0)
    assert not (fresh / "report.pdf").exists() and not list(fresh.glob(".report-*"))


def test_rerun_replaces_pages_and_cli_json(inputs, report, tmp_path, capsys):
    """A second report into the same directory: old PNGs go, the PDF is the new one."""
    _, first = report
    out = tmp_path / "again"
    shutil.copytree(first, out)
    with pytest.raises(SystemExit) as exc:
        main(["report", str(LOGS[1]), "--robot", str(ROBOT), "--friction", str(inputs["friction"]),
              "--detector", str(inputs["detector"]), "--out", str(out), "--format", "pdf", "--json",
              "--max-zooms", "0"])
    assert exc.value.code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["png"] == [] and "log_free_02" in doc["pages"] and "log_collisions_03" not in doc["pages"]
    assert not list(out.glob("*.png"))
    from pypdf import PdfReader

    assert len(PdfReader(out / "report.pdf").pages) == len(doc["pages"])


def test_cli_bad_inputs_exit_2_with_one_line(inputs, tmp_path, capsys):
    args = ["report", str(LOGS[1]), "--robot", str(ROBOT), "--friction", str(inputs["friction"]),
            "--detector", str(inputs["detector"]), "--out", str(tmp_path / "o")]
    cases = [
        (args + ["--format", "svg"], "--format"),
        (args[:6] + ["--detector", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")], "missing.toml"),
        (args + ["--tune-summary", str(inputs["friction"])], "not a JSON tune summary"),
        (args + ["--fit-model-summary", str(tmp_path / "nope.json")], "nope.json"),
        (["report", str(tmp_path / "none.mcap")] + args[2:], "No such file"),
    ]
    for argv, needle in cases:
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2, argv
        err = capsys.readouterr().err.strip()
        assert needle in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "o" / "report.pdf").exists()


def test_a_switched_off_threshold_is_labelled_not_drawn():
    # tune writes inf for a joint no training collision reaches: no line, a note instead
    import matplotlib.pyplot as plt

    from arcollide.report.figures import _threshold_line

    fig, axes = plt.subplots(1, 3)
    _threshold_line(axes[0], np.array([2.0, np.inf]), 1, (0.0, 1.0), None)
    times = np.linspace(0.0, 1.0, 5)
    _threshold_line(axes[1], (times, np.column_stack([np.full(5, 2.0), np.full(5, np.inf)])), 1, (0.0, 1.0), None)
    _threshold_line(axes[2], np.array([2.0, np.inf]), 0, (0.0, 1.0), None)
    for ax in axes[:2]:
        assert [t.get_text() for t in ax.texts] == ["threshold off"] and not ax.lines
    assert not axes[2].texts and len(axes[2].lines) == 2
    plt.close(fig)


def test_a_per_joint_gate_shades_each_joint_with_its_own_spans():
    from dataclasses import replace

    from arcollide.detect import load_detector
    from arcollide.friction import FrictionSet, JointFriction
    from arcollide.report.logdata import analyse_log
    from arcollide.robot import load_robot

    root = Path(__file__).resolve().parents[1]
    model = load_robot(root / "configs" / "ar10.toml")
    friction = FrictionSet({j: JointFriction(j, "coulomb_viscous", {"Fc": 1.0, "sigma2": 1.0}) for j in model.joint_names})
    cfg = load_detector(root / "configs" / "ar10-detector.toml")
    gate = replace(cfg.gate, kind="velocity_error", threshold=0.01, hold_s=0.1, applies_to=("rate",))
    data = {per_joint: analyse_log(root / "data" / "collisions_03.mcap", model, friction,
                                   cfg.with_changes(gate=replace(gate, per_joint=per_joint)))
            for per_joint in (False, True)}
    assert data[False].joint_gate_spans is None and data[False].gate_spans
    per = data[True].joint_gate_spans
    assert len(per) == model.n and all(isinstance(s, list) for s in per)
    # each joint is suppressed less often than the arm as a whole, and some joints differ
    total = [sum(b - a for a, b in s) for s in per]
    assert max(total) <= sum(b - a for a, b in data[True].gate_spans) + 1e-9
    assert len({round(x, 3) for x in total}) > 1
