"""Search internals on synthetic arrays: window detection against detect's event rules,
label peaks against a per-sample loop, switching off unreached joints, candidate sampling,
search-space validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arcollide.detect.events import find_events
from arcollide.errors import TuneError
from arcollide.tune import (
    Candidate,
    GateChoice,
    SearchSpace,
    enumerate_candidates,
    window_detection,
)
from arcollide.tune.kernels import masked_runs, max_over, trailing_any, trailing_min_rows, valid_runs
from arcollide.tune.levels import CriterionLevels
from arcollide.tune.statistics import LogStatistics, PeakKey
from arcollide.tune.thresholds import label_peaks, prune_unreached


def _candidate(kind, *, gate=GateChoice("none"), debounce=1, rise=0.0, margin=1.2, rate_filter_s=0.01):
    return Candidate(kind=kind, gain=50.0, rate_filter_s=rate_filter_s, standstill="deadband", gate=gate,
                     debounce=debounce, rise=rise, margin=margin)


def _stats(signal, starts, ends, t, tolerance=0.1, gate=None, lead=5):
    idx, seg, inw = [], [], []
    for k, (s, e) in enumerate(zip(starts, ends)):
        a = np.searchsorted(t, s)
        b = np.searchsorted(t, e + tolerance, side="right")
        rows = np.arange(max(0, a - lead + 1), b)
        idx.append(rows)
        seg.append(np.full(rows.size, k))
        inw.append(rows >= a)
    widx = np.concatenate(idx)
    st = LogStatistics("synthetic", [], 0.0, len(starts), np.asarray(starts, float), np.asarray(ends, float),
                       window_label=np.concatenate(seg), in_window=np.concatenate(inw), window_t=t[widx])
    choice = GateChoice("none") if gate is None else GateChoice("target", 1.0, 0.1, per_joint=gate.ndim == 2)
    cand = _candidate("residual", gate=choice, rate_filter_s=0.0)
    st.window_signals[cand.signals] = {"residual": signal[widx]}
    if gate is not None:
        st.window_gates[cand.gate.mask] = gate[widx]
    return st, cand


@pytest.mark.parametrize("closed_factor", [np.inf, 1.5])
@pytest.mark.parametrize("per_joint", [False, True])
@pytest.mark.parametrize("debounce", [1, 3, 5, 7])  # 7: runs longer than the lead-ins of 4, reset at the windows' edges
def test_window_detection_matches_detect_event_rules(debounce, per_joint, closed_factor):
    rng = np.random.default_rng(debounce)
    t = np.cumsum(rng.uniform(0.0009, 0.0011, 20_000))
    sig = rng.normal(0.0, 0.2, (t.size, 3))
    starts = [2.0, 6.0, 11.0, 15.0]
    ends = [2.03, 6.5, 11.02, 15.4]
    amp = [4.0, 2.5, 6.0, 0.5]  # the last stays below threshold
    for s, e, a in zip(starts, ends, amp):
        w = (t >= s) & (t <= e)
        sig[w, 1] += a * np.sin(np.linspace(0, np.pi, w.sum()))
    gate = np.zeros(t.size, bool)
    gate[(t > 6.0) & (t < 6.2)] = True  # hides the start of the second window
    if per_joint:  # the same on joint 1, where the collision shows; joint 0 gated elsewhere
        gate = np.column_stack([(t > 11.0) & (t < 11.01), gate, np.zeros(t.size, bool)])
    st, cand = _stats(sig, starts, ends, t, gate=gate)
    soft = bool(np.isfinite(closed_factor))
    choice = GateChoice(cand.gate.kind, cand.gate.threshold, cand.gate.hold_s, cand.gate.per_joint, soft)
    cand = _candidate(cand.kind, gate=choice, rate_filter_s=0.0, debounce=debounce)
    base = np.array([3.5, 1.8, 3.5])
    # closed thresholds closed_factor times the open ones
    thr = CriterionLevels({"residual": base}, {"residual": base * closed_factor} if soft else {})
    detected, delay, peak = window_detection(st, cand, thr)
    # reference: detect's own run rules on the whole log, events matched to windows; where the
    # gate is closed the thresholds are closed_factor times higher (inf: suppressed)
    closed = gate if per_joint else gate[:, None]
    alarm = (np.abs(sig) > base * np.where(closed, closed_factor, 1.0)).any(axis=1)
    spans = find_events(t, alarm, debounce, refractory_s=0.0)
    ev = t[spans.fire]
    for k, (s, e) in enumerate(zip(starts, ends)):
        hits = ev[(ev >= s) & (ev <= e + 0.1)]
        assert detected[k] == bool(hits.size), k
        if hits.size:
            assert delay[k] == pytest.approx(hits[0] - s)
    assert detected[0] and not detected[3]
    assert peak[3] < 1.0 < peak[0]


@pytest.mark.parametrize("closed_factor", [np.inf, 2.0])
@pytest.mark.parametrize("per_joint", [False, True])
@pytest.mark.parametrize("debounce", [1, 3, 7])  # 7: runs longer than the lead-ins of 4, reset at the windows' edges
def test_label_peaks_match_a_per_sample_loop(debounce, per_joint, closed_factor):
    rng = np.random.default_rng(10 + debounce)
    t = np.arange(8000) * 1e-3
    sig = rng.normal(0.0, 1.0, (t.size, 2))
    starts, ends = [1.0, 1.06, 5.0], [1.05, 1.3, 5.2]  # the second window starts right after the first
    gate = np.zeros(t.size, bool)
    gate[(t > 5.0) & (t < 5.1)] = True
    if per_joint:
        gate = np.column_stack([gate, (t > 1.1) & (t < 1.2)])
    st, cand = _stats(sig, starts, ends, t, gate=gate)
    soft = bool(np.isfinite(closed_factor))
    choice = GateChoice(cand.gate.kind, cand.gate.threshold, cand.gate.hold_s, cand.gate.per_joint, soft)
    cand = _candidate(cand.kind, gate=choice, rate_filter_s=0.0, debounce=debounce)
    closed = np.full(2, closed_factor) if soft else None
    got = label_peaks(st, 0, cand, closed)["residual"]
    # plain loop: per window sample, the smallest |signal| of the d samples ending there,
    # all in the same window (divided by the closed factor where gated); the largest such
    # value over the window proper
    x = np.abs(st.window_signals[cand.signals]["residual"])
    g = st.window_gates[cand.gate.mask]
    want = np.zeros((3, 2))
    for k in range(x.shape[0]):
        if not st.in_window[k]:
            continue
        for j in range(2):
            run = []
            for back in range(debounce):
                i = k - back
                same = i >= 0 and st.window_label[i] == st.window_label[k]
                gated = g[i, j] if g.ndim == 2 else g[i]
                # a closed gate divides by its factor (inf: 0)
                run.append(0.0 if not same else x[i, j] / closed_factor if gated else x[i, j])
            want[st.window_label[k], j] = max(want[st.window_label[k], j], min(run))
    assert np.array_equal(got, want)
    assert label_peaks(st, 0, cand, closed)["residual"] is got  # cached per candidate and factor


def _segment_max(values, segment, n_segments):
    """The reference: gather each label's window samples proper, then reduce them (0 for none)."""
    out = np.zeros((n_segments,) + values.shape[1:])
    for k in range(n_segments):
        rows = values[segment == k]
        if rows.shape[0]:
            out[k] = np.maximum(rows.max(axis=0), 0.0)
    return out


