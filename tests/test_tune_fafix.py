"""The factor that clears training false alarms, against the event rules themselves."""

from __future__ import annotations

import numpy as np

from arcollide.detect import DetectorConfig
from arcollide.detect.metrics import LabelTable
from arcollide.detect.pipeline import Signals, detect_events
from arcollide.tune.scoring import quiet_alarm_factor

NAMES = ("joint_1", "joint_2", "joint_3")
THRESHOLD = 10.0


def _signals(rate: np.ndarray) -> Signals:
    t = np.arange(rate.shape[0]) * 1e-3
    thr = {"rate": np.full(len(NAMES), THRESHOLD)}
    return Signals(t, np.zeros_like(rate), rate, None, np.zeros(t.size, dtype=bool), thr, NAMES)


def _config(scale: float = 1.0, **changes) -> DetectorConfig:
    base = dict(kind="rate", thresholds={"rate": THRESHOLD * scale}, debounce=3, refractory_s=0.05, settle_s=0.1)
    base.update(changes)
    return DetectorConfig(**base)


def _false_alarms(signals, scale, labels, tolerance):
    sig = Signals(signals.t, signals.residual, signals.rate, None, signals.suppressed,
                  {"rate": signals.thresholds["rate"] * scale}, NAMES)
    times = [e["t"] for e in detect_events(sig, _config(scale))]
    return [t for t in times if not any(s <= t <= e + tolerance for s, e in zip(labels.start, labels.end))]


def test_a_run_passing_between_joints_sets_the_factor():
    rate = np.zeros((2000, len(NAMES)))
    # three samples over threshold, two on one joint and the third on another: one run of debounce 3
    rate[500:502, 0] = 5.0 * THRESHOLD
    rate[502, 1] = -3.0 * THRESHOLD
    # inside a label window (plus the tolerance): no false alarm, whatever its size
    rate[1200:1210, 2] = 50.0 * THRESHOLD
    # during start-up: no alarm at all
    rate[20:40, 0] = 80.0 * THRESHOLD
    # two samples only: never a run
    rate[1600:1602, 2] = 9.0 * THRESHOLD
    labels = LabelTable(np.array([1.15]), np.array([1.19]))
    signals = _signals(rate)
    factor = quiet_alarm_factor(signals, _config(), labels, tolerance=0.1)
    assert factor == 3.0
    # the event rules agree: an alarm just below the factor, none just above
    assert _false_alarms(signals, 0.999 * factor, labels, 0.1) == [0.502]
    assert _false_alarms(signals, 1.001 * factor, labels, 0.1) == []


def test_below_every_threshold_the_factor_is_below_one():
    signals = _signals(np.full((500, len(NAMES)), 0.5 * THRESHOLD))
    assert quiet_alarm_factor(signals, _config(), LabelTable(np.zeros(0), np.zeros(0)), 0.1) == 0.5
    signals = _signals(np.zeros((500, len(NAMES))))
    assert quiet_alarm_factor(signals, _config(), LabelTable(np.zeros(0), np.zeros(0)), 0.1) == 0.0
