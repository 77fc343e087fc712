"""detect / evaluate end to end on synthetic AR10 logs with known external torque.

The logs are built from the robot model itself (tau_m = inverse dynamics +
friction - tau_ext), so the observer sees exactly the injected pulses and the
expected figures can be counted independently.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from arcollide.cli import main
from arcollide.detect import DetectorConfig, GateSettings, load_detector, write_detector
from arcollide.friction import FrictionSet, JointFriction, write_friction
from arcollide.logs import JointLog, Labels, write_labels, write_log
from arcollide.robot import load_robot
from arcollide.robot.dynamics import inverse_dynamics

ROBOT = Path(__file__).resolve().parents[1] / "configs" / "ar10.toml"
DURATION = 10.0
PULSES = [(2.0, 0.2), (5.0, 0.2), (8.0, 0.2), (9.0, 0.2)]  # the last one is not labeled
LABELED = PULSES[:3]
PULSE_TORQUE = 10.0  # N m on joint_2 (index 1)


def _friction(names) -> FrictionSet:
    return FrictionSet({n: JointFriction(n, "coulomb_viscous", {"Fc": 1.0 + 0.2 * i, "sigma2": 0.5})
                        for i, n in enumerate(names)})


def _make_log(model, friction, seed: int, with_target: bool = True) -> JointLog:
    rng = np.random.default_rng(seed)
    n = int(DURATION * 1000)
    h = 1e-3 * np.clip(1 + 0.1 * rng.standard_normal(n - 1), 0.5, None)
    t = np.concatenate(([0.0], np.cumsum(h)))
    t = t[t <= DURATION]
    amp = np.array([0.4, 0.3, 0.3, 0.5, 0.5, 0.6])
    w = np.array([0.5, 0.4, 0.6, 0.7, 0.8, 0.9]) * 2 * np.pi / 4
    q0 = np.array([0.0, -0.5, 1.0, -0.5, 0.6, 0.0])
    q = q0 + amp * np.sin(w * t[:, None])
    dq = amp * w * np.cos(w * t[:, None])
    ddq = -amp * w**2 * np.sin(w * t[:, None])
    tau_ext = np.zeros_like(q)
    for start, length in PULSES:
        tau_ext[(t >= start) & (t <= start + length), 1] = PULSE_TORQUE
    tau = inverse_dynamics(model, q, dq, ddq) + friction.torque(model.joint_names, dq) - tau_ext
    return JointLog(t=t, q=q, dq=dq, tau=tau, joint_names=model.joint_names,
                    dq_ref=dq if with_target else None)


def _detector(kind: str, **changes) -> DetectorConfig:
    thresholds = {"rate": 100.0, "residual": 3.0, "torque": 3.0}
    base = dict(kind=kind, gain=50.0, thresholds=thresholds, rate_filter_s=0.005, debounce=3,
                refractory_s=0.3, gate=GateSettings(kind="velocity_error", threshold=0.05, hold_s=0.1))
    base.update(changes)
    return DetectorConfig(**base)


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("detect_cli")
    model = load_robot(ROBOT)
    friction = _friction(model.joint_names)
    write_friction(root / "friction.toml", friction)
    logs = []
    for i in range(2):
        path = root / f"run{i}.csv"
        write_log(_make_log(model, friction, seed=i), path)
        extras = pd.DataFrame({"kind": ["push"] * 3, "peak_tau_ext": [PULSE_TORQUE] * 3})
        write_labels(path, Labels(np.array([s for s, _ in LABELED]), np.array([s + d for s, d in LABELED]), extras))
        logs.append(path)
    for kind in ("torque", "residual", "rate", "rate+residual"):
        write_detector(root / f"{kind.replace('+', '_')}.toml", _detector(kind))
    return root, logs


def run_cli(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def test_detector_file_round_trip(setup):
    root, _ = setup
    cfg = load_detector(root / "rate_residual.toml")
    assert cfg.kind == "rate+residual" and cfg.gate.kind == "velocity_error" and cfg.debounce == 3
    assert cfg.thresholds == {"rate": 100.0, "residual": 3.0, "torque": 3.0}
    assert cfg.gate.hold_s == 0.1 and cfg.rate_filter_s == 0.005
    assert "toolkit_version" in cfg.provenance


def test_detect_json_events(setup, capsys):
    root, logs = setup
    code, out, _ = run_cli(["detect", *logs, "--robot", ROBOT, "--friction", root / "friction.toml",
                            "--detector", root / "rate_residual.toml", "--json"], capsys)
    assert code == 0
    doc = json.loads(out)
    assert [Path(e["path"]).name for e in doc["logs"]] == ["run0.csv", "run1.csv"]
    for entry in doc["logs"]:
        events = entry["events"]
        assert len(events) == len(PULSES)
        for ev, (start, _) in zip(events, PULSES):
            assert start <= ev["t"] <= start + 0.02  # rate fires within a few ms
            assert ev["signal"] == "rate" and "joint_2" in ev["joints"]
            assert ev["link"] == 1  # joints past joint_2 see nothing: contact on link 1 or beyond
            assert set(ev) == {"t", "joints", "signal", "peak", "link", "links", "t_end"}
            assert ev["links"] == [1]  # a file without [isolation] noise: the one link of the fraction rule


def _independent_figures(logs, events_by_log, tol=0.1):
    """Counted here from the event times and the known windows."""
    coll = det = fa = 0
    delays, free = [], 0.0
    for log, events in zip(logs, events_by_log):
        frame = pd.read_csv(log)
        duration = frame["t"].iloc[-1] - frame["t"].iloc[0]
        free += duration - sum(d + tol for _, d in LABELED)
        for start, length in LABELED:
            coll += 1
            hits = [t for t in events if start <= t <= start + length + tol]
            if hits:
                det += 1
                delays.append((min(hits) - start) * 1000)
        fa += sum(1 for t in events if not any(s <= t <= s + d + tol for s, d in LABELED))
    return coll, det, fa, free, delays


@pytest.mark.parametrize("kind", ["torque", "residual", "rate", "rate+residual"])
def test_evaluate_matches_independent_count_for_every_detector(setup, capsys, kind):
    root, logs = setup
    det_file = root / f"{kind.replace('+', '_')}.toml"
    common = ["--robot", ROBOT, "--friction", root / "friction.toml", "--detector", det_file]
    code, out, _ = run_cli(["detect", *logs, *common, "--json"], capsys)
    events_by_log = [[e["t"] for e in entry["events"]] for entry in json.loads(out)["logs"]]
    code, out, _ = run_cli(["evaluate", *logs, *common, "--json"], capsys)
    assert code == 0
    doc = json.loads(out)
    coll, det, fa, free, delays = _independent_figures(logs, events_by_log)
    tot = doc["totals"]
    assert (tot["collisions"], tot["detected"], tot["false_alarms"]) == (coll, det, fa)
    assert (coll, det, fa) == (6, 6, 2)  # every pulse found, the unlabeled ones are false alarms
    assert tot["recall"] == 1.0
    assert tot["free_motion_s"] == pytest.approx(free, abs=1e-6)
    assert tot["false_alarms_per_hour"] == pytest.approx(fa / free * 3600)
    assert tot["delay_ms"]["median"] == pytest.approx(float(np.median(delays)))
    assert tot["delay_ms"]["p95"] == pytest.approx(float(np.percentile(delays, 95)))
    assert tot["delay_ms"]["max"] == pytest.approx(max(delays))
    assert len(doc["logs"]) == 2 and doc["logs"][0]["labels"][0]["kind"] == "push"
    assert doc["logs"][0]["labels"][0]["peak_tau_ext"] == PULSE_TORQUE


def test_evaluate_gates_and_table(setup, capsys):
    root, logs = setup
    common = ["--robot", ROBOT, "--friction", root / "friction.toml", "--detector", root / "rate.toml"]
    code, out, _ = run_cli(["evaluate", *logs, *common, "--min-recall", "1.0"], capsys)
    assert code == 0 and "TOTAL" in out and "pass" in out
    code, out, _ = run_cli(["evaluate", *logs, *common, "--max-false-alarms-per-hour", "0"], capsys)
    assert code == 1 and "FAIL" in out
    code, out, _ = run_cli(["detect", logs[0], *common, "--jobs", "2"], capsys)
    assert code == 0 and "4 event(s)" in out


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
def test_one_log_on_two_jobs_shares_its_model_terms_with_the_same_events(setup, capsys, monkeypatch, kernel):
    """The compiled kernel shares rows with a thread, the numpy kernel with a forked process."""
    from concurrent import futures

    from arcollide import _rowsplit
    from arcollide.robot import dynamics

    from .conftest import require_compiled

    if kernel == "compiled":
        require_compiled(dynamics.compiled_kernel(), "the compiled observer kernel")
    else:
        monkeypatch.setattr(dynamics, "compiled_kernel", lambda: None)
    root, logs = setup
    common = ["--robot", ROBOT, "--friction", root / "friction.toml", "--detector", root / "rate_residual.toml",
              "--json"]
    code, alone, _ = run_cli(["detect", logs[0], *common], capsys)
    assert code == 0
    # blocks and the least length to share scaled down, so a 10 s log is split as an hour is
    monkeypatch.setattr(dynamics, "BLOCK", 1024)
    monkeypatch.setattr(dynamics, "MIN_SPLIT_SAMPLES", 2048)
    forks, threads = [], []
    real_split, real_pool = _rowsplit.split_rows, futures.ThreadPoolExecutor
    monkeypatch.setattr(_rowsplit, "split_rows", lambda *a, **k: forks.append(real_split(*a, **k)) or forks[-1])

    def pool(*args, **kwargs):
        if kwargs.get("thread_name_prefix") == "observer-terms":
            threads.append(args[0])
        return real_pool(*args, **kwargs)

    monkeypatch.setattr(futures, "ThreadPoolExecutor", pool)
    code, shared, _ = run_cli(["detect", logs[0], *common, "--jobs", "2"], capsys)
    assert code == 0
    if kernel == "compiled":
        assert (forks, threads) == ([], [1])
    else:
        assert (forks, threads) == ([2] if _rowsplit.can_fork() else [1], [])
    assert json.loads(shared) == json.loads(alone)


def _bad(root: Path, name: str, text: str) -> Path:
    path = root / name
    path.write_text(text)
    return path


def test_bad_inputs_exit_2_with_one_line(setup, capsys, tmp_path):
    root, logs = setup
    model = load_robot(ROBOT)
    friction = root / "friction.toml"
    cases = []
    # detector missing a joint the log has
    gains = {n: 50.0 for n in model.joint_names[:-1]}
    cfg = _detector("residual", gain=gains, thresholds={"residual": {n: 3.0 for n in gains}})
    write_detector(tmp_path / "missing.toml", cfg)
    cases.append((["--detector", tmp_path / "missing.toml"], "joint_6"))
    # gain and threshold not positive
    text = (root / "rate.toml").read_text()
    cases.append((["--detector", _bad(tmp_path, "gain.toml", text.replace("gain = 50.0", "gain = -1.0"))],
                  "[observer] gain must be positive"))
    cases.append((["--detector", _bad(tmp_path, "thr.toml", text.replace("rate = 100.0", "rate = 0.0"))],
                  "[thresholds] rate must be positive"))
    cases.append((["--detector", _bad(tmp_path, "gate.toml", text.replace('kind = "velocity_error"', 'kind = "magic"'))],
                  "[gate] kind 'magic' is unknown"))
    cases.append((["--detector", _bad(tmp_path, "newer.toml", text.replace("format_version = 1", "format_version = 9"))],
                  "format_version 9 is newer than this arcollide reads (1)"))
    # friction file for other joint names
    other = FrictionSet({f"axis{i}": JointFriction(f"axis{i}", "coulomb_viscous", {"Fc": 1.0, "sigma2": 0.1})
                         for i in range(6)})
    write_friction(tmp_path / "other_friction.toml", other)
    cases.append((["--detector", root / "rate.toml", "--friction", tmp_path / "other_friction.toml"],
                  "friction file is for joints"))
    for extra, needle in cases:
        args = ["evaluate", logs[0], "--robot", ROBOT, "--friction", friction, *extra]
        code, out, err = run_cli(args, capsys)
        assert code == 2, (needle, err)
        assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_log_without_target_and_labels_outside_log(setup, capsys, tmp_path):
    root, _ = setup
    model = load_robot(ROBOT)
    fr = _friction(model.joint_names)
    no_target = tmp_path / "no_target.csv"
    write_log(_make_log(model, fr, seed=5, with_target=False), no_target)
    common = ["--robot", ROBOT, "--friction", root / "friction.toml"]
    code, _, err = run_cli(["detect", no_target, *common, "--detector", root / "rate.toml"], capsys)
    assert code == 2 and "gate 'velocity_error' needs the target velocity" in err and "dq_ref" in err
    bag = tmp_path / "no_target.mcap"
    write_log(_make_log(model, fr, seed=5, with_target=False), bag)
    code, _, err = run_cli(["detect", bag, *common, "--detector", root / "rate.toml"], capsys)
    assert code == 2 and "gate 'velocity_error'" in err and "topic /joint_commands" in err
    # the same log is fine for a detector that needs no target
    code, _, _ = run_cli(["detect", no_target, *common, "--detector", root / "residual.toml"], capsys)
    assert code == 0
    outside = tmp_path / "outside.csv"
    write_log(_make_log(model, fr, seed=6), outside)
    write_labels(outside, Labels(np.array([3.0]), np.array([DURATION + 5.0])))
    code, _, err = run_cli(["evaluate", outside, *common, "--detector", root / "rate.toml"], capsys)
    assert code == 2 and "falls outside the log" in err and "outside.labels.csv" in err


def test_evaluate_reports_the_time_the_gate_is_closed(setup, tmp_path, capsys):
    """A target 0.1 rad/s off the measured velocity for 1 s of 10 s: the velocity-error gate
    (0.05 rad/s, hold 0.1 s, whole arm) is closed 1.1 s."""
    root, _ = setup
    model = load_robot(ROBOT)
    log = _make_log(model, _friction(model.joint_names), seed=5)
    off = (log.t >= 3.0) & (log.t < 4.0)
    dq_ref = log.dq.copy()
    dq_ref[off, 2] += 0.1
    path = tmp_path / "offset.csv"
    write_log(JointLog(t=log.t, q=log.q, dq=log.dq, tau=log.tau, joint_names=log.joint_names, dq_ref=dq_ref), path)
    write_labels(path, Labels(np.zeros(0), np.zeros(0)))
    code, out, _ = run_cli(["evaluate", path, "--robot", ROBOT, "--friction", root / "friction.toml",
                            "--detector", root / "rate.toml", "--json"], capsys)
    assert code == 0
    tot = json.loads(out)["totals"]
    assert tot["gated_fraction"] == pytest.approx(1.1 / (log.t[-1] - log.t[0]), rel=0.01)