def test_label_spans_find_each_window_proper():
    from arcollide.tune.kernels import LabelSpans

    # label 0: lead-in 2 (clipped at the log's start), label 1: none in the log, label 2: lead-in 4,
    # label 3: lead-in 4, its window running to the end of the arrays
    label = np.array([0] * 5 + [2] * 7 + [3] * 6)
    inw = np.array([0, 0, 1, 1, 1] + [0, 0, 0, 0, 1, 1, 1] + [0, 0, 0, 0, 1, 1], bool)
    spans = LabelSpans.of(label, inw, 4)
    assert spans.start.tolist() == [2, 5, 9, 16] and spans.stop.tolist() == [5, 5, 12, 18]
    assert spans.block_start.tolist() == [0, 5, 5, 12]
    assert spans.lead_ins_cover(5) and not spans.lead_ins_cover(6)  # the first window has nothing before it
    values = np.random.default_rng(2).normal(0.0, 1.0, (label.size, 3))
    np.testing.assert_array_equal(spans.max_in(values), _segment_max(values[inw], label[inw], 4))
    assert spans.max_in(values[:, 0]).shape == (4,)


@pytest.mark.parametrize("debounce", [1, 3])
def test_joint_detections_match_a_per_sample_loop(debounce):
    from arcollide.tune.perjoint import joint_detections

    rng = np.random.default_rng(30 + debounce)
    t = np.cumsum(rng.uniform(0.0009, 0.0011, 9000))
    sig = rng.normal(0.0, 1.0, (t.size, 3))
    starts, ends = [1.0, 1.06, 5.0, 7.5], [1.05, 1.3, 5.2, 7.6]
    for s, e in zip(starts, ends):
        w = (t >= s) & (t <= e)
        sig[w, 1] += 4.0 * np.sin(np.linspace(0, np.pi, w.sum()))
    gate = np.zeros(t.size, bool)
    gate[(t > 5.0) & (t < 5.1)] = True
    st, cand = _stats(sig, starts, ends, t, gate=gate)
    cand = _candidate(cand.kind, gate=cand.gate, rate_filter_s=0.0, debounce=debounce)
    thr = np.array([2.5, 3.0, 9.0])
    got = joint_detections(st, cand, CriterionLevels({"residual": thr}), "residual")
    # plain loop: the first window sample whose debounce run (same window, hard gate open) is over
    x = np.abs(st.window_signals[cand.signals]["residual"])
    g = st.window_gates[cand.gate.mask]
    want = np.full((4, 3), np.nan)
    for k in range(x.shape[0]):
        lab = st.window_label[k]
        if not st.in_window[k]:
            continue
        for j in range(3):
            run = [x[k - b, j] if k - b >= 0 and st.window_label[k - b] == lab and not g[k - b] else 0.0
                   for b in range(debounce)]
            if min(run) > thr[j] and np.isnan(want[lab, j]):
                want[lab, j] = st.window_t[k] - starts[lab]
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    np.testing.assert_allclose(got[~np.isnan(got)], want[~np.isnan(want)], rtol=0, atol=1e-12)
    assert np.isnan(got[:, 2]).all() and not np.isnan(got[:, 1]).any()


