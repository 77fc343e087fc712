"""Search internals on synthetic arrays: window detection against detect's event rules,
label peaks against a per-sample loop, switching off unreached joints, candidate sampling,
search-space validation."""

from __future__ import annotations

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
from arcollide.tune.search import (
    LogStatistics,
    _block_max_rows,
    _block_split,
    _runmin,
    label_peaks,
    prune_unreached,
)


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
    st = LogStatistics("synthetic", {}, 0.0, len(starts), np.asarray(starts, float), np.asarray(ends, float),
                       seg=np.concatenate(seg), in_window=np.concatenate(inw), wt=t[widx])
    cand = Candidate("residual", 50.0, 0.0, "deadband", GateChoice("none") if gate is None else GateChoice("target", 1.0, 0.1),
                     1, 0.0, 1.2)
    st.window_signals[cand.signal_key] = {"residual": signal[widx]}
    if gate is not None:
        st.window_gates[cand.gate.key] = gate[widx]
    return st, cand


@pytest.mark.parametrize("debounce", [1, 3, 5])
def test_window_detection_matches_detect_event_rules(debounce):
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
    st, cand = _stats(sig, starts, ends, t, gate=gate)
    cand = Candidate(cand.kind, cand.gain, 0.0, cand.standstill, cand.gate, debounce, 0.0, 1.2)
    thr = {"residual": np.array([3.5, 1.8, 3.5])}
    detected, delay, peak = window_detection(st, cand, thr)
    # reference: detect's own run rules on the whole log, events matched to windows
    alarm = ((np.abs(sig) > thr["residual"]) & ~gate[:, None]).any(axis=1)
    spans = find_events(t, alarm, debounce, refractory_s=0.0)
    ev = t[spans.fire]
    for k, (s, e) in enumerate(zip(starts, ends)):
        hits = ev[(ev >= s) & (ev <= e + 0.1)]
        assert detected[k] == bool(hits.size), k
        if hits.size:
            assert delay[k] == pytest.approx(hits[0] - s)
    assert detected[0] and not detected[3]
    assert peak[3] < 1.0 < peak[0]


@pytest.mark.parametrize("debounce", [1, 3])
def test_label_peaks_match_a_per_sample_loop(debounce):
    rng = np.random.default_rng(10 + debounce)
    t = np.arange(8000) * 1e-3
    sig = rng.normal(0.0, 1.0, (t.size, 2))
    starts, ends = [1.0, 1.06, 5.0], [1.05, 1.3, 5.2]  # the second window starts right after the first
    gate = np.zeros(t.size, bool)
    gate[(t > 5.0) & (t < 5.1)] = True
    st, cand = _stats(sig, starts, ends, t, gate=gate)
    cand = Candidate(cand.kind, cand.gain, 0.0, cand.standstill, cand.gate, debounce, 0.0, 1.2)
    got = label_peaks(st, 0, cand)["residual"]
    # plain loop: per window sample, the smallest |signal| of the d samples ending there,
    # all in the same window and ungated; the largest such value over the window proper
    x = np.abs(st.window_signals[cand.signal_key]["residual"])
    g = st.window_gates[cand.gate.key]
    want = np.zeros((3, 2))
    for k in range(x.shape[0]):
        if not st.in_window[k]:
            continue
        for j in range(2):
            run = []
            for back in range(debounce):
                i = k - back
                same = i >= 0 and st.seg[i] == st.seg[k]
                run.append(0.0 if not same or g[i] else x[i, j])
            want[st.seg[k], j] = max(want[st.seg[k], j], min(run))
    assert np.array_equal(got, want)
    assert label_peaks(st, 0, cand)["residual"] is got  # cached per candidate


def test_prune_switches_off_only_joints_no_label_reaches():
    thr = {"rate": np.array([10.0, 10.0, 10.0]), "residual": np.array([2.0, 2.0, 2.0])}
    peaks = [{"rate": np.array([[12.0, 3.0, 0.0]]), "residual": np.array([[1.0, 2.5, 0.0]])},
             {"rate": np.zeros((0, 3)), "residual": np.zeros((0, 3))},  # a collision-free log
             {"rate": np.array([[9.0, 0.5, 10.0]]), "residual": np.array([[0.1, 0.2, 0.3]])}]
    out = prune_unreached(thr, peaks)
    assert np.array_equal(out["rate"], [10.0, np.inf, np.inf])  # reaching the threshold is not crossing it
    assert np.array_equal(out["residual"], [np.inf, 2.0, np.inf])
    # no label at all, or no joint reached: no evidence, nothing switched off
    assert prune_unreached(thr, peaks[1:2]) is thr
    assert prune_unreached(thr, [{"rate": np.zeros((1, 3)), "residual": np.zeros((1, 3))}]) is thr


def test_block_quiet_max_is_exact():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3, 10_007)).astype(np.float32)
    valid = np.ones(10_007, bool)
    valid[rng.integers(0, 10_007, 40)] = False
    valid[5000:6000] = False
    full, rows = _block_split(valid)
    bm = _block_max_rows(x)
    assert full.size and rows.size
    got = np.maximum(bm[:, full].max(axis=1), x[:, rows].max(axis=1))
    assert np.array_equal(got, x[:, valid].max(axis=1))
    y = rng.normal(size=(50, 2))
    ref = np.array([[y[max(0, i - 2): i + 1, j].min() for j in range(2)] for i in range(50)])
    assert np.array_equal(_runmin(y, 3), ref)


def test_candidate_budget_keeps_every_family():
    space = SearchSpace()
    cands = enumerate_candidates(space, 200, seed=1)
    assert len(cands) <= 200
    assert {c.family for c in cands} == {"torque", "residual", "rate-ungated", "rate-gated", "rate+residual"}
    assert cands == enumerate_candidates(space, 200, seed=1)  # deterministic
    # candidates sharing filters come together (the filters run once per setting)
    keys = [c.signal_key for c in cands]
    assert len({k for k in keys}) == sum(1 for i, k in enumerate(keys) if i == 0 or keys[i - 1] != k)


@pytest.mark.parametrize("change,word", [({"detectors": ["rate", "x"]}, "unknown detector"),
                                         ({"gates": ["none", "y"]}, "unknown gate"),
                                         ({"standstill": ["z"]}, "--standstill"),
                                         ({"margins": [0.5]}, "margin"),
                                         ({"debounce": [0]}, "--debounce"),
                                         ({"gains": [-1.0]}, "--gains")])
def test_search_space_validation(change, word):
    space = SearchSpace(**change)
    with pytest.raises(TuneError, match=word):
        space.validate()
