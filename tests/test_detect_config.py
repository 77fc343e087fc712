"""Detector file: round trip, validation messages naming file and key, target checks."""

from __future__ import annotations

import numpy as np
import pytest

from arcollide.detect import DetectorConfig, GateSettings, load_detector, write_detector
from arcollide.detect.pipeline import LogTerms
from arcollide.errors import DetectError

NAMES = ("j1", "j2")


def _write(tmp_path, text):
    path = tmp_path / "det.toml"
    path.write_text(text)
    return path


def test_round_trip_keeps_every_setting(tmp_path):
    cfg = DetectorConfig(
        kind="rate+residual", gain={"j1": 40.0, "j2": 60.0}, thresholds={"rate": {"j1": 1.0, "j2": 2.0}, "residual": 5.0},
        rate_filter_s=0.02, standstill="target", deadband={"j1": 0.01, "j2": 0.02},
        threshold_rise={"rate": {"j1": 3.0, "j2": 0.0}}, rise_source="all", rise_hold_s=0.05,
        gate=GateSettings(kind="target", accel_threshold=float("inf"), hold_s=0.3, per_joint=True,
                          applies_to=("rate", "residual")),
        debounce=4, refractory_s=0.5, training={"recall": 0.95},
    )
    path = write_detector(tmp_path / "d.toml", cfg)
    back = load_detector(path)
    for key in ("kind", "gain", "thresholds", "rate_filter_s", "standstill", "deadband", "threshold_rise",
                "rise_source", "rise_hold_s", "debounce", "refractory_s", "training"):
        assert getattr(back, key) == getattr(cfg, key), key
    assert back.gate == cfg.gate
    assert back.per_joint("[observer] gain", back.gain, ("j2", "j1")).tolist() == [60.0, 40.0]
    assert "closed_factor" not in path.read_text()  # a hard gate's file is as before
    soft = DetectorConfig(kind="rate", thresholds={"rate": 2.0},
                          gate=GateSettings(kind="velocity_error", threshold=0.02, hold_s=0.1,
                                            closed_factor={"j1": 4.0, "j2": 1.0}))
    assert load_detector(write_detector(tmp_path / "s.toml", soft)).gate.closed_factor == {"j1": 4.0, "j2": 1.0}


def test_per_joint_rate_filter_and_second_order_round_trip(tmp_path):
    cfg = DetectorConfig(kind="rate", thresholds={"rate": 1.0}, rate_filter_s={"j1": 0.01, "j2": 0.1},
                         rate_estimate="second_order")
    back = load_detector(write_detector(tmp_path / "d.toml", cfg))
    assert (back.rate_filter_s, back.rate_estimate) == ({"j1": 0.01, "j2": 0.1}, "second_order")
    assert back.rate_filters(("j2", "j1")).tolist() == [0.1, 0.01]
    assert back.rate_order == 2 and back.rate_delay_s() == pytest.approx(0.2)  # two poles: 2 T
    with pytest.raises(DetectError, match=r"\[observer\] rate_filter_s has no entry for joint\(s\) \['j3'\]"):
        back.rate_filters(("j1", "j3"))


def test_a_file_with_one_rate_filter_is_written_as_before(tmp_path):
    # no rate_estimate key unless it is second order, the number as a number: the file as it was written
    text = ('format = "arcollide-detector"\n[detector]\nkind = "rate"\n[observer]\ngain = 25.0\nrate_filter_s = 0.02\n'
            '[thresholds]\nrate = 30.0\n')
    first = write_detector(tmp_path / "a.toml", load_detector(_write(tmp_path, text))).read_text()
    assert "rate_estimate" not in first and "rate_filter_s = 0.02\n" in first
    assert load_detector(tmp_path / "a.toml").rate_order == 1
    assert write_detector(tmp_path / "b.toml", load_detector(tmp_path / "a.toml")).read_text() == first


def test_round_trip_of_stiction_settings(tmp_path):
    cfg = DetectorConfig(kind="residual", thresholds={"residual": 5.0}, standstill="stiction",
                         presliding={"j1": 2e-4, "j2": 3e-4}, stick_s=0.05)
    back = load_detector(write_detector(tmp_path / "d.toml", cfg))
    assert (back.standstill, back.presliding, back.stick_s) == ("stiction", cfg.presliding, 0.05)
    # stick_s is written only where it is used
    plain = DetectorConfig(kind="residual", thresholds={"residual": 5.0}, standstill="presliding", presliding=2e-4)
    assert "stick_s" not in write_detector(tmp_path / "p.toml", plain).read_text()