def test_per_joint_filter_takes_each_joints_best_filter():
    """Two candidates differing only in T: joint 0 detects more with the short filter, joint 1 with the
    long one; the composite takes each joint's and its statistics column by column."""
    import dataclasses

    from arcollide.tune.perjoint import compose_per_joint, filter_variants
    from arcollide.tune.thresholds import candidate_thresholds

    rng = np.random.default_rng(8)
    t = np.arange(12000) * 1e-3
    starts = [1.0, 3.0, 5.0, 7.0, 9.0]
    ends = [s + 0.05 for s in starts]
    short, long_ = (_candidate("rate", rate_filter_s=tf) for tf in (0.01, 0.05))
    signals = {}
    for cand, strong in ((short, 0), (long_, 1)):
        sig = rng.normal(0.0, 0.3, (t.size, 2))
        for s, e in zip(starts, ends):
            w = (t >= s) & (t <= e)
            sig[w, strong] += 5.0  # every label on this joint
            sig[w, 1 - strong] += 5.0 if s < 4 else 0.0  # two labels on the other
        signals[cand] = sig
    st, _ = _stats(signals[short], starts, ends, t)
    widx = np.concatenate([np.arange(max(0, np.searchsorted(t, s) - 4), np.searchsorted(t, e + 0.1, side="right"))
                           for s, e in zip(starts, ends)])
    st.quiet_s = 60.0
    st.window_signals = {c.signals: {"rate": signals[c][widx]} for c in (short, long_)}
    st.quiet_max = [CriterionLevels({"rate": np.array([1.0, 1.1])}), CriterionLevels({"rate": np.array([1.2, 0.9])})]
    cands = [short, long_]
    assert filter_variants(cands, [50.0], [0.01, 0.05]) == []  # both filters already there
    assert filter_variants([short], [50.0], [0.01, 0.05, 0.1]) == [dataclasses.replace(short, rate_filter_s=f)
                                                                    for f in (0.05, 0.1)]
    assert len(filter_variants([short], [25.0, 50.0], [0.01, 0.05])) == 3  # every gain with every filter
    (composite,) = compose_per_joint([st], cands)
    assert composite.rate_filter_s == (0.01, 0.05) and composite.gain == 50.0  # one gain: a number
    assert composite.filter_base == short.filter_base
    assert np.array_equal(st.quiet_max[2].open["rate"], [1.0, 0.9])
    np.testing.assert_array_equal(st.window_signals[composite.signals]["rate"][:, 0], signals[short][widx, 0])
    np.testing.assert_array_equal(st.window_signals[composite.signals]["rate"][:, 1], signals[long_][widx, 1])
    thr = candidate_thresholds([st], 2, composite)
    detected, _, _ = window_detection(st, composite, thr)
    assert detected.all()
    # the short filter as good on joint 1 too: a tie in collisions and delay goes to the shorter filter,
    # every joint takes it, and that composite is the member itself: none is added
    st.quiet_max = st.quiet_max[:2]
    st.window_signals[short.signals]["rate"][:, 1] = st.window_signals[long_.signals]["rate"][:, 1] * 2
    assert compose_per_joint([st], cands) == []


