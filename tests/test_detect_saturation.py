"""Drive saturation: a condition of its own, not a collision.

The simulated arm (perturbed AR10, nominal model given to the detector)
follows the same collision-free trajectory twice: once with the model's
drives, once with the base drive limited to 22 N m, so that the controller's
clipped torque holds it at the limit for 0.1-0.6 s at a time. The detector's
thresholds are 1.2 times the largest signals of the unlimited run; the
limited run's extra signal can only come from the saturation.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from arcollide.cli import main
from arcollide.detect import (
    DetectorConfig,
    SaturationSettings,
    collision_events,
    compute_signals,
    detect_events,
    load_detector,
    prepare_log,
    write_detector,
)
from arcollide.detect.events import Criterion, alarm_mask, exceedance
from arcollide.detect.saturation import saturation
from arcollide.errors import DetectError
from arcollide.friction import FrictionSet, JointFriction, write_friction
from arcollide.logs import Labels, read_log, write_labels, write_log
from arcollide.robot import load_robot
from arcollide.sim import Perturbation, make_true_robot, simulate_collision_log
from arcollide.tune import TuneOptions, format_summary, tune_logs
from arcollide.tune.data import make_tune_log
from arcollide.tune.statistics import log_statistics
from arcollide.tune.space import Candidate, GateChoice, SearchSpace

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "ar10.toml"
BASE_LIMIT = 22.0  # N m; the base's largest torque on this trajectory is about 30 N m
SETTLE_S = 0.5
OFF = SaturationSettings(enabled=False)


def with_limits(model, limits):
    """The model with some joints' effort limits replaced (index -> N m)."""
    joints = list(model.joints)
    for j, lim in limits.items():
        joints[j] = dataclasses.replace(joints[j], tau_max=lim)
    return dataclasses.replace(model, joints=tuple(joints))


def reference_mask(t, tau, tau_max, margin, hold_s):
    """Saturation mask, one sample at a time: at a limit, or one was within the last hold_s."""
    out = np.zeros(t.size, dtype=bool)
    last = -np.inf
    for k in range(t.size):
        for j in range(tau.shape[1]):
            if np.isfinite(tau_max[j]) and tau_max[j] > 0 and abs(tau[k, j]) >= (1.0 - margin) * tau_max[j]:
                last = t[k]
        out[k] = t[k] - last <= hold_s + 1e-9  # the gates' hold rule: 1 ns slack on float stamps
    return out


def reference_runs(mask):
    """Number of runs of True, counted one sample at a time."""
    count, prev = 0, False
    for m in mask:
        count += bool(m) and not prev
        prev = bool(m)
    return count


def _friction(robot, names) -> FrictionSet:
    fr = robot.friction
    return FrictionSet({n: JointFriction(n, "stribeck", {"Fc": fr.fc[i], "Fs": fr.fs[i], "vs": fr.vs[i],
                                                         "delta": fr.delta[i], "sigma2": fr.sigma2[i]})
                        for i, n in enumerate(names)})


def _detector(thresholds: dict, saturation: SaturationSettings | None = None) -> DetectorConfig:
    return DetectorConfig(kind="rate+residual", gain=50.0, thresholds=thresholds, standstill="deadband",
                          deadband=0.01, settle_s=SETTLE_S, saturation=saturation or SaturationSettings())


@pytest.fixture(scope="module")
def arm():
    nominal = load_robot(ROBOT)
    limited = with_limits(nominal, {0: BASE_LIMIT})
    perturbation = Perturbation(mass_error=0.2, inertia_error=0.2)
    free = make_true_robot(nominal, perturbation, robot_seed=4)
    held = make_true_robot(limited, perturbation, robot_seed=4)
    friction = _friction(free, nominal.joint_names)
    plain = simulate_collision_log(free, duration=20.0, n_collisions=0, seed=6)
    clipped = simulate_collision_log(held, duration=20.0, n_collisions=0, seed=6)
    # thresholds: 1.2 x the largest signal of the unlimited run after start-up
    probe = _detector({"rate": 1.0, "residual": 1.0})
    sig = compute_signals(prepare_log(plain.log, nominal, friction), probe)
    live = plain.log.t >= SETTLE_S
    thresholds = {"rate": 1.2 * np.abs(sig.rate[live]).max(axis=0),
                  "residual": 1.2 * np.abs(sig.residual[live]).max(axis=0)}
    thresholds = {c: {n: float(v) for n, v in zip(nominal.joint_names, thr)} for c, thr in thresholds.items()}
    return dict(nominal=nominal, limited=limited, free=free, friction=friction, plain=plain, clipped=clipped,
                thresholds=thresholds)


