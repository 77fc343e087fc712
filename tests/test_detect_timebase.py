"""The observer on the nominal period: uniform samples with late stamps, and jittered sampling.

The logs are built from the robot model itself (tau_m = inverse dynamics +
friction - tau_ext) at the instants the samples were taken, so with the right
time base the observer sees exactly the injected pulses.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from arcollide.cli import main
from arcollide.detect import DetectorConfig, GateSettings, compute_signals, prepare_log, write_detector
from arcollide.detect.run import run_files
from arcollide.errors import DetectError, LogError
from arcollide.friction import FrictionSet, JointFriction, write_friction
from arcollide.logs import JointLog, Labels, Reading, write_labels, write_log
from arcollide.robot import load_robot
from arcollide.robot.dynamics import inverse_dynamics
from arcollide.sim import REALISTIC
from arcollide.sim.sensors import late_stamps, stamps_and_keep

ROBOT = Path(__file__).resolve().parents[1] / "configs" / "ar10.toml"
DURATION = 8.0
PERIOD = 1e-3
PULSES = [(2.0, 0.2), (5.0, 0.2)]
PULSE_TORQUE = 10.0  # N m on joint_2


def _friction(names) -> FrictionSet:
    return FrictionSet({n: JointFriction(n, "coulomb_viscous", {"Fc": 1.0 + 0.2 * i, "sigma2": 0.5})
                        for i, n in enumerate(names)})


def _state(model, friction, times):
    amp = np.array([0.4, 0.3, 0.3, 0.5, 0.5, 0.6])
    w = np.array([0.5, 0.4, 0.6, 0.7, 0.8, 0.9]) * 2 * np.pi / 4
    q0 = np.array([0.0, -0.5, 1.0, -0.5, 0.6, 0.0])
    q = q0 + amp * np.sin(w * times[:, None])
    dq = amp * w * np.cos(w * times[:, None])
    ddq = -amp * w**2 * np.sin(w * times[:, None])
    tau_ext = np.zeros_like(q)
    for start, length in PULSES:
        tau_ext[(times >= start) & (times <= start + length), 1] = PULSE_TORQUE
    tau = inverse_dynamics(model, q, dq, ddq) + friction.torque(model.joint_names, dq) - tau_ext
    return q, dq, tau


def uniform_log(model, friction, seed=0) -> tuple[JointLog, np.ndarray]:
    """Samples at exact periods (some dropped), stamps from a stalling recorder; and the true instants."""
    rng = np.random.default_rng(seed)
    n = int(DURATION / PERIOD)
    arrival, keep = stamps_and_keep(n, PERIOD, REALISTIC, rng)
    instants = np.flatnonzero(keep) * PERIOD
    stamps = late_stamps(arrival[keep], PERIOD, REALISTIC, rng)
    q, dq, tau = _state(model, friction, instants)
    return JointLog(t=stamps, q=q, dq=dq, tau=tau, joint_names=model.joint_names, dq_ref=dq), instants


def jittered_log(model, friction, seed=0) -> JointLog:
    """Samples taken at the jittered stamps."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(DURATION / PERIOD)) * PERIOD + rng.normal(0.0, 0.1e-3, int(DURATION / PERIOD)).clip(-3e-4, 3e-4)
    t[0] = 0.0
    q, dq, tau = _state(model, friction, t)
    return JointLog(t=t, q=q, dq=dq, tau=tau, joint_names=model.joint_names, dq_ref=dq)


def _config(**changes) -> DetectorConfig:
    base = dict(kind="rate+residual", gain=25.0, thresholds={"rate": 100.0, "residual": 3.0}, rate_filter_s=0.01,
                debounce=3, refractory_s=0.3, gate=GateSettings(kind="velocity_error", threshold=0.05, hold_s=0.1))
    base.update(changes)
    return DetectorConfig(**base)


@pytest.fixture(scope="module")
def model():
    return load_robot(ROBOT)


@pytest.fixture(scope="module")
def friction(model):
    return _friction(model.joint_names)


def _quiet(t):
    quiet = t > 0.5
    for start, length in PULSES:
        quiet &= (t < start - 0.05) | (t > start + length + 0.5)
    return quiet


