"""Gates, thresholds, debounce, refractory merge, isolation, event format."""

from __future__ import annotations

import numpy as np

from arcollide.detect import gates
from arcollide.detect.events import (
    Criterion,
    alarm_mask,
    describe_events,
    exceedance,
    find_events,
    isolate_links,
    runs,
)
from arcollide.detect.pipeline import threshold_series


def test_runs_and_debounce_fire_time():
    t = np.arange(20) * 0.01
    alarm = np.zeros(20, dtype=bool)
    alarm[2:4] = True  # 2 samples: below debounce 3
    alarm[8:13] = True  # 5 samples: fires at sample 10
    s, e = runs(alarm)
    assert s.tolist() == [2, 8] and e.tolist() == [3, 12]
    spans = find_events(t, alarm, debounce=3, refractory_s=0.0)
    assert spans.fire.tolist() == [10] and spans.start.tolist() == [8] and spans.end.tolist() == [12]


def test_refractory_merges_close_crossings_only():
    t = np.arange(100) * 0.01
    alarm = np.zeros(100, dtype=bool)
    alarm[10:12] = True
    alarm[15:17] = True  # gap 0.04 s after the first: merged with refractory 0.05
    alarm[40:42] = True  # far away: separate
    spans = find_events(t, alarm, debounce=1, refractory_s=0.05)
    assert spans.fire.tolist() == [10, 40]
    assert spans.end.tolist() == [16, 41]
    assert len(find_events(t, alarm, debounce=1, refractory_s=0.0)) == 3


def test_hold_extends_trigger_by_time():
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.45, 0.6])
    trig = np.array([False, True, False, False, False, False])
    assert gates.hold(t, trig, 0.2).tolist() == [False, True, True, True, False, False]
    assert gates.hold(t, trig, 0.0).tolist() == trig.tolist()


def test_velocity_error_gate_any_joint_and_per_joint():
    t = np.arange(6) * 0.1
    dq = np.zeros((6, 2))
    ref = np.zeros((6, 2))
    ref[2, 1] = 0.5
    arm = gates.velocity_error_gate(t, ref, dq, threshold=[1.0, 0.1], hold_s=0.1)
    assert arm.tolist() == [False, False, True, True, False, False]
    per = gates.velocity_error_gate(t, ref, dq, threshold=0.1, hold_s=0.0, per_joint=True)
    assert per.shape == (6, 2) and per[:, 0].sum() == 0 and per[2, 1]


def test_target_gate_sign_change_and_acceleration():
    t = np.arange(10) * 0.1
    ref = np.zeros((10, 1))
    ref[3:6, 0] = 0.01  # start at 3 (sign 0 -> +), stop at 6 (+ -> 0); tiny acceleration
    g = gates.target_gate(t, ref, accel_threshold=np.inf, hold_s=0.0)
    assert np.flatnonzero(g).tolist() == [3, 6]
    g2 = gates.target_gate(t, ref, accel_threshold=0.05, hold_s=0.0, sign_change=False)
    assert np.flatnonzero(g2).tolist() == [3, 6]  # |accel| = 0.1 rad/s^2 there
    assert not gates.target_gate(t, ref, accel_threshold=1.0, hold_s=0.0, sign_change=False).any()