def test_the_limited_drive_saturates_for_fractions_of_a_second(arm):
    log, lim = arm["clipped"].log, arm["limited"].tau_max
    at = reference_mask(log.t, log.tau, lim, 0.02, 0.0)
    assert at.any() and np.all(at == (np.abs(log.tau[:, 0]) >= 0.98 * BASE_LIMIT))
    d = np.diff(np.concatenate(([0], at.astype(int), [0])))
    lengths = np.flatnonzero(d == -1) - np.flatnonzero(d == 1)
    assert lengths.min() >= 50 and lengths.max() <= 1000  # samples of 1 ms
    # the unlimited run never comes near its limits
    assert not reference_mask(arm["plain"].log.t, arm["plain"].log.tau, arm["nominal"].tau_max, 0.02, 0.0).any()


def test_mask_matches_a_per_sample_loop():
    rng = np.random.default_rng(3)
    n = 3000
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, n))
    tau = rng.normal(0.0, 1.0, (n, 3)) * [10.0, 40.0, 5.0]
    tau_max = np.array([25.0, np.inf, 12.0])
    for margin, hold_s in ((0.02, 0.3), (0.0, 0.0), (0.1, 0.0123)):
        got = saturation(t, tau, tau_max, margin, hold_s)
        want = reference_mask(t, tau, tau_max, margin, hold_s)
        assert np.array_equal(got.suppressed, want)
        assert 0 < want.sum() < n
    assert saturation(t, tau, np.full(3, np.inf), 0.02, 0.3) is None


def test_saturated_samples_never_count_whatever_the_gate():
    rng = np.random.default_rng(5)
    n = 400
    signal = rng.normal(0.0, 2.0, (n, 2))
    thr = np.array([1.0, 1.5])
    gate = rng.random(n) < 0.3
    sat = rng.random(n) < 0.2
    for closed in (np.inf, 2.0):  # a hard and a soft gate
        c = Criterion("rate", signal, thr, gate, np.full(2, closed), saturated=sat)
        over, ratio = c.over(), exceedance([c])
        for k in range(n):
            factor = closed if gate[k] else 1.0
            want = [not sat[k] and abs(signal[k, j]) > thr[j] * factor for j in range(2)]
            assert list(over[k]) == want
            r = 0.0 if sat[k] or np.isinf(factor) else max(abs(signal[k, j]) / (thr[j] * factor) for j in range(2))
            assert ratio[k] == pytest.approx(r)
        assert np.array_equal(alarm_mask([c]), over.any(axis=1))


def test_saturation_is_a_false_alarm_without_the_condition_and_none_with_it(arm):
    limited, friction, log = arm["limited"], arm["friction"], arm["clipped"].log
    terms = prepare_log(log, limited, friction)
    without = _detector(arm["thresholds"], OFF)
    fired = detect_events(compute_signals(terms, without), without)
    assert fired and all(e["signal"] in ("rate", "residual") for e in fired)  # a collision-free log
    with_cond = _detector(arm["thresholds"])
    sig = compute_signals(terms, with_cond)
    events = detect_events(sig, with_cond)
    assert collision_events(events) == []
    sat = [e for e in events if e["signal"] == "saturation"]
    want = reference_mask(log.t, log.tau, limited.tau_max, 0.02, 0.3)
    assert np.array_equal(sig.saturated, want) and len(sat) == reference_runs(want)
    # every false alarm of the detector without the condition lies in a saturation event
    for e in fired:
        assert any(s["t"] <= e["t"] <= s["t_end"] for s in sat), e
    # and some come after the drive has left its limit: the hold is what covers them
    at = reference_mask(log.t, log.tau, limited.tau_max, 0.02, 0.0)
    assert any(not at[np.searchsorted(log.t, e["t"])] for e in fired)
    for s in sat:
        assert s["joints"] == ["joint_1"] and s["link"] is None and 0.98 <= s["peak"] < 1.01