def test_per_joint_seeds_are_the_best_of_each_family_and_estimate():
    import dataclasses

    from arcollide.tune.perjoint import per_joint_seeds

    ranked = [
        _candidate("torque"),
        *(_candidate("rate", margin=m) for m in (1.2, 1.5, 2.0)),  # rate-ungated, first order
        dataclasses.replace(_candidate("rate"), rate_estimate="second_order"),
        dataclasses.replace(_candidate("rate"), gain=(25.0, 50.0)),  # already per joint
        *(_candidate("residual", margin=m, rate_filter_s=0.0) for m in (1.2, 1.5, 2.0)),
    ]
    seeds = per_joint_seeds(ranked, per_group=2)
    assert seeds == [ranked[1], ranked[2], ranked[4], ranked[6], ranked[7]]


def test_isolation_level_is_the_smallest_that_holds_the_training_links():
    from arcollide.detect.isolation import links_at_level
    from arcollide.tune.isolation import ISOLATION_LEVELS, MIN_ISOLATION_LABELS, calibrated_level, relabel_links

    rng = np.random.default_rng(12)
    rows = []
    for i in range(40):
        p = rng.dirichlet(np.full(6, 0.3))
        link = int(np.argmax(p)) if i % 4 else int(np.argsort(p)[-2])  # a quarter on the second most probable
        rows.append({"detected": True, "link": link, "link_probability": p.tolist()})
    rows.append({"detected": False, "link": 3})  # missed: does not count
    rows.append({"detected": True, "link": None, "link_probability": [1 / 6] * 6})  # no link in the labels
    level = calibrated_level(rows)
    usable = rows[:40]

    def held(lv):
        return sum(r["link"] in links_at_level(r["link_probability"], lv) for r in usable) / len(usable)

    assert held(level) >= 0.95
    smaller = [lv for lv in ISOLATION_LEVELS if lv < level]
    assert all(held(lv) < 0.95 for lv in smaller)
    assert calibrated_level(usable[: MIN_ISOLATION_LABELS - 1]) == 0.95  # too few: the default
    relabel_links(usable, 0.5)
    assert all(r["links_estimate"] == links_at_level(r["link_probability"], 0.5) for r in usable)
    assert all(r["link_estimate"] == r["links_estimate"][-1] for r in usable)


def test_prune_switches_off_only_joints_no_label_reaches():
    thr = CriterionLevels({"rate": np.array([10.0, 10.0, 10.0]), "residual": np.array([2.0, 2.0, 2.0])},
                          {"rate": np.array([30.0, 30.0, 30.0])})
    peaks = [{"rate": np.array([[12.0, 3.0, 0.0]]), "residual": np.array([[1.0, 2.5, 0.0]])},
             {"rate": np.zeros((0, 3)), "residual": np.zeros((0, 3))},  # a collision-free log
             {"rate": np.array([[9.0, 0.5, 10.0]]), "residual": np.array([[0.1, 0.2, 0.3]])}]
    out = prune_unreached(thr, peaks)
    assert np.array_equal(out["rate"], [10.0, np.inf, np.inf])  # reaching the threshold is not crossing it
    assert np.array_equal(out["residual"], [np.inf, 2.0, np.inf])
    assert out.closed["rate"] is thr.closed["rate"]  # a soft gate's closed thresholds follow their criterion
    # no label at all, or no joint reached: no evidence, nothing switched off
    assert prune_unreached(thr, peaks[1:2]) is thr
    assert prune_unreached(thr, [{"rate": np.zeros((1, 3)), "residual": np.zeros((1, 3))}]) is thr


