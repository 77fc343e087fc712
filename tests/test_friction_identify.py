"""Friction identification from synthetic sweeps: accuracy bar, pooling, bad input."""

import dataclasses

import numpy as np
import pytest

from arcollide.errors import FrictionError
from arcollide.friction import evaluate, fit_friction, static_level
from arcollide.friction.fit import fit_candidates, fit_model
from arcollide.friction.segment import find_plateaus
from arcollide.friction.synthetic import relative_rms_error, sweep_log
from arcollide.logs.jointlog import JointLog

# A joint with a clear Stribeck dip (high gear ratio) and a nearly linear one.
DIP = {"Fc": 10.0, "Fs": 15.0, "vs": 0.08, "delta": 1.5, "sigma2": 8.0}
LINEAR = {"Fc": 1.0, "Fs": 1.1, "vs": 0.05, "delta": 2.0, "sigma2": 3.0}
SPEEDS = np.geomspace(0.01, 1.5, 10)


def _gravity(names, q):
    return 20.0 * np.cos(q)


@pytest.fixture(scope="module")
def dip_log():
    return sweep_log("stribeck", DIP, joint=1, n_joints=3, seed=1)


@pytest.fixture(scope="module")
def linear_log():
    return sweep_log("stribeck", LINEAR, joint=1, n_joints=3, seed=2)


@pytest.mark.parametrize("truth_name", ["dip", "linear"])
@pytest.mark.parametrize("with_target", [True, False])
def test_accuracy_bar(truth_name, with_target, dip_log, linear_log):
    truth = DIP if truth_name == "dip" else LINEAR
    log = dip_log if truth_name == "dip" else linear_log
    if not with_target:
        log = dataclasses.replace(log, dq_ref=None, q_ref=None)
    result = fit_friction(log, gravity=_gravity)
    assert list(result.joints) == ["joint_2"]  # the held joints are not "swept"
    a = result.joints["joint_2"]
    assert len(a.levels) == 10 and a.n_plateaus == 20
    np.testing.assert_allclose(a.speeds, SPEEDS, rtol=0.01)
    err = relative_rms_error(a.chosen, a.fit.params, "stribeck", truth, 0.01, 1.5)
    assert err < 0.03, (a.chosen, err)
    # The paper's model alone is also good enough on these joints.
    paper = a.fits["paper"]
    assert relative_rms_error("paper", paper.params, "stribeck", truth, 0.01, 1.5) < 0.03
    # Coulomb + viscous cannot describe the dip; the criterion must not pick it there.
    if truth_name == "dip":
        assert a.chosen in ("stribeck", "paper")
        assert relative_rms_error("coulomb_viscous", a.fits["coulomb_viscous"].params,
                                  "stribeck", truth, 0.01, 1.5) > 0.05
    # Half-sum recovers g(q) = 20 cos(q) within the noise.
    assert a.gravity.rms < 0.15 and abs(a.gravity.mean_offset) < 0.05


def test_points_and_friction_file_entry(dip_log):
    a = fit_friction(dip_log, model="paper").joints["joint_2"]
    assert a.chosen == "paper" and a.criterion == "user"
    pts = a.points()
    assert len(pts) == 10 and set(pts[0]) == {"v", "measured", "spread", "fitted", "raw"}
    for p in pts:
        fp = a.fit.params  # the paper's formula, written out
        assert p["fitted"] == pytest.approx(fp["a"] + fp["b"] * np.exp(-fp["c"] * p["v"]) + fp["d"] * p["v"])
        true = evaluate("stribeck", DIP, np.array([p["v"]]))[0]
        assert p["fitted"] == pytest.approx(true, rel=0.03)
        assert p["measured"] == pytest.approx(true, abs=0.1)
        assert 0 < p["spread"] < 0.5
    jf = a.friction()
    assert jf.model == "paper" and jf.n_plateaus == 20 and jf.n_levels == 10
    assert jf.v_min == pytest.approx(0.01, rel=0.01) and jf.v_max == pytest.approx(1.5, rel=0.01)
    assert set(jf.uncertainty) == {"a", "b", "c", "d"}
    assert 0 < jf.uncertainty["d"] < 0.5
    assert "stribeck" in jf.candidates and "paper" not in jf.candidates