def test_nominal_time_base_removes_the_stamps_error(model, friction):
    log, instants = uniform_log(model, friction)
    on_stamps = compute_signals(prepare_log(log, model, friction), _config())
    terms = prepare_log(log, model, friction, Reading("nominal"))
    assert terms.metadata["time_base"] == "nominal"
    # the positions put each drop of a backlog where it was: every sample on its instant
    np.testing.assert_allclose(terms.t, instants, rtol=0, atol=1e-5)
    on_nominal = compute_signals(terms, _config())
    quiet = _quiet(terms.t)
    rate_stamps = np.abs(on_stamps.rate[quiet]).max(axis=0)
    rate_nominal = np.abs(on_nominal.rate[quiet]).max(axis=0)
    # on the instants the data were taken at, the observer sees the model exactly: what is left comes
    # from the few misplaced samples and the first-order hold; on the stamps, from every late stamp
    assert rate_nominal[:3].max() < rate_stamps[:3].max() / 10
    r_stamps = np.abs(on_stamps.residual[quiet]).max()
    r_nominal = np.abs(on_nominal.residual[quiet]).max()
    assert r_nominal < r_stamps
    # the pulses come through unchanged
    for start, length in PULSES:
        inside = (terms.t > start + length - 0.01) & (terms.t < start + length)
        expected = PULSE_TORQUE * (1.0 - np.exp(-25.0 * (terms.t[inside] - start)))
        np.testing.assert_allclose(on_nominal.residual[inside, 1], expected, rtol=0, atol=0.05)


def test_auto_uses_nominal_only_for_uniform_samples(model, friction):
    log, _ = uniform_log(model, friction, seed=1)
    auto = prepare_log(log, model, friction, Reading("auto"))
    nominal = prepare_log(log, model, friction, Reading("nominal"))
    np.testing.assert_array_equal(auto.t, nominal.t)
    jittered = jittered_log(model, friction)
    auto = prepare_log(jittered, model, friction, Reading("auto"))
    assert auto.metadata["time_base"] == "stamps"
    np.testing.assert_array_equal(auto.t, jittered.t)
    with pytest.raises(LogError, match="unknown time base 'grid'"):
        prepare_log(log, model, friction, Reading("grid"))


@pytest.fixture(scope="module")
def files(tmp_path_factory, model, friction):
    root = tmp_path_factory.mktemp("timebase_cli")
    write_friction(root / "friction.toml", friction)
    write_detector(root / "detector.toml", _config())
    log, _ = uniform_log(model, friction, seed=2)
    path = root / "uniform.mcap"
    write_log(log, path)
    write_labels(path, Labels(np.array([s for s, _ in PULSES]), np.array([s + d for s, d in PULSES])))
    return root, path


def _run(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def test_cli_time_base(files, capsys):
    root, path = files
    common = ["--robot", ROBOT, "--friction", root / "friction.toml", "--detector", root / "detector.toml"]
    for base in ("nominal", "auto", "stamps"):
        code, out, err = _run(["detect", path, *common, "--time-base", base, "--json"], capsys)
        assert code == 0, err
        events = json.loads(out)["logs"][0]["events"]
        assert [round(e["t"]) for e in events if e["signal"] == "rate"][:2] == [2, 5]
    code, out, err = _run(["evaluate", path, *common, "--time-base", "nominal", "--json"], capsys)
    assert code == 0, err
    assert json.loads(out)["totals"]["recall"] == 1.0
    for cmd in ("detect", "evaluate"):
        code, out, err = _run([cmd, path, *common, "--time-base", "grid"], capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1 and "'--time-base'" in err, err
    with pytest.raises(DetectError, match="unknown time base"):
        run_files([path], ROBOT, root / "friction.toml", root / "detector.toml", time_base="grid")


def test_the_detector_file_carries_its_time_base(files, capsys, tmp_path):
    from arcollide.detect import load_detector

    root, path = files
    write_detector(tmp_path / "nominal.toml", _config(time_base="nominal"))
    assert load_detector(tmp_path / "nominal.toml").time_base == "nominal"
    assert 'time_base = "nominal"' in (tmp_path / "nominal.toml").read_text()
    assert "time_base" not in (root / "detector.toml").read_text()  # stamps: written as before the key
    common = ["--robot", ROBOT, "--friction", root / "friction.toml", "--json"]

    def events(detector, *extra):
        code, out, err = _run(["detect", path, *common, "--detector", detector, *extra], capsys)
        assert code == 0, err
        return json.loads(out)["logs"][0]["events"]

    on_file = events(tmp_path / "nominal.toml")
    assert on_file == events(root / "detector.toml", "--time-base", "nominal")
    assert on_file != events(root / "detector.toml")  # a file without the key steps on the stamps
    # the option overrides the file
    assert events(tmp_path / "nominal.toml", "--time-base", "stamps") == events(root / "detector.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text((tmp_path / "nominal.toml").read_text().replace('time_base = "nominal"', 'time_base = "grid"'))
    code, out, err = _run(["detect", path, *common, "--detector", bad], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert str(bad) in err and "[observer] time_base" in err and "'grid' is unknown" in err, err