def test_quiet_max_over_runs_is_exact():
    rng = np.random.default_rng(0)
    n = 10_007
    x = rng.normal(size=(3, n)).astype(np.float32)
    valid = np.ones(n, bool)
    valid[rng.integers(0, n, 40)] = False
    valid[5000:6000] = False
    cases = [valid, ~valid, np.ones(n, bool), np.zeros(n, bool)]
    for first, last in ((False, True), (True, False), (False, False)):
        v = valid.copy()
        v[0], v[-1] = first, last
        cases.append(v)
    single = np.zeros(n, bool)
    single[[0, 17, n - 1]] = True  # runs of one sample, at both ends too
    cases.append(single)
    for v in cases:
        ref = np.where(v, x, -np.inf).max(axis=1)
        assert np.array_equal(max_over(x, valid_runs(v)), ref)
    # a per-joint mask: one set of runs per joint
    per_joint = rng.random((n, 3)) > 0.3
    ref = np.array([np.where(valid & per_joint[:, j], x[j], -np.inf).max() for j in range(3)])
    assert np.array_equal(max_over(x, masked_runs(valid, per_joint)), ref)
    for d in (2, 3, 4, 5, 7, 8, 60):  # trailing windows [i - d + 1, i] against plain loops, odd and even d
        y = rng.normal(size=(50, 2))
        y[rng.random((50, 2)) < 0.1] = np.inf  # excluded samples, as the quiet maximum marks them
        ref = np.array([[y[max(0, i - d + 1): i + 1, j].min() for j in range(2)] for i in range(50)])
        rows = y.T.copy()
        assert np.array_equal(trailing_min_rows(rows, d).T, ref)
        assert np.array_equal(rows, y.T)  # the input is left as it was
        assert np.array_equal(trailing_min_rows(y.T.astype(np.float32), d).T, ref.astype(np.float32))
        scratch = y.T.copy()
        assert np.array_equal(trailing_min_rows(scratch, d, overwrite=True).T, ref)
        m = rng.random((50, 2)) < 0.1
        ref = np.array([[m[max(0, i - d + 1): i + 1, j].any() for j in range(2)] for i in range(50)])
        assert np.array_equal(trailing_any(m, d), ref)
        assert np.array_equal(trailing_any(m[:, 0], d), ref[:, 0])


def test_candidate_budget_keeps_every_family():
    space = SearchSpace()
    cands = enumerate_candidates(space, 200, seed=1)
    assert len(cands) <= 200
    assert {c.family for c in cands} == {"torque", "residual", "rate-ungated", "rate-gated", "rate+residual"}
    assert cands == enumerate_candidates(space, 200, seed=1)  # deterministic
    # candidates sharing filters come together (the filters run once per setting)
    keys = [c.signals for c in cands]
    assert len({k for k in keys}) == sum(1 for i, k in enumerate(keys) if i == 0 or keys[i - 1] != k)


def test_rate_residual_candidates_are_the_drawn_rate_ones_with_a_backstop():
    import dataclasses

    from arcollide.tune.detector import candidate_config

    space = SearchSpace()
    cands = enumerate_candidates(space, 300, seed=2)
    rate = {c for c in cands if c.kind == "rate"}
    both = [c for c in cands if c.kind == "rate+residual"]
    # each drawn rate candidate with the backstop once per residual filter
    assert len(cands) <= 300 and len(both) == len(rate) * len(space.residual_filters_s)
    assert {dataclasses.replace(c, kind="rate", residual_filter_s=0.0) for c in both} == rate
    assert {c.residual_filter_s for c in both} == set(space.residual_filters_s)
    assert all(c.residual_filter_s == 0.0 for c in rate)
    cand = next(c for c in both if c.gate.kind != "none" and c.rise > 0)
    names = ("a", "b")
    cfg = candidate_config(cand, CriterionLevels({"rate": np.array([10.0, 20.0]), "residual": np.array([3.0, 4.0])}),
                           names)
    # the rate is gated and rises; the residual backstop is neither
    assert cfg.gate.applies_to == ("rate",) and set(cfg.threshold_rise) == {"rate"}
    assert cfg.thresholds["residual"] == {"a": 3.0, "b": 4.0}
    # with the rate detector alone not searched, rate+residual is drawn from its own grid
    alone = enumerate_candidates(SearchSpace(detectors=["rate+residual"]), 50, seed=2)
    assert len(alone) == 50 and {c.kind for c in alone} == {"rate+residual"}