def test_a_model_without_effort_limits_keeps_the_old_behaviour(arm):
    """No limit known: no condition, the same events as with the condition switched off."""
    unlimited = with_limits(arm["limited"], {j: np.inf for j in range(6)})
    log = arm["clipped"].log
    cfg = _detector(arm["thresholds"])
    sig = compute_signals(prepare_log(log, unlimited, arm["friction"]), cfg)
    assert sig.saturation is None and sig.saturated is None
    off = _detector(arm["thresholds"], OFF)
    expected = detect_events(compute_signals(prepare_log(log, arm["limited"], arm["friction"]), off), off)
    assert detect_events(sig, cfg) == expected and expected


def test_a_contact_that_drives_a_joint_to_its_limit_is_detected_first(arm):
    """Strong pushes and impacts (250-450 N) with the model's own limits: the elbow reaches its
    150 N m under some of them, and the detector fires before it does."""
    nominal = arm["nominal"]
    sim = simulate_collision_log(arm["free"], duration=20.0, n_collisions=4, seed=6, force_range=(250.0, 450.0))
    terms = prepare_log(sim.log, nominal, arm["friction"])
    cfg = _detector(arm["thresholds"])
    events = detect_events(compute_signals(terms, cfg), cfg)
    t = terms.t
    at = np.abs(terms.tau_m) >= 0.98 * nominal.tau_max
    clamped = 0
    for lab in sim.labels:
        inside = (t >= lab["start"]) & (t <= lab["end"] + 0.1)
        if not at[inside].any():
            continue
        clamped += 1
        first_at = t[np.flatnonzero(inside & at.any(axis=1))[0]]
        hits = [e["t"] for e in collision_events(events) if lab["start"] <= e["t"] <= lab["end"] + 0.1]
        assert hits and min(hits) < first_at, (lab, first_at, hits)
    assert clamped >= 1


def test_tune_sets_no_threshold_from_saturated_samples(arm):
    limited, friction, log = arm["limited"], arm["friction"], arm["clipped"].log
    tlog = make_tune_log(log, Labels(np.zeros(0), np.zeros(0)), limited, friction)
    cand = Candidate(kind="rate+residual", gain=50.0, rate_filter_s=0.01, standstill="deadband", deadband=0.01,
                     gate=GateChoice(), debounce=1, rise=0.0, margin=1.2)
    on = log_statistics(tlog, [cand], settle_s=SETTLE_S)
    off = log_statistics(tlog, [cand], settle_s=SETTLE_S, saturation=OFF)
    sig = compute_signals(tlog.terms, _detector(arm["thresholds"]))
    mask = reference_mask(log.t, log.tau, limited.tau_max, 0.02, 0.3)
    keep = (log.t >= SETTLE_S) & ~mask
    for crit in ("rate", "residual"):
        signal = np.abs(sig.signal(crit))
        assert on.quiet_max[0][crit] == pytest.approx(signal[keep].max(axis=0), rel=1e-6)
        assert off.quiet_max[0][crit] == pytest.approx(signal[log.t >= SETTLE_S].max(axis=0), rel=1e-6)
    assert np.any(off.quiet_max[0]["rate"] > 1.1 * on.quiet_max[0]["rate"])
    assert on.saturation_episodes == reference_runs(mask) and off.saturated_s is None
    assert on.saturated_s == pytest.approx(mask.mean() * (log.t[-1] - log.t[0]))


