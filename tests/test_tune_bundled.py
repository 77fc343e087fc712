"""configs/ar10-detector.toml, tuned on the bundled data/: evaluate reproduces its figures."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import pytest

from arcollide.cli import main
from arcollide.detect import load_detector

ROOT = Path(__file__).resolve().parents[1]
DETECTOR = ROOT / "configs" / "ar10-detector.toml"
DATA = ROOT / "data"


def _run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def _option(command: list[str], name: str) -> list[str]:
    return [command[i + 1] for i, w in enumerate(command) if w == name]


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    cfg = load_detector(DETECTOR)
    tune_cmd = shlex.split(cfg.provenance["command"])
    sweeps = sorted(DATA.glob("sweep_joint_*.mcap"))
    friction = tmp_path_factory.mktemp("bundled") / "friction.toml"
    with pytest.raises(SystemExit) as exc:
        main(["fit-friction", *map(str, sweeps), "--robot", str(ROOT / "configs" / "ar10.toml"), "--out", str(friction)])
    assert exc.value.code == 0
    return cfg, tune_cmd, friction


def test_provenance_names_inputs_command_and_split(setup):
    cfg, cmd, _ = setup
    prov = cfg.provenance
    assert cmd[:2] == ["arcollide", "tune"] and "--holdout" in cmd
    assert "fit-friction" in prov["note"]
    assert all(len(e["sha256"]) == 64 for e in prov["inputs"]["logs"] + prov["inputs"]["holdout"])
    train = {Path(e["path"]).name for e in prov["inputs"]["logs"]}
    hold = {Path(e["path"]).name for e in prov["inputs"]["holdout"]}
    assert train and hold and not train & hold
    for key in ("training", "cross_validation", "holdout", "ablation"):
        assert key in cfg.training


@pytest.mark.parametrize("split", ["training", "holdout"])
def test_evaluate_reproduces_recorded_figures(setup, capsys, split):
    cfg, _, friction = setup
    key = "logs" if split == "training" else "holdout"
    logs = [ROOT / e["path"] for e in cfg.provenance["inputs"][key]]
    code, out, err = _run(["evaluate", *logs, "--robot", ROOT / cfg.provenance["inputs"]["robot"]["path"],
                           "--friction", friction, "--detector", DETECTOR, "--json"], capsys)
    assert code == 0, err
    totals = json.loads(out)["totals"]
    rec = cfg.training[split]
    hint = (f"friction refitted from data/ has sha256 different from the one tuned with "
            f"({cfg.provenance['inputs']['friction']['sha256'][:12]}...): retune configs/ar10-detector.toml")
    for name in ("collisions", "detected", "false_alarms"):
        assert totals[name] == rec[name], (split, name, hint)
    for name in ("median", "p95"):
        if rec["delay_ms"].get(name) is not None:
            assert totals["delay_ms"][name] == pytest.approx(rec["delay_ms"][name], abs=1e-6), hint