@pytest.mark.parametrize("change,word", [({"detectors": ["rate", "x"]}, "unknown detector"),
                                         ({"gates": ["none", "y"]}, "unknown gate"),
                                         ({"standstill": ["z"]}, "--standstill"),
                                         ({"margins": [0.5]}, "margin"),
                                         ({"debounce": [0]}, "--debounce"),
                                         ({"gains": [-1.0]}, "--gains"),
                                         ({"gate_modes": ["hard", "squishy"]}, "--gate-modes: unknown mode"),
                                         ({"rate_estimates": ["third_order"]}, "--rate-estimates: unknown estimate"),
                                         ({"rate_estimates": []}, "--rate-estimates: empty list")])
def test_search_space_validation(change, word):
    space = SearchSpace(**change)
    with pytest.raises(TuneError, match=word):
        space.validate()


def test_quiet_maxima_match_detect_signals_sample_by_sample(monkeypatch):
    """log_statistics' fast path (float32, valid runs, cached gates, one rate filter for the settings
    that differ in their residual filter only) against detect's own signals and plain masks, for
    arm-wide and per-joint gates, debounce and threshold rise."""
    import pandas as pd

    from arcollide.detect.pipeline import compute_signals, gate_mask
    from arcollide.robot import load_robot
    from arcollide.sim import make_true_robot, simulate_collision_log
    from arcollide.tune.data import make_tune_log
    from arcollide.tune.detector import candidate_config
    from arcollide.tune.statistics import log_statistics
    from tests.true_friction import true_steady_friction

    nominal = load_robot(Path(__file__).resolve().parents[1] / "configs" / "ar10.toml")
    robot = make_true_robot(nominal, robot_seed=0)
    friction = true_steady_friction(robot)
    sim = simulate_collision_log(robot, duration=10.0, n_collisions=2, seed=5, force_range=(20.0, 100.0))
    tlog = make_tune_log(sim.log, pd.DataFrame(sim.labels), nominal, friction)
    cands = [_candidate("rate+residual", gate=GateChoice(kind, thr, 0.1, per_joint, soft), debounce=d, rise=rise)
             for kind, thr in (("none", 0.0), ("target", 0.5), ("velocity_error", 0.02))
             for per_joint in ((False,) if kind == "none" else (False, True))
             for soft in ((False,) if kind == "none" else (False, True))
             for d, rise in ((1, 0.0), (3, 1.0))]
    import dataclasses

    # other rate filters, the second-order estimate and a filter per joint, from one observer run
    gated = GateChoice("target", 0.5, 0.1, False, True)
    cands += [dataclasses.replace(_candidate("rate+residual", rate_filter_s=tf, gate=gate, debounce=d), rate_estimate=est)
              for tf, est, gate, d in ((0.1, "first_order", GateChoice("none"), 3), (0.05, "second_order", gated, 1),
                                       ((0.01, 0.1, 0.02, 0.05, 0.01, 0.1), "second_order", GateChoice("none"), 1))]
    cands.append(dataclasses.replace(cands[-1], gain=(10.0, 25.0, 25.0, 50.0, 100.0, 50.0)))  # a gain per joint
    # the residual criterion through its low-pass: the backstop of a gated rate, and the residual alone
    cands += [dataclasses.replace(cands[3], residual_filter_s=0.1),
              dataclasses.replace(_candidate("residual", debounce=3), residual_filter_s=0.05)]
    tolerance, settle, after = 0.1, 0.5, 0.2
    from arcollide.detect import filters

    runs = []
    real = filters.observer_and_rates
    monkeypatch.setattr(filters, "observer_and_rates",
                        lambda t, p, u, g, specs: runs.append(specs) or real(t, p, u, g, specs))
    stats = log_statistics(tlog, cands, tolerance, settle, after)
    for specs in runs:  # each rate filter once per observer run
        keys = [(tuple(np.asarray(tc).tolist()), order) for tc, order in specs]
        assert len(keys) == len(set(keys))
    assert any(len(specs) > 1 for specs in runs)
    t = tlog.terms.t
    n = len(nominal.joint_names)
    excluded = np.zeros(t.size, bool)
    for s, e in zip(tlog.labels.start, tlog.labels.end):
        excluded[np.searchsorted(t, s, side="left"): np.searchsorted(t, e + tolerance + after, side="right")] = True
    n_settle = int(np.searchsorted(t, t[0] + settle, side="left"))
    checked = 0
    for k, cand in enumerate(cands):
        cfg = candidate_config(cand, CriterionLevels({c: np.ones(n) for c in cand.criteria}), nominal.joint_names)
        sig = compute_signals(tlog.terms, cfg)
        gate = gate_mask(tlog.terms, cfg)
        for crit in cand.criteria:
            x = np.abs(sig.signal(crit)) / sig.threshold_values(crit)  # base 1: the rise factor
            if cand.gated(crit) and cand.gate.soft:
                # the largest single closed sample after start-up, outside label windows
                closed = (gate if gate.ndim == 2 else gate[:, None]) & ~excluded[:, None]
                closed[:n_settle] = False
                want_closed = np.where(closed, x, -np.inf).max(axis=0)
                np.testing.assert_allclose(stats.quiet_max[k].closed[crit], want_closed, rtol=1e-6)
                checked += 1
            x[excluded] = np.inf  # a run reaching into a label window is not a quiet run
            run = np.array([x[max(0, i - cand.debounce + 1): i + 1].min(axis=0) for i in range(t.size)])
            valid = np.broadcast_to(~excluded[:, None], x.shape).copy()
            valid[: n_settle + cand.debounce - 1] = False
            if cand.gated(crit):
                g = gate if gate.ndim == 2 else gate[:, None]
                blocked = np.array([g[max(0, i - cand.debounce + 1): i + 1].any(axis=0) for i in range(t.size)])
                valid &= ~blocked
            want = np.where(valid, run, -np.inf).max(axis=0)
            np.testing.assert_allclose(stats.quiet_max[k].open[crit], want, rtol=1e-6)
            checked += 1
    n_soft = sum(1 for c in cands if c.gate.soft)  # the rate is gated, the residual backstop never
    assert checked == sum(len(c.criteria) for c in cands) + n_soft


