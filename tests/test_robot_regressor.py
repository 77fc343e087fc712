"""The regressor form reproduces the dynamics it linearizes."""

from __future__ import annotations

import numpy as np

from arcollide.robot import Inertial
from arcollide.robot import dynamics as dyn
from arcollide.identify.regressor import nominal_parameters, regressors
from arcollide.robot.parameters import body_parameters, inertial_from_parameters, pseudo_inertia


def test_regressors_match_dynamics_with_payload(ar10, ur5e):
    payload = Inertial(1.7, [0.02, -0.01, 0.06], np.diag([0.004, 0.005, 0.003]))
    rng = np.random.default_rng(4)
    for model in (ar10, ur5e):
        q = rng.uniform(-np.pi, np.pi, (30, model.n))
        dq = rng.uniform(-2, 2, (30, model.n))
        y_p, y_b = regressors(model, q, dq)
        theta = nominal_parameters(model, payload)
        loaded = model.with_payload(payload)
        terms = dyn.observer_terms(loaded, q, dq)
        np.testing.assert_allclose(y_p @ theta, terms.p, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(y_b @ theta, terms.coriolis_t - terms.g, rtol=1e-10, atol=1e-9)


def test_parameter_round_trip_and_pseudo_inertia():
    body = Inertial(2.5, [0.1, -0.2, 0.05], [[0.02, 0.001, 0.0], [0.001, 0.03, 0.002], [0.0, 0.002, 0.025]])
    back = inertial_from_parameters(body_parameters(body))
    np.testing.assert_allclose(back.com, body.com)
    np.testing.assert_allclose(back.inertia, body.inertia, atol=1e-14)
    assert np.linalg.eigvalsh(pseudo_inertia(body_parameters(body))).min() > 0
    bad = body_parameters(body)
    bad[4] = -1.0  # Ixx < 0 about the origin cannot come from any mass distribution
    assert np.linalg.eigvalsh(pseudo_inertia(bad)).min() < 0
