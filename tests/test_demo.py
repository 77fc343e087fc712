"""arcollide demo: the whole pipeline on a reduced copy of data/ (smoke test), and its split rule."""

import json
import os
from pathlib import Path

import pytest

from arcollide.cli import main

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
ROBOT = ROOT / "configs" / "ar10.toml"
KEEP = ["collisions_01", "collisions_02", "free_01", "free_02"] + [f"sweep_joint_{i}" for i in range(1, 7)]

pytestmark = pytest.mark.skipif(not all((DATA / f"{s}.mcap").is_file() for s in KEEP),
                                reason="bundled data/ not present")


def _reduced_data(dest: Path) -> Path:
    """Links to part of data/: 6 sweeps, 2 collision logs, 2 collision-free logs."""
    dest.mkdir()
    for stem in KEEP:
        for p in DATA.glob(f"{stem}.*"):
            os.symlink(p, dest / p.name)
    return dest


def test_split_holds_apart_the_last_log_of_each_group(tmp_path):
    from arcollide.demo import split_data

    split = split_data(_reduced_data(tmp_path / "d"))
    assert [p.stem for p in split.sweeps] == [f"sweep_joint_{i}" for i in range(1, 7)]
    assert [p.stem for p in split.train] == ["collisions_01", "free_01"]
    assert [p.stem for p in split.holdout] == ["collisions_02", "free_02"]
    assert [p.stem for p in split.fit_model_holdout] == ["free_02"]


def test_demo_smoke(tmp_path, capsys):
    data = _reduced_data(tmp_path / "data")
    out = tmp_path / "demo"
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--data", str(data), "--out", str(out), "--robot", str(ROBOT), "--format", "pdf",
              "--max-candidates", "24", "--no-nominal", "--sensitivity-trials", "3", "--json"])
    assert exc.value.code == 0
    doc = json.loads(capsys.readouterr().out)
    for name in ("friction.toml", "model.toml", "fit_model.json", "detector.toml", "tune.json",
                 "evaluation.json", "report.pdf", "demo.json", "sensitivity/sensitivity.json"):
        assert (out / name).is_file(), name
    from arcollide.detect import load_detector
    from arcollide.friction import load_friction
    from arcollide.robot import load_robot
    from pypdf import PdfReader

    assert set(load_friction(out / "friction.toml").joints) == set(load_robot(ROBOT).joint_names)
    load_robot(out / "model.toml")
    load_detector(out / "detector.toml")
    assert len(PdfReader(out / "report.pdf").pages) == doc["report_pages"] > 10
    ev = json.loads((out / "evaluation.json").read_text())
    assert doc["heldout"]["collisions"] == ev["totals"]["collisions"] == 4
    assert doc["payload_kg"] > 0
    assert set(doc["friction_rms_nm"]) == set(load_robot(ROBOT).joint_names)
    assert doc["heldout_tuned_with_nominal_model"] is None
    # the sensitivity step: a 95 % force (or "not reached") per link and kind, and its report pages
    assert {(r["link"], r["kind"]) for r in doc["sensitivity_force_95"]} == {(k, kind) for k in range(6)
                                                                              for kind in ("hard", "soft")}
    manifest = json.loads((out / "report.json").read_text())
    assert {"sensitivity", "sensitivity_table"} <= set(manifest["pages"])


def test_demo_bad_data_dir_exits_2(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    only_sweeps = tmp_path / "sweeps"
    only_sweeps.mkdir()
    os.symlink(DATA / "sweep_joint_1.mcap", only_sweeps / "sweep_joint_1.mcap")
    for d, needle in ((tmp_path / "nowhere", "not found"), (tmp_path / "empty", "No log files"),
                      (only_sweeps, "no labeled log")):
        with pytest.raises(SystemExit) as exc:
            main(["demo", "--data", str(d), "--out", str(tmp_path / "o")])
        assert exc.value.code == 2
        err = capsys.readouterr().err.strip()
        assert needle in err and len(err.splitlines()) == 1, err