@pytest.mark.parametrize("prune", [False, True])
def test_leave_one_out_thresholds_match_thresholds_set_on_the_others(prune):
    from arcollide.tune.thresholds import candidate_thresholds, loo_thresholds

    rng = np.random.default_rng(3)
    cand = _candidate("rate+residual", margin=1.5)
    stats = []
    for i in range(7):
        n_labels = 0 if i in (1, 4) else int(rng.integers(1, 4))
        st = LogStatistics(f"log{i}", [CriterionLevels({c: rng.uniform(0.5, 2.0, 3) for c in cand.criteria})],
                           0.0 if i == 5 else 60.0, n_labels, np.zeros(n_labels), np.zeros(n_labels))
        st.label_peaks[PeakKey(0, None)] = {c: rng.uniform(0.0, 3.5, (n_labels, 3)) for c in cand.criteria}
        stats.append(st)
    stats[2].quiet_max[0].open["rate"][1] = 9.0  # one log holds a maximum
    stats[3].quiet_max[0].open["residual"][0] = -np.inf  # fully gated there
    got = loo_thresholds(stats, 0, cand, prune)
    for i in range(len(stats)):
        want = candidate_thresholds([s for j, s in enumerate(stats) if j != i], 0, cand, prune)
        assert (got[i] is None) == (want is None)
        for c in cand.criteria:
            assert np.array_equal(got[i][c], want[c]), (i, c)
    assert any(np.isinf(g[c]).any() for g in got for c in cand.criteria) == prune
    # a single log, or only one log with quiet time: nothing to set thresholds on for it
    assert loo_thresholds(stats[:1], 0, cand, prune) == [None]
    quiet_once = [stats[5], stats[0]]
    assert loo_thresholds(quiet_once, 0, cand, prune)[1] is None