def test_time_varying_threshold_rises_with_target_acceleration():
    t = np.arange(5) * 0.01
    acc = np.array([[0.0, 0.0], [1.0, -2.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    base, slope = np.array([1.0, 2.0]), np.array([10.0, 0.0])
    thr = threshold_series(t, base, slope, acc, "joint")
    assert thr.shape == (5, 2)
    assert thr[1].tolist() == [11.0, 2.0] and thr[0].tolist() == [1.0, 2.0]
    thr_all = threshold_series(t, base, slope, acc, "all")
    assert thr_all[1, 0] == 21.0
    held = threshold_series(t, base, slope, acc, "joint", hold_s=0.02)
    assert held[:, 0].tolist() == [1.0, 11.0, 11.0, 11.0, 1.0]  # trailing window of 3 samples
    assert threshold_series(t, base, np.zeros(2), acc).shape == (2,)


def test_rising_on_every_joint_reads_only_the_acceleration_peak(ar10):
    """source "all": the (N, n) target acceleration is not made; the peak, made by blocks, is the same."""
    from arcollide._columns import abs_max_columns
    from arcollide.detect import DetectorConfig
    from arcollide.detect.pipeline import LogTerms, compute_signals

    rng = np.random.default_rng(3)
    n_rows = 3 * (1 << 16) + 5  # blocks of the peak, and a short last one
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, n_rows))
    dq_ref = np.cumsum(rng.standard_normal((n_rows, 2)), axis=0) * 1e-3
    whole = abs_max_columns(gates.target_acceleration(t, dq_ref))
    assert np.array_equal(gates.target_acceleration_peak(t, dq_ref), whole)
    assert np.array_equal(gates.target_acceleration_peak(t[:1], dq_ref[:1]), [0.0])
    from arcollide.friction import FrictionSet, JointFriction

    z = np.zeros_like(dq_ref)
    none = FrictionSet({j: JointFriction(j, "coulomb_viscous", {"Fc": 0.0, "sigma2": 0.0}) for j in "ab"})
    terms = LogTerms(t=t, q=z, dq=z, tau_m=z, dq_ref=dq_ref, p=z, gravity=z, coriolis_t=z, joint_names=("a", "b"),
                     source=None, metadata={}, model=None, friction=none)
    config = DetectorConfig(kind="residual", thresholds={"residual": 5.0}, threshold_rise={"residual": 2.0},
                            rise_source="all", rise_hold_s=0.01)
    thr = compute_signals(terms, config).thresholds["residual"]
    assert "target_acceleration" not in terms.cache.signals
    expected = threshold_series(t, np.full(2, 5.0), np.full(2, 2.0), gates.target_acceleration(t, dq_ref), "all",
                                hold_s=0.01)
    assert np.array_equal(thr.values(), expected)


def test_criteria_gate_and_event_description():
    n = 200
    t = np.arange(n) * 0.001
    rate = np.zeros((n, 3))
    residual = np.zeros((n, 3))
    rate[50:60, 1] = 5.0  # joint 2 crosses the rate threshold
    rate[120:130, 0] = 9.0  # suppressed by the gate
    residual[50:80, 0] = 3.0
    residual[50:80, 1] = 2.0  # joints 0 and 1 moved: contact on link 1 or beyond
    residual[50:80, 2] = 0.01
    gate = np.zeros(n, dtype=bool)
    gate[110:140] = True
    crit = [Criterion("rate", rate, np.full(3, 1.0), gate), Criterion("residual", residual, np.full(3, 10.0))]
    alarm = alarm_mask(crit)
    spans = find_events(t, alarm, debounce=2, refractory_s=0.01)
    assert spans.fire.tolist() == [51]
    links = isolate_links(residual, spans, spans.end + 30, fraction=0.1, scale=np.full(3, 10.0))
    assert links == [1]
    events = describe_events(t, spans, crit, ("a", "b", "c"), links)
    assert events == [{"t": t[51], "joints": ["b"], "signal": "rate", "peak": 5.0, "link": 1, "links": [1],
                       "t_end": t[59]}]
    # without a per-joint scale: relative to the largest change of that event
    assert isolate_links(residual, spans, spans.end + 30, fraction=0.5) == [1]
    # a soft gate (closed factor 5) raises the threshold to 5 instead of hiding the 9 at 120
    soft = [Criterion("rate", rate, np.full(3, 1.0), gate, closed_factor=5.0), crit[1]]
    spans = find_events(t, alarm_mask(soft), debounce=2, refractory_s=0.01)
    assert spans.fire.tolist() == [51, 121]
    tenfold = [Criterion("rate", rate, np.full(3, 1.0), gate, closed_factor=10.0), crit[1]]
    assert find_events(t, alarm_mask(tenfold), debounce=2, refractory_s=0.01).fire.tolist() == [51]


def test_gates_across_chunk_boundaries():
    n = 70_000
    t = np.arange(n) * 1e-3
    ref = np.ones((n, 2))
    ref[65_536:, 0] = -1.0  # reversal exactly at a chunk boundary
    ref[65_535:, 1] = 0.0  # stop one sample before it
    g = gates.target_gate(t, ref, accel_threshold=np.inf, hold_s=0.0, per_joint=True)
    assert np.flatnonzero(g[:, 0]).tolist() == [65_536]
    assert np.flatnonzero(g[:, 1]).tolist() == [65_535]
    dq = ref.copy()
    dq[65_530:65_540, 1] += 0.2
    v = gates.velocity_error_gate(t, ref, dq, 0.1, hold_s=0.0)
    assert np.flatnonzero(v).tolist() == list(range(65_530, 65_540))


def test_exceedance_equals_alarm_and_scales_with_margin():
    rng = np.random.default_rng(0)
    n = 5000
    sig = rng.standard_normal((n, 3))
    gate = rng.random(n) < 0.3
    crit = [Criterion("rate", sig, np.array([2.0, 2.5, 3.0]), gate), Criterion("residual", sig * 0.5, np.full(3, 1.5))]
    z = exceedance(crit)
    assert np.array_equal(z > 1.0, alarm_mask(crit))
    scaled = [Criterion(c.name, c.signal, c.threshold * 1.3, c.suppressed) for c in crit]
    assert np.array_equal(z > 1.3, alarm_mask(scaled))
    soft = [Criterion(c.name, c.signal, c.threshold, c.suppressed, closed_factor=2.0) for c in crit]
    assert np.array_equal(exceedance(soft) > 1.0, alarm_mask(soft))
    assert np.all(exceedance(soft) >= z)  # closed samples count again, against doubled thresholds


def test_events_described_from_kept_masks_are_the_same():
    """describe_events reading over_masks gives what comparing each event's samples gives; alarm_of is alarm_mask."""
    from arcollide.detect.events import ThresholdSeries, alarm_of, over_masks

    rng = np.random.default_rng(12)
    n, joints = 30_000, 3
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, n))
    rate = rng.standard_normal((n, joints))
    residual = rng.standard_normal((n, joints)) * 0.4
    gate = rng.random((n, joints)) < 0.2
    saturated = np.zeros(n, dtype=bool)
    saturated[2_000:2_500] = True
    drive = np.abs(rng.standard_normal((n, 1)))
    criteria = [
        Criterion("rate", rate, ThresholdSeries(np.full(joints, 3.0), np.full(joints, 0.2), drive), gate,
                  closed_factor=np.array([3.0, np.inf, 2.0]), saturated=saturated),
        Criterion("residual", residual, np.array([1.4, 1.5, np.inf]), gate[:, 0], saturated=saturated),
        Criterion("torque", residual * 3, np.full((n, joints), 4.2)),
    ]
    masks = over_masks(criteria)
    assert np.array_equal(alarm_of(masks), alarm_mask(criteria))
    spans = find_events(t, alarm_of(masks), debounce=1, refractory_s=0.02)
    assert len(spans) > 100
    links = isolate_links(residual, spans, np.minimum(spans.end + 40, n - 1), 0.3)
    names = ("a", "b", "c")
    assert (describe_events(t, spans, criteria, names, links, over=masks)
            == describe_events(t, spans, criteria, names, links))