@pytest.mark.parametrize("text, needle", [
    ('[detector]\nkind = "psychic"\n', "[detector] kind 'psychic' is unknown"),
    ('[detector]\nkind = "rate"\n', "[thresholds] rate is missing"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[observer]\ngain = 0.0\n', "[observer] gain must be positive"),
    ('[detector]\nkind = "residual"\n[thresholds]\nresidual = { j1 = 1.0, j2 = -2.0 }\n',
     "[thresholds] residual.j2 must be positive"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[gate]\nkind = "vibes"\n', "[gate] kind 'vibes' is unknown"),
    ('[detector]\nkind = "rate"\ndebounce = 0\n[thresholds]\nrate = 1.0\n', "[detector] debounce must be an integer >= 1"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[observer]\nstandstill = "hover"\n',
     "[observer] standstill 'hover' is unknown"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = { j1 = 1.0 }\n[observer]\ngain = { j1 = 5.0, j2 = 5.0 }\n',
     "names joints"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[gate]\napplies_to = ["smell"]\n', "[gate] applies_to names 'smell'"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[observer]\nstandstill = "stiction"\n',
     '[observer] presliding is missing; standstill "stiction" needs the presliding distance'),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[observer]\nstandstill = "stiction"\npresliding = 2e-4\n'
     'stick_s = -1.0\n', "[observer] stick_s"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[observer]\nstick_s = 0.0\n',
     "[observer] stick_s must be positive"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[observer]\nstick_s = { j1 = 0.03 }\n',
     "[observer] stick_s must be a number"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[observer]\nrate_filter_s = { j1 = -0.01 }\n',
     "[observer] rate_filter_s.j1 must not be negative"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = { j1 = 1.0, j2 = 1.0 }\n[observer]\nrate_filter_s = { j1 = 0.01 }\n',
     "names joints ['j1', 'j2'], other tables name ['j1']"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[observer]\nrate_estimate = "third_order"\n',
     "[observer] rate_estimate 'third_order' is unknown"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[gate]\nclosed_factor = 0.5\n',
     "[gate] closed_factor must be a number >= 1 or inf"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[gate]\nclosed_factor = "big"\n',
     "[gate] closed_factor must be a number >= 1 or inf"),
    ('[detector]\nkind = "rate"\n[thresholds]\nrate = 1.0\n[gate]\nkind = "velocity_error"\n'
     'closed_factor = { j1 = 2.0, j2 = 0.9 }\n', "[gate] closed_factor.j2 must be a number >= 1 or inf"),
    ("not toml = = 1", "not a valid TOML file"),
    ("[observer]\ngain = 1.0\n", "[detector] kind is missing"),
])
def test_validation_names_file_and_key(tmp_path, text, needle):
    path = _write(tmp_path, text)
    with pytest.raises(DetectError) as exc:
        load_detector(path)
    assert str(path) in str(exc.value) and needle in str(exc.value)


def test_missing_file_and_missing_joint(tmp_path):
    with pytest.raises(DetectError, match="detector file not found"):
        load_detector(tmp_path / "nope.toml")
    cfg = DetectorConfig(kind="residual", gain={"j1": 5.0}, thresholds={"residual": {"j1": 1.0}})
    with pytest.raises(DetectError, match=r"\[observer\] gain has no entry for joint\(s\) \['j2'\] of run.mcap"):
        cfg.check_joints(NAMES, "run.mcap")


def test_target_needed_names_gate_and_topic():
    n = 5
    z = np.zeros((n, 2))
    terms = LogTerms(t=np.arange(n) * 1e-3, q=z, dq=z, tau_m=z, dq_ref=None, p=z, gravity=z, coriolis_t=z,
                     joint_names=NAMES, source=None, metadata={"target_topic": "/arm/commands"},
                     model=None, friction=None)
    cfg = DetectorConfig(kind="rate", thresholds={"rate": 1.0}, gate=GateSettings(kind="target"))
    assert cfg.target_reason() == "gate 'target'"
    with pytest.raises(DetectError, match=r"gate 'target' needs the target velocity.*topic /arm/commands, which carries no target velocity"):
        terms.require_target(cfg.target_reason())
    # a gate that applies to no criterion of the kind needs nothing
    assert DetectorConfig(kind="residual", thresholds={"residual": 1.0}, gate=GateSettings(kind="target")).target_reason() == ""
    assert "threshold_rise" in DetectorConfig(kind="rate", thresholds={"rate": 1.0},
                                              threshold_rise={"rate": 2.0}).target_reason()