def test_the_backstop_does_not_lose_a_recall_tie_to_the_rate_alone():
    import dataclasses

    from arcollide.tune.scoring import CandidateScore

    rate = _candidate("rate", gate=GateChoice("velocity_error", 0.02, 0.1), debounce=3, rise=1.0)
    both = dataclasses.replace(rate, kind="rate+residual")
    rate_thr = {"rate": np.array([10.0, 20.0, np.inf])}
    closed = {"rate": np.array([30.0, 40.0, np.inf])}
    delays = np.array([0.01, 0.02])

    def score(index, cand, thresholds, peaks):
        return CandidateScore(index=index, candidate=cand, thresholds=thresholds, collisions=2, detected=2,
                              delays_s=delays, peak_ratio=np.array(peaks))

    alone = score(0, rate, CriterionLevels(rate_thr, closed), [2.0, 3.0])
    # same collisions and delays; the backstop only adds detection margin
    with_backstop = score(1, both, CriterionLevels({**rate_thr, "residual": np.array([5.0, 6.0, 7.0])}, closed),
                          [2.0, 3.5])
    assert alone.watched == with_backstop.watched == 2  # the residual backstop is not counted
    assert sorted([alone, with_backstop], key=lambda s: s.rank_key())[0] is with_backstop
    # a residual detector's residual is a criterion like any other
    res = score(2, dataclasses.replace(rate, kind="residual"), CriterionLevels({"residual": np.array([5.0, 6.0, 7.0])}),
                [2.0, 3.0])
    assert res.watched == 3
    # more leave-one-log-out alarms still rank the backstop below the rate alone
    worse = dataclasses.replace(with_backstop, loo_alarm_logs=1)
    assert sorted([worse, alone], key=lambda s: s.rank_key())[0] is alone


def test_the_no_detector_message_names_a_gain_chosen_per_joint():
    """A per-joint composite may be the best-ranked candidate: its gains are a list (was a TypeError)."""
    from types import SimpleNamespace

    from arcollide.tune.run import _detects_none

    sel = {"training": {"collisions": 4}, "candidate": {"kind": "rate+residual", "gain": [25.0, 50.0, 100.0]}}
    best = SimpleNamespace(recall=0.0, detected=0, collisions=4, loo_alarm_logs=0)
    line = _detects_none(sel, [best], None)
    assert "gain [1/s] 25,50,100" in line and "detects none of the 4 training collisions" in line


def test_the_race_runs_on_every_third_log_only_with_logs_and_candidates_to_spare():
    from arcollide.tune.race import KEEP_LEAST, MIN_LOGS, keep_count, race_plan

    assert race_plan(MIN_LOGS - 1, 1000) is None  # a first round of one log ranks on nothing
    assert race_plan(20, KEEP_LEAST) is None  # it would keep them all
    plan = race_plan(10, 1000)
    assert plan.first == (0, 3, 6, 9) and plan.rest == (1, 2, 4, 5, 7, 8)
    assert keep_count(1000) == 100 and keep_count(200) == KEEP_LEAST


def test_log_statistics_leaves_no_garbage_for_the_cycle_collector():
    """Each observer setting's signal passes and the log's masks go with their last reference: a
    reference cycle kept them (GBs on a long log) until the cyclic collector ran, which on a cluster
    worker tuning log after log was too late."""
    import gc

    import pandas as pd

    from arcollide.robot import load_robot
    from arcollide.sim import make_true_robot, simulate_collision_log
    from arcollide.tune import statistics
    from arcollide.tune.data import make_tune_log
    from tests.true_friction import true_steady_friction

    nominal = load_robot(Path(__file__).resolve().parents[1] / "configs" / "ar10.toml")
    robot = make_true_robot(nominal, robot_seed=0)
    sim = simulate_collision_log(robot, duration=8.0, n_collisions=1, seed=5, force_range=(20.0, 100.0))
    tlog = make_tune_log(sim.log, pd.DataFrame(sim.labels), nominal, true_steady_friction(robot))
    gated = GateChoice("target", 0.5, 0.1, False, True)
    cands = [_candidate("rate+residual", gate=gate, debounce=d, rise=rise, rate_filter_s=tf)
             for gate in (GateChoice("none"), gated) for d, rise in ((1, 0.0), (3, 1.0)) for tf in (0.01, 0.05)]
    gc.collect()
    gc.disable()
    try:
        stats = statistics.log_statistics(tlog, cands, 0.1, 0.5, 0.2)
        left = [o for o in gc.get_objects() if isinstance(o, (statistics._SignalPass, statistics._LogMasks))]
    finally:
        gc.enable()
    assert all(q is not None for q in stats.quiet_max)
    assert left == []