def test_several_joints_in_one_log_and_files_pooled():
    a = sweep_log("stribeck", DIP, joint=0, n_joints=2, seed=3, speeds=SPEEDS[::2])
    b = sweep_log("stribeck", LINEAR, joint=1, n_joints=2, seed=4)
    # One log that sweeps joint_1 and then joint_2.
    t = np.concatenate([a.t, b.t + a.t[-1] + 0.01])

    def cat(x, y):
        return np.concatenate([x, y])

    q_a, q_b = a.q.copy(), b.q.copy()
    q_b[:, 0] = a.q[-1, 0]  # joint_1 stays where its sweep ended
    q_a[:, 1] = b.q[0, 1]
    both = JointLog(t=t, q=cat(q_a, q_b), dq=cat(a.dq, b.dq), tau=cat(a.tau, b.tau),
                    dq_ref=cat(a.dq_ref, b.dq_ref), joint_names=a.joint_names)
    res = fit_friction(both)
    assert sorted(res.joints) == ["joint_1", "joint_2"]
    assert len(res.joints["joint_1"].levels) == 5
    # A second file with the other half of joint_1's speeds is pooled.
    a2 = sweep_log("stribeck", DIP, joint=0, n_joints=2, seed=5, speeds=SPEEDS[1::2])
    res2 = fit_friction([both, a2], joints=["joint_1"])
    j1 = res2.joints["joint_1"]
    assert len(j1.levels) == 10 and j1.n_plateaus == 20
    assert relative_rms_error(j1.chosen, j1.fit.params, "stribeck", DIP, 0.01, 1.5) < 0.03
    assert {tr.source for tr in j1.traces} == {"<in-memory log>"}


def test_manual_segments_override(linear_log):
    report = find_plateaus(linear_log, "joint_2")
    spans = [(p.t_start, p.t_end) for p in report.plateaus]
    res = fit_friction(linear_log, segments={(None, "joint_2"): spans})
    a = res.joints["joint_2"]
    assert len(a.levels) == 10
    assert relative_rms_error(a.chosen, a.fit.params, "stribeck", LINEAR, 0.01, 1.5) < 0.03


def test_robust_fit_resists_an_outlier_level():
    v = SPEEDS
    f = evaluate("stribeck", DIP, v)
    f_bad = f.copy()
    f_bad[6] += 3.0
    plain = fit_model("paper", v, f_bad)
    robust = fit_model("paper", v, f_bad, robust=True)
    err_plain = relative_rms_error("paper", plain.params, "stribeck", DIP, 0.01, 1.5)
    err_robust = relative_rms_error("paper", robust.params, "stribeck", DIP, 0.01, 1.5)
    assert err_robust < 0.5 * err_plain


def test_sign_constraints_hold():
    # Friction that falls with speed would need a negative viscous term.
    v = SPEEDS
    f = 5.0 - 1.0 * v
    fits, _ = fit_candidates(v, f)
    assert fits["coulomb_viscous"].params["sigma2"] >= -1e-8
    assert fits["paper"].params["d"] >= -1e-8
    assert fits["stribeck"].params["sigma2"] >= -1e-8


def test_criterion_prefers_simple_model_and_static_level_stays_sane():
    # Pure Coulomb + viscous with noise: BIC should mostly choose it, and no
    # candidate may extrapolate a wild static level from noise at low speed.
    v = SPEEDS
    truth = {"Fc": 2.0, "sigma2": 4.0}
    chosen = []
    for seed in range(12):
        f = evaluate("coulomb_viscous", truth, v) + np.random.default_rng(seed).normal(0.0, 0.02, v.size)
        fits, best = fit_candidates(v, f, criterion="bic")
        chosen.append(best)
        for name, fit in fits.items():
            assert abs(static_level(name, fit.params) - 2.0) < 0.3, (seed, name, fit.params)
    assert chosen.count("coulomb_viscous") >= 7, chosen


# ---- bad input -------------------------------------------------------------------


def test_joint_that_never_reverses(dip_log):
    first_negative = np.flatnonzero(dip_log.dq_ref[:, 1] < 0)[0]
    one_way = dip_log.take(slice(0, first_negative))
    with pytest.raises(FrictionError, match="never reverses"):
        fit_friction(one_way, joints=["joint_2"])


@pytest.mark.parametrize("model, need", [("stribeck", 6), (None, 3)])
def test_too_few_plateaus(model, need):
    log = sweep_log("stribeck", DIP, joint=0, speeds=[0.1, 0.5], seed=6)
    with pytest.raises(FrictionError, match=rf"found 2 speed levels.*4 plateaus.*at least {need}"):
        fit_friction(log, model=model)


def test_plateaus_too_short():
    log = sweep_log("stribeck", DIP, joint=0, speeds=[0.4, 0.6, 0.8, 1.0],
                    q_range=(-0.04, 0.04), accel=20.0, seed=7)
    with pytest.raises(FrictionError, match="plateaus too short.*longest"):
        fit_friction(log, joints=["joint_1"])


