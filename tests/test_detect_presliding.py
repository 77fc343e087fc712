"""Presliding distance estimate: recovers the distance of a plant with displacement-driven friction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arcollide.detect.pipeline import LogTerms
from arcollide.detect.presliding import estimate_presliding
from arcollide.errors import DetectError
from arcollide.friction import FrictionSet, JointFriction

PARAMS = {"Fc": 5.0, "Fs": 7.0, "vs": 0.05, "delta": 2.0, "sigma2": 2.0}


def _plant(distance: float, seed: int = 0) -> LogTerms:
    """One joint, inertia 0.5 kg m^2, back and forth; friction from a per-sample Dahl loop."""
    rng = np.random.default_rng(seed)
    t = np.arange(40_000) * 1e-3
    w = 2 * np.pi * 0.4  # reversals every 1.25 s, exact derivatives
    q, dq, ddq = 0.2 * np.sin(w * t), 0.2 * w * np.cos(w * t), -0.2 * w**2 * np.sin(w * t)
    s = np.zeros_like(q)
    for i in range(1, t.size):
        dx = q[i] - q[i - 1]
        sgn = math.copysign(1.0, dx) if dx != 0 else 0.0
        s[i] = sgn + (s[i - 1] - sgn) * math.exp(-abs(dx) / distance) if dx != 0 else s[i - 1]
    speed = np.abs(dq)
    level = PARAMS["Fc"] + (PARAMS["Fs"] - PARAMS["Fc"]) * np.exp(-((speed / PARAMS["vs"]) ** PARAMS["delta"]))
    tau_f = s * level + PARAMS["sigma2"] * dq
    inertia = 0.5
    tau_m = inertia * ddq + tau_f + 0.005 * rng.standard_normal(t.size)
    col = lambda x: x[:, None]  # noqa: E731
    return LogTerms(
        t=t, q=col(q), dq=col(dq), tau_m=col(tau_m), dq_ref=None, p=col(inertia * dq),
        gravity=np.zeros((t.size, 1)), coriolis_t=np.zeros((t.size, 1)), joint_names=("j",), source=None,
        metadata={}, model=None, friction=FrictionSet({"j": JointFriction("j", "stribeck", PARAMS)}),
    )


@pytest.mark.parametrize("distance", [1e-4, 5e-4])
def test_recovers_the_plant_distance(distance):
    terms = _plant(distance)
    est = estimate_presliding([(terms, terms.t > 0.5)])
    assert est.distance[0] == pytest.approx(distance, rel=0.1)
    # the criterion at the estimate is well below the grid's ends (noise sets its floor)
    assert est.best_rms_rate[0] < 0.5 * est.rms_rate[[0, -1], 0].min()
    assert est.as_table() == {"j": est.distance[0]}


def test_no_quiet_sample_is_an_error():
    terms = _plant(3e-4)
    with pytest.raises(DetectError, match="no collision-free sample"):
        estimate_presliding([(terms, np.zeros(terms.n_samples, dtype=bool))])
