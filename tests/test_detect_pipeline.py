"""Standstill friction modes and the per-log terms cache."""

from __future__ import annotations

import numpy as np

from arcollide.detect.pipeline import LogTerms, velocity_resolution
from arcollide.friction import FrictionSet, JointFriction


def _terms(dq, dq_ref):
    n = dq.shape[0]
    z = np.zeros_like(dq)
    fs = FrictionSet({"j1": JointFriction("j1", "coulomb_viscous", {"Fc": 2.0, "sigma2": 10.0})})
    return LogTerms(t=np.arange(n) * 1e-3, q=z, dq=dq, tau_m=z, dq_ref=dq_ref, p=z, gravity=z, coriolis_t=z,
                    joint_names=("j1",), source=None, metadata={}, model=None, friction=fs)


def test_standstill_modes():
    dq = np.array([[-0.5], [-0.004], [0.0], [0.002], [0.004], [0.5]])
    ref = np.array([[-0.5], [0.3], [0.3], [0.0], [-0.3], [0.5]])
    terms = _terms(dq, ref)
    db = np.array([0.01])
    edge = 2.0 + 10.0 * 0.01  # model value at the deadband edge
    plain = terms.friction_torque("velocity")
    assert np.allclose(plain[:, 0], np.sign(dq[:, 0]) * 2.0 + 10.0 * dq[:, 0])
    line = terms.friction_torque("deadband", db)
    assert np.allclose(line[[0, 5], 0], plain[[0, 5], 0])  # outside the deadband: the model
    assert np.allclose(line[1:5, 0], dq[1:5, 0] * edge / 0.01)  # inside: the line through 0
    target = terms.friction_torque("target", db)
    # inside the deadband: breakaway towards the target when it moves, else the line
    assert np.allclose(target[1:5, 0], [edge, edge, 0.002 * edge / 0.01, -edge])
    assert terms.friction_torque("deadband", db) is line  # cached


def test_velocity_resolution_quantum_and_noise():
    rng = np.random.default_rng(0)
    quantized = np.round(np.cumsum(rng.standard_normal((5000, 1)) * 1e-3, axis=0) / 1e-3) * 1e-3
    assert np.isclose(velocity_resolution(quantized)[0], 1e-3, rtol=0.2)
    noisy = 0.1 + 2e-3 * rng.standard_normal((20000, 1))
    assert np.isclose(velocity_resolution(noisy)[0], 2e-3, rtol=0.1)