def test_passes_that_do_not_overlap(linear_log):
    # Positive passes only over the lower half, negative ones only over the upper.
    spans = []
    for p in find_plateaus(linear_log, "joint_2").plateaus:
        half = p.q < -0.05 if p.direction > 0 else p.q > 0.05
        spans.append((float(p.t[half][0]), float(p.t[half][-1])))
    with pytest.raises(FrictionError, match=r"do not overlap in position.*\+ covers"):
        fit_friction(linear_log, segments={(None, "joint_2"): spans})


def test_named_joint_that_does_not_move(dip_log):
    with pytest.raises(FrictionError, match="joint joint_1 does not move") as err:
        fit_friction(dip_log, joints=["joint_1"])
    assert "\n" not in str(err.value)


def test_unknown_joint_and_model(dip_log):
    with pytest.raises(FrictionError, match="in none of the logs"):
        fit_friction(dip_log, joints=["elbow"])
    with pytest.raises(FrictionError, match="unknown friction model"):
        fit_friction(dip_log, model="lugre")


def test_without_joint_names_the_specific_problem_is_reported(dip_log):
    first_negative = np.flatnonzero(dip_log.dq_ref[:, 1] < 0)[0]
    with pytest.raises(FrictionError, match="joint_2 never reverses"):
        fit_friction(dip_log.take(slice(0, first_negative)))
    still = dataclasses.replace(dip_log, q=np.zeros_like(dip_log.q), dq=np.zeros_like(dip_log.dq),
                                dq_ref=None, q_ref=None)
    with pytest.raises(FrictionError, match="no joint moves back and forth"):
        fit_friction(still)


def test_recorded_target_with_float_noise_still_gives_plateaus(linear_log):
    noisy = linear_log.dq_ref + 1e-7 * np.random.default_rng(0).standard_normal(linear_log.dq_ref.shape)
    report = find_plateaus(dataclasses.replace(linear_log, dq_ref=noisy), "joint_2")
    assert len(report.plateaus) == 20
    assert all(np.isfinite(p.target_speed) for p in report.plateaus)


def test_target_that_is_never_constant_falls_back_to_measured_velocity(linear_log):
    wobbly = linear_log.dq_ref + 1e-3 * np.sin(50.0 * linear_log.t)[:, None]
    report = find_plateaus(dataclasses.replace(linear_log, dq_ref=wobbly), "joint_2")
    assert len(report.plateaus) == 20
    assert all(np.isnan(p.target_speed) for p in report.plateaus)


def test_position_normalization_moves_short_levels_to_the_reference_range():
    # Friction with a 3 % position ripple on its Coulomb part; fast levels
    # cover 1 rad, slow ones 0.04 rad around a spot where the ripple is high.
    from arcollide.friction.symmetric import SpeedLevel, normalize_positions

    def ripple(q):
        return 1.0 + 0.03 * np.sin(4.0 * q + 1.3)

    sigma2 = 3.0
    levels, want = [], []
    for v in SPEEDS:
        half = 0.02 if v < 0.2 else 0.5
        q = np.linspace(-half, half, max(5, int(2 * half / 0.01)))
        g = evaluate("stribeck", {**DIP, "sigma2": 0.0}, np.array([v]))[0]
        diff = g * ripple(q) + sigma2 * v
        levels.append(SpeedLevel(speed=v, friction=float(diff.mean()), spread=float(diff.std()),
                                 n_plateaus=2, n_bins=q.size, q=q, difference=diff,
                                 half_sum=np.zeros_like(q), config=np.zeros((q.size, 1))))
        ref = np.linspace(-0.5, 0.5, 1001)
        want.append(g * ripple(ref).mean() + sigma2 * v)
    before = np.array([lv.friction for lv in levels])
    assert normalize_positions(levels, sigma2)
    after = np.array([lv.friction for lv in levels])
    want = np.array(want)
    slow = SPEEDS < 0.2
    assert np.max(np.abs(before[slow] / want[slow] - 1)) > 0.015  # the bias is there
    np.testing.assert_allclose(after, want, rtol=0.003)
    assert all(lv.raw_friction == b for lv, b in zip(levels, before))


def test_position_normalization_leaves_equal_ranges_alone(dip_log):
    a = fit_friction(dip_log).joints["joint_2"]
    assert all(lv.position_factor == 1.0 and lv.raw_friction == lv.friction for lv in a.levels)


def test_jobs_give_the_same_result(dip_log, linear_log):
    other = dataclasses.replace(linear_log, joint_names=("joint_4", "joint_5", "joint_6"))
    serial = fit_friction([dip_log, other], jobs=1)
    parallel = fit_friction([dip_log, other], jobs=2)
    assert list(serial.joints) == list(parallel.joints) == ["joint_2", "joint_5"]
    for name in serial.joints:
        assert serial.joints[name].fit.params == parallel.joints[name].fit.params