def test_tune_reports_saturated_time_per_log_and_writes_the_settings(arm, tmp_path):
    limited, friction = arm["limited"], arm["friction"]
    none = Labels(np.zeros(0), np.zeros(0))
    clipped = make_tune_log(arm["clipped"].log, none, limited, friction, path=tmp_path / "clipped.mcap")
    # the unlimited run with its own model (limited, its base would count as saturated at 22 N m)
    plain = make_tune_log(arm["plain"].log, none, arm["nominal"], friction, path=tmp_path / "plain.mcap")
    space = SearchSpace(detectors=["rate"], gains=[50.0], rate_filters_s=[0.01], standstill=["deadband"],
                        deadbands=[0.01], gates=["none"], debounce=[1], rise=[0.0], margins=[1.2])
    result = tune_logs([clipped, plain], space, options=TuneOptions(progress=False, settle_s=SETTLE_S))
    log = arm["clipped"].log
    mask = reference_mask(log.t, log.tau, limited.tau_max, 0.02, 0.3)
    doc = result.summary["search"]["saturation"]
    assert doc["episodes"] == reference_runs(mask) and doc["logs_with_saturation"] == 1
    assert doc["saturated_s"] == pytest.approx(mask.mean() * (log.t[-1] - log.t[0]))
    assert [e["log"] for e in doc["per_log"]] == ["clipped.mcap"]
    per_log = {e["log"]: e for e in result.summary["selected"]["training_per_log"]}
    assert per_log["clipped.mcap"]["saturation_episodes"] == reference_runs(mask)
    assert per_log["plain.mcap"]["saturation_episodes"] == 0
    training = result.summary["selected"]["training"]
    assert training["saturation_episodes"] == reference_runs(mask) and training["false_alarms"] == 0
    text = format_summary(result.summary)
    assert "drive saturation" in text and "clipped.mcap" in text
    # the thresholds: 1.2 x the quiet maxima outside the saturated stretches
    sig = compute_signals(clipped.terms, _detector(arm["thresholds"]))
    keep = (log.t >= SETTLE_S) & ~mask
    rate = result.config.per_joint("rate", result.config.thresholds["rate"], limited.joint_names)
    other = compute_signals(plain.terms, _detector(arm["thresholds"]))
    quiet = np.maximum(np.abs(sig.rate[keep]).max(axis=0),
                       np.abs(other.rate[arm["plain"].log.t >= SETTLE_S]).max(axis=0))
    assert rate == pytest.approx(1.2 * quiet * result.summary["selected"]["threshold_factor"], rel=1e-5)
    assert result.config.saturation == SaturationSettings()


@pytest.fixture(scope="module")
def files(arm, tmp_path_factory):
    root = tmp_path_factory.mktemp("saturation")
    text = ROBOT.read_text()
    assert text.count("tau_max = 330.0") == 2
    (root / "limited.toml").write_text(text.replace("tau_max = 330.0", f"tau_max = {BASE_LIMIT}", 1))
    lines = [ln for ln in text.splitlines() if not ln.startswith("tau_max")]
    (root / "no_limits.toml").write_text("\n".join(lines) + "\n")
    write_friction(root / "friction.toml", arm["friction"])
    log = root / "clipped.csv"
    write_log(arm["clipped"].log, log)
    write_labels(log, Labels(np.zeros(0), np.zeros(0)))
    write_detector(root / "detector.toml", _detector(arm["thresholds"]))
    write_detector(root / "off.toml", _detector(arm["thresholds"], OFF))
    return root


