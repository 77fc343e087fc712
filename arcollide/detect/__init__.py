"""Collision detection: momentum observer, rate residual, gates, detectors, metrics.

Layers (pure array functions first, so tuning can rerun the cheap parts):

- :mod:`~arcollide.detect.filters`: exact first-order filters on
  non-uniform time; :func:`momentum_observer`, :func:`rate_residual`,
  :func:`observer_and_rate`, :func:`first_order_lowpass`.
- :mod:`~arcollide.detect.gates`: ``none``, ``velocity_error``, ``target``.
- :mod:`~arcollide.detect.events`: debounce, refractory merge, isolation,
  the one event format.
- :mod:`~arcollide.detect.saturation`: drive saturation, which suppresses
  every criterion and is reported as its own event.
- :mod:`~arcollide.detect.config`: :class:`DetectorConfig`, the detector
  TOML (:func:`load_detector`, :func:`write_detector`).
- :mod:`~arcollide.detect.pipeline`: :func:`prepare_log` (model terms once per
  log) -> :func:`compute_signals` -> :func:`detect_events`;
  :func:`detect_log` does all three.
- :mod:`~arcollide.detect.metrics`: :func:`evaluate_log`, :func:`total_metrics`.
- :mod:`~arcollide.detect.run`: many logs from files (what the CLI calls).

Reusing model terms (tuning)
----------------------------
::

    terms = prepare_log(log, model, friction)          # once per log (pickles)
    tau_f = terms.friction_torque("deadband", db)       # cached per FrictionSetting
    u = observer_input(terms.tau_m, tau_f, terms.coriolis_t, terms.gravity)
    r, rate = observer_and_rate(terms.t, terms.p, u, gains, T)   # per (K, T, mode)
    # per candidate: gate mask, thresholds, events, metrics (cheap)
    sig = compute_signals(terms, config)               # or build Signals by hand
    spans, _ = event_spans(sig, config)
    metrics = evaluate_log(terms.t[spans.fire], label_table(labels), t0, t1, tol)

Every filter is a pure array function with its settings as arguments.
"""

from arcollide.detect.config import (
    CRITERIA,
    DETECTOR_KINDS,
    STANDSTILL_MODES,
    DetectorConfig,
    GateSettings,
    SaturationSettings,
    detector_from_dict,
    detector_to_dict,
    load_detector,
    write_detector,
)
from arcollide.detect.events import (
    Criterion,
    EventSpans,
    ThresholdSeries,
    alarm_mask,
    exceedance,
    find_events,
)
from arcollide.detect.filters import (
    first_order_lowpass,
    momentum_observer,
    observer_and_rate,
    observer_input,
    rate_residual,
    raw_disturbance,
)
from arcollide.detect.gates import GATE_KINDS, target_gate, velocity_error_gate
from arcollide.detect.metrics import (
    LabelTable,
    LogMetrics,
    evaluate_log,
    label_table,
    match_events,
    total_metrics,
)
from arcollide.detect.pipeline import (
    DetectionResult,
    LogTerms,
    Signals,
    compute_signals,
    detect_events,
    detect_log,
    event_spans,
    observer_input_for,
    prepare_log,
    threshold_series,
)
from arcollide.detect.saturation import collision_events, saturation_events

__all__ = [
    "CRITERIA", "DETECTOR_KINDS", "GATE_KINDS", "STANDSTILL_MODES",
    "Criterion", "ThresholdSeries", "alarm_mask", "exceedance", "DetectionResult", "DetectorConfig", "EventSpans", "GateSettings", "LabelTable",
    "LogMetrics", "LogTerms", "SaturationSettings", "Signals", "collision_events", "saturation_events",
    "compute_signals", "detect_events", "detect_log", "detector_from_dict", "detector_to_dict",
    "evaluate_log", "event_spans", "label_table", "find_events", "first_order_lowpass", "load_detector",
    "match_events", "momentum_observer", "observer_and_rate", "observer_input", "observer_input_for",
    "prepare_log",
    "rate_residual", "raw_disturbance", "target_gate", "threshold_series", "total_metrics",
    "velocity_error_gate", "write_detector",
]
