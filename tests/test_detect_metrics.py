"""Evaluation figures against an independent count written here."""

from __future__ import annotations

import numpy as np
import pytest

from arcollide.detect.metrics import LabelTable, evaluate_log, total_metrics, window_union_length
from arcollide.errors import DetectError


def brute_force(events, windows, t0, t1, tol):
    """Count by hand: loops, a fine time grid for the free-motion time."""
    detected, delays = [], []
    for s, e in windows:
        hits = [x for x in sorted(events) if s <= x <= e + tol]
        detected.append(bool(hits))
        if hits:
            delays.append(hits[0] - s)
    fa = sum(1 for x in events if not any(s <= x <= e + tol for s, e in windows))
    grid = np.linspace(t0, t1, 2_000_001)
    covered = np.zeros(grid.size, dtype=bool)
    for s, e in windows:
        covered |= (grid >= s) & (grid <= e + tol)
    free = (t1 - t0) * (1.0 - covered.mean())
    return detected, delays, fa, free


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_independent_count(seed):
    rng = np.random.default_rng(seed)
    t0, t1, tol = 0.0, 100.0, 0.1
    starts = np.sort(rng.uniform(1, 95, 8))
    ends = starts + rng.uniform(0.0, 1.0, 8)
    ends[3] = starts[3]  # a zero-length window (an impact)
    events = list(rng.uniform(0, 100, 25))
    events += [starts[0] + 0.01, starts[0] + 0.02, ends[1] + 0.05, ends[2] + 0.2]  # in, in, tol, out
    labels = LabelTable(starts, ends, [{"kind": "push", "peak_tau_ext": float(i)} for i in range(8)])
    m = evaluate_log(np.array(events), labels, t0, t1, tol)
    det, delays, fa, free = brute_force(events, list(zip(starts, ends)), t0, t1, tol)
    assert m.collisions == 8
    assert m.detected == sum(det)
    assert [row["detected"] for row in m.labels] == det
    assert m.false_alarms == fa
    assert abs(m.free_motion_s - free) < 1e-3
    assert np.allclose(sorted(m.delays_s), sorted(delays))
    d = m.as_dict()
    assert d["recall"] == pytest.approx(sum(det) / 8)
    assert d["false_alarms_per_hour"] == pytest.approx(fa / m.free_motion_s * 3600)
    assert d["delay_ms"]["max"] == pytest.approx(max(delays) * 1000)
    assert d["delay_ms"]["median"] == pytest.approx(np.median(delays) * 1000)
    assert m.labels[5]["peak_tau_ext"] == 5.0 and m.labels[5]["kind"] == "push"


def test_several_events_in_one_window_count_once_and_overlapping_windows():
    labels = LabelTable([1.0, 1.5], [2.0, 3.0])
    m = evaluate_log(np.array([1.2, 1.3, 1.6, 2.05, 5.0]), labels, 0.0, 10.0, 0.1)
    assert m.detected == 2 and m.false_alarms == 1
    assert m.delays_s.tolist() == pytest.approx([0.2, 0.1])
    assert m.free_motion_s == pytest.approx(10.0 - 2.1)


def test_collision_free_and_totals():
    free_log = evaluate_log(np.array([3.0]), LabelTable([], []), 0.0, 1800.0)
    assert free_log.recall is None and free_log.false_alarms == 1
    assert free_log.false_alarms_per_hour == pytest.approx(2.0)
    hit = evaluate_log(np.array([5.01]), LabelTable([5.0], [5.2]), 0.0, 60.0)
    tot = total_metrics([free_log, hit])
    assert (tot.collisions, tot.detected, tot.false_alarms) == (1, 1, 1)
    assert tot.free_motion_s == pytest.approx(1800.0 + 60.0 - 0.3)
    assert tot.delay_ms()["median"] == pytest.approx(10.0)
    assert evaluate_log(np.array([]), LabelTable([1.0], [2.0]), 0.0, 3.0).delay_ms()["median"] is None


def test_union_clipped_to_log():
    assert window_union_length(np.array([-1.0, 0.5, 0.6]), np.array([0.2, 0.7, 2.0]), 0.0, 1.0) == pytest.approx(0.7)


def test_labels_outside_log_rejected():
    with pytest.raises(DetectError, match="falls outside the log"):
        LabelTable([5.0], [12.0], source="run.labels.csv").check_within(0.0, 10.0, "run.csv")


def test_label_rows_name_the_first_matching_event():
    events = [{"t": 1.2, "signal": "rate", "link": 3}, {"t": 1.3, "signal": "residual", "link": 1},
              {"t": 7.0, "signal": "rate", "link": 0}]
    m = evaluate_log(np.array([e["t"] for e in events]), LabelTable([1.0, 4.0], [2.0, 5.0]), 0.0, 10.0,
                     events=events)
    assert (m.labels[0]["signal"], m.labels[0]["link_estimate"]) == ("rate", 3)
    assert (m.labels[1]["signal"], m.labels[1]["link_estimate"]) == (None, None)


def test_label_extras_with_missing_cells_are_json_nulls():
    import json

    import pandas as pd

    from arcollide.detect.metrics import label_table
    from arcollide.logs import Labels

    labels = Labels(np.array([1.0, 2.0]), np.array([1.5, 2.5]),
                    pd.DataFrame({"link": pd.array([1, None], dtype="Int64"), "peak_force": [3.0, np.nan]}))
    table = label_table(labels)
    assert json.loads(json.dumps(table.extra)) == [{"link": 1, "peak_force": 3.0}, {"link": None, "peak_force": None}]


def test_first_matching_event_found_without_float_equality():
    """A label starting at 0.039 s caught at 0.1065 s: start + delay != t in floating point."""
    from arcollide.detect.metrics import LabelTable, evaluate_log

    events = [{"t": 0.1065, "signal": "rate", "link": 3}, {"t": 5.0, "signal": "residual", "link": 1}]
    table = LabelTable(start=np.array([0.039]), end=np.array([0.1165]))
    metrics = evaluate_log(np.array([e["t"] for e in events]), table, 0.0, 10.0, 0.1, events=events)
    assert metrics.detected == 1 and metrics.false_alarms == 1
    assert metrics.labels[0]["signal"] == "rate" and metrics.labels[0]["link_estimate"] == 3


def test_false_alarm_flags_follow_the_input_order():
    from arcollide.detect.metrics import match_events

    detected, _, false_alarm = match_events(np.array([5.0, 1.0]), np.array([0.9]), np.array([1.1]), 0.1)
    assert detected.tolist() == [True]
    assert false_alarm.tolist() == [True, False]



def test_gated_time_is_the_mean_gate_mask_over_joints_times_duration():
    empty = LabelTable(np.zeros(0), np.zeros(0))
    arm = np.zeros(1001, dtype=bool)
    arm[100:350] = True                                  # a quarter of a 10 s log
    m = evaluate_log([], empty, 0.0, 10.0, suppressed=arm)
    assert m.gated_s == pytest.approx(2.5, rel=1e-2) and m.gated_fraction == pytest.approx(0.25, rel=1e-2)
    per_joint = np.zeros((1001, 4), dtype=bool)
    per_joint[:, 0] = True                               # one joint of four, always
    m2 = evaluate_log([], empty, 0.0, 10.0, suppressed=per_joint)
    assert m2.gated_fraction == pytest.approx(0.25)
    tot = total_metrics([m, m2])
    assert tot.gated_fraction == pytest.approx((m.gated_s + 2.5) / 20.0)
    assert evaluate_log([], empty, 0.0, 10.0).gated_s == 0.0 and "gated_fraction" in m.as_dict()