def run_cli(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def test_evaluate_counts_saturation_apart(files, capsys):
    root = files
    log = read_log(root / "clipped.csv")
    mask = reference_mask(log.t, log.tau, load_robot(root / "limited.toml").tau_max, 0.02, 0.3)
    common = [root / "clipped.csv", "--robot", root / "limited.toml", "--friction", root / "friction.toml"]
    code, out, _ = run_cli(["evaluate", *common, "--detector", root / "detector.toml", "--json"], capsys)
    assert code == 0
    tot = json.loads(out)["totals"]
    assert tot["false_alarms"] == 0 and tot["saturation_episodes"] == reference_runs(mask) > 0
    assert tot["saturated_s"] == pytest.approx(mask.mean() * (log.t[-1] - log.t[0]))
    assert tot["saturated_fraction"] == pytest.approx(mask.mean())
    code, out, _ = run_cli(["evaluate", *common, "--detector", root / "off.toml", "--json"], capsys)
    tot = json.loads(out)["totals"]
    assert tot["false_alarms"] >= 1 and tot["saturation_episodes"] is None and tot["saturated_s"] is None
    code, out, _ = run_cli(["evaluate", *common, "--detector", root / "detector.toml"], capsys)
    assert "sat %" in out and f"{100 * mask.mean():.2f}" in out.splitlines()[-1]
    code, out, _ = run_cli(["detect", *common, "--detector", root / "detector.toml", "--json"], capsys)
    events = json.loads(out)["logs"][0]["events"]
    assert [e["signal"] for e in events] == ["saturation"] * reference_runs(mask)


def test_info_reports_time_at_the_limit(files, capsys):
    root = files
    log = read_log(root / "clipped.csv")
    code, out, _ = run_cli(["info", root / "clipped.csv", "--robot", root / "limited.toml", "--json"], capsys)
    assert code == 0
    sat = json.loads(out)["logs"][0]["saturation"]
    at = np.zeros((log.t.size, 6), dtype=bool)
    lim = [BASE_LIMIT, 330.0, 150.0, 56.0, 56.0, 56.0]
    for k in range(log.t.size):
        for j in range(6):
            at[k, j] = abs(log.tau[k, j]) >= 0.98 * lim[j]
    assert sat["checked"] and sat["tau_max_nm"]["joint_1"] == BASE_LIMIT
    for j, name in enumerate(log.joint_names):
        assert sat["samples"][name] == int(at[:, j].sum())
        assert sat["saturated_s"][name] == pytest.approx(at[:, j].mean() * (log.t[-1] - log.t[0]))
    assert sat["samples"]["joint_1"] > 0 and sat["episodes"] == reference_runs(at.any(axis=1))
    code, out, _ = run_cli(["info", root / "clipped.csv", "--robot", root / "limited.toml"], capsys)
    assert "Saturation:" in out and f"joint_1 {sat['saturated_s']['joint_1']:.3f} s" in out
    code, out, _ = run_cli(["info", root / "clipped.csv", "--json"], capsys)
    sat = json.loads(out)["logs"][0]["saturation"]
    assert not sat["checked"] and "--robot" in sat["reason"]
    code, out, _ = run_cli(["info", root / "clipped.csv", "--robot", root / "no_limits.toml"], capsys)
    assert "no effort limits" in out


def test_detector_files_without_saturation_table_get_the_defaults(files):
    cfg = load_detector(ROOT / "configs" / "ar10-detector.toml")
    assert cfg.saturation == SaturationSettings()
    assert load_detector(files / "off.toml").saturation == OFF


@pytest.mark.parametrize("line, needle", [
    ("margin = -0.1", "[saturation] margin must not be negative"),
    ("margin = 1.0", "[saturation] margin must be below 1"),
    ('hold_s = "long"', "[saturation] hold_s must be a number"),
    ('enabled = "yes"', "[saturation] enabled must be true or false"),
])
def test_bad_saturation_settings_exit_2_naming_file_and_key(files, capsys, tmp_path, line, needle):
    text = (files / "detector.toml").read_text()
    key = line.split(" = ")[0]
    start = text.index("[saturation]")
    head, tail = text[:start], text[start:]
    tail = "\n".join(line if ln.startswith(key + " =") else ln for ln in tail.splitlines()) + "\n"
    bad = tmp_path / "bad.toml"
    bad.write_text(head + tail)
    with pytest.raises(DetectError, match=r"bad\.toml: " + needle.replace("[", r"\[").replace("]", r"\]")):
        load_detector(bad)
    code, out, err = run_cli(["detect", files / "clipped.csv", "--robot", files / "limited.toml",
                              "--friction", files / "friction.toml", "--detector", bad], capsys)
    assert code == 2 and needle in err and str(bad) in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def _with_external(log, joint: int, size: float, at_s: float, duration_s: float = 0.03):
    """The log with a constant external torque on one joint for ``duration_s`` taken off its measured torque
    (a virtual contact at full size from its first sample)."""
    ext = np.zeros_like(log.tau)
    ext[(log.t >= at_s) & (log.t <= at_s + duration_s), joint] = size
    return dataclasses.replace(log, tau=log.tau - ext)


def test_a_virtual_impact_past_a_drive_limit_is_judged_on_the_recorded_drive(arm):
    """A virtual collision models drives that absorb the contact: its tau_m - tau_ext may pass a joint's
    limit, but the drives gave the recorded torque, so that is not drive saturation (which would suppress
    the trial from its first sample); a log's own saturation still suppresses."""
    from arcollide.detect.pipeline import saturation_for
    from arcollide.detect.sensitivity import _with_torque

    nominal, friction, log = arm["nominal"], arm["friction"], arm["plain"].log
    cfg = _detector(arm["thresholds"])
    elbow = nominal.tau_max[2]
    hit = _with_external(log, 2, 1.5 * elbow, at_s=10.0)
    assert np.abs(hit.tau[:, 2]).max() > elbow  # past the limit as the observer sees it

    def detections(terms):
        return [e["t"] for e in collision_events(detect_events(compute_signals(terms, cfg), cfg))
                if 10.0 <= e["t"] <= 10.12]

    # judged on the torque the observer sees, the impact is taken for a drive at its limit
    naive = prepare_log(hit, nominal, friction)
    assert saturation_for(naive, cfg.saturation).suppressed.any() and not detections(naive)
    # sensitivity's trials and tune's virtual logs keep the drives as recorded: detected
    base = prepare_log(log, nominal, friction)
    compute_signals(base, cfg)
    trial = _with_torque(base, hit.tau)
    assert not saturation_for(trial, cfg.saturation).suppressed.any() and detections(trial)
    tuned = make_tune_log(hit, Labels(np.zeros(0), np.zeros(0)), nominal, friction, drive_log=log)
    assert np.array_equal(tuned.terms.drive_tau, base.tau_m) and detections(tuned.terms)
    # a log that does saturate keeps its own episodes under a virtual collision
    limited, clipped = arm["limited"], arm["clipped"].log
    own = prepare_log(clipped, limited, friction)
    compute_signals(own, cfg)
    again = _with_torque(own, _with_external(clipped, 2, 20.0, at_s=10.0).tau)
    assert np.array_equal(saturation_for(again, cfg.saturation).suppressed,
                          saturation_for(own, cfg.saturation).suppressed)
    assert saturation_for(own, cfg.saturation).suppressed.any()


def test_at_limit_in_row_blocks_is_the_plain_comparison():
    from arcollide.logs.saturation import _ROWS, at_limit

    rng = np.random.default_rng(8)
    lim = np.array([100.0, np.inf, 0.0, 20.0])
    level = np.where(np.isfinite(lim) & (lim > 0), (1.0 - 0.02) * lim, np.inf)  # the documented rule
    for rows in (0, 1, 5, _ROWS, 2 * _ROWS + 3):
        tau = rng.normal(0.0, 60.0, (rows, 4))
        tau[::7, 0] = 98.0  # at the level itself: at the limit
        for x in (tau, tau.astype(np.float32), np.asfortranarray(tau), tau[:, ::-1]):
            got = at_limit(x, lim, 0.02)
            assert got.shape == x.shape and got.dtype == bool
            np.testing.assert_array_equal(got, np.abs(x.astype(np.float64)) >= level)
    one = rng.normal(0.0, 60.0, 50)
    np.testing.assert_array_equal(at_limit(one, np.array([30.0]), 0.02), np.abs(one) >= (1.0 - 0.02) * 30.0)


def test_episodes_are_the_runs_of_a_plain_difference():
    from arcollide.logs.saturation import episodes

    def reference(mask):  # the padded difference: +1 where a run starts, -1 after it ends
        d = np.diff(np.asarray(mask, dtype=np.int8), prepend=0, append=0)
        return np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1

    rng = np.random.default_rng(5)
    masks = [np.zeros(0, bool), np.array([True]), np.array([False]), np.ones(7, bool), np.zeros(7, bool)]
    masks += [rng.random(n) < p for n in (2, 3, 50, 10_000) for p in (0.05, 0.5, 0.95)]
    for mask in masks:
        got, want = episodes(mask), reference(mask)
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)
    assert episodes(np.array([[True], [True], [False]]))[1].tolist() == [1]  # (N, 1) read as (N,)


def test_a_hold_of_nothing_suppresses_nothing_unless_it_is_endless():
    from arcollide.detect.gates import hold

    t = np.arange(5) * 0.1
    assert not hold(t, np.zeros(5, bool), 0.3).any()
    assert hold(t, np.zeros(5, bool), np.inf).all()  # |t - (-inf)| <= inf, as for any trigger
    assert hold(t, np.zeros((5, 2), bool), 0.3).shape == (5, 2)
