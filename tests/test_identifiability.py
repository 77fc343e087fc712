"""What joint torques can and cannot tell apart: base-parameter groups against closed-form chains."""

from __future__ import annotations

import numpy as np
import pytest

from arcollide.robot import Inertial, Joint, RobotModel, load_robot
from arcollide.robot.dh import translation
from arcollide.identify.regressor import (
    COEFFICIENT_TOLERANCE,
    nominal_parameters,
    parameter_labels,
    regressors,
    structure,
)

from .conftest import CONFIGS

LINK_1 = 0.4
"""Length of the first link of the two-joint arms, m."""


def _rod(mass: float, length: float) -> Inertial:
    """A rod along x from its frame origin: COM half way, inertia of a thin rod (plus a small radius)."""
    i_perp = mass * length**2 / 12.0
    return Inertial(mass, [length / 2, 0.01, 0.0], np.diag([1e-3 * mass, i_perp, i_perp + 1e-3 * mass]))


def _planar_arm() -> RobotModel:
    """Two parallel vertical axes LINK_1 apart; gravity along the axes, so no gravity torque."""
    j1 = Joint("j1", np.eye(4), (0, 0, 1), _rod(3.0, LINK_1), "l1", rotor_inertia=1e-4, gear_ratio=100.0)
    j2 = Joint("j2", translation(LINK_1, 0, 0), (0, 0, 1), _rod(2.0, 0.3), "l2", rotor_inertia=5e-5,
               gear_ratio=80.0)
    return RobotModel("planar", (j1, j2))


def _pan_tilt() -> RobotModel:
    """A vertical first axis and, 0.2 m up it, a horizontal second axis (a shoulder like the AR10's)."""
    tilt = translation(0, 0, 0.2) @ np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])
    j1 = Joint("j1", np.eye(4), (0, 0, 1), _rod(3.0, 0.1), "l1", rotor_inertia=1e-4, gear_ratio=100.0)
    j2 = Joint("j2", tilt, (0, 0, 1), _rod(2.0, 0.5), "l2", rotor_inertia=5e-5, gear_ratio=80.0)
    return RobotModel("pan-tilt", (j1, j2))


def _as_dict(group, labels):
    return {labels[m]: c for m, c in zip(group.members, group.coefficients)}


def test_planar_arm_groups_match_the_closed_form():
    """M11 = J1 + Izz1 + Izz2 + l1^2 (m2 + m_p) + 2 l1 (mx2 cos q2 - my2 sin q2) + ...,
    M12 = Izz2 + ..., M22 = J2 + Izz2 + ...: the first rotor is seen only as J1 + Izz1 + l1^2 (m2 + m_p)
    (the payload sits at the second link's origin), the second on its own; five base parameters."""
    model = _planar_arm()
    labels = parameter_labels(model)
    st = structure(model)
    assert st.rank == 5
    rotor_1, rotor_2 = labels.index("j1.rotor"), labels.index("j2.rotor")
    first = _as_dict(st.group(rotor_1), labels)
    assert first.keys() == {"j1.rotor", "l1.Izz", "l2.m", "payload.m"}
    assert first["j1.rotor"] == 1.0
    assert first["l1.Izz"] == pytest.approx(1.0, abs=1e-9)
    assert first["l2.m"] == pytest.approx(LINK_1**2, abs=1e-9)
    assert first["payload.m"] == pytest.approx(LINK_1**2, abs=1e-9)
    assert st.group(rotor_2).alone
    assert st.group(labels.index("l1.m")) is None  # on the first axis: no torque ever sees it


def test_pan_tilt_second_rotor_is_seen_only_with_its_link_inertia_about_the_axis():
    """Axis 2 is perpendicular to axis 1, so link 2's Izz appears only in M22, next to the rotor."""
    model = _pan_tilt()
    labels = parameter_labels(model)
    st = structure(model)
    second = _as_dict(st.group(labels.index("j2.rotor")), labels)
    # the payload sits at link 2's origin: its Izz is link 2's Izz for the torques
    assert second.keys() == {"j2.rotor", "l2.Izz", "payload.Izz"}
    assert all(c == pytest.approx(1.0, abs=1e-9) for c in second.values())


@pytest.mark.parametrize("path", ["ar10.toml", "ur5e.urdf"])
def test_groups_are_exact_invariants_of_the_dynamics(path):
    """Moving a parameter set along any undetermined direction leaves every torque alone, and each
    reported group's value is unchanged by such a move (so it is what the data determine)."""
    model = load_robot(CONFIGS / path)
    labels = parameter_labels(model)
    st = structure(model, unloaded=False)
    rng = np.random.default_rng(3)
    q = rng.uniform(-np.pi, np.pi, (40, model.n))
    dq = rng.uniform(-2, 2, (40, model.n))
    y_p, y_b = regressors(model, q, dq)
    theta = nominal_parameters(model)
    move = st.null_basis @ rng.normal(size=st.null_basis.shape[1]) * st.scale  # physical units
    moved = theta + move
    np.testing.assert_allclose(y_p @ moved, y_p @ theta, atol=1e-7 * np.abs(y_p @ theta).max())
    np.testing.assert_allclose(y_b @ moved, y_b @ theta, atol=1e-7 * np.abs(y_b @ theta).max())
    rotors = [labels.index(f"{j.name}.rotor") for j in model.joints]
    for k in rotors + [labels.index("payload.m")]:
        group = st.group(k, preferred=rotors)
        vec = group.vector(theta.size)
        # zero up to the rounding of the model file's numbers (the UR5e's angles have ten digits)
        bound = COEFFICIENT_TOLERANCE * np.linalg.norm(vec * st.scale) * np.linalg.norm(move / st.scale)
        assert abs(vec @ move) <= bound
        assert group.coefficients[0] == 1.0
    # the shoulder lift (second joint) turns about a horizontal axis: its rotor trades one for one with
    # the inertia of its link about that axis
    lift = st.group(rotors[1], preferred=rotors)
    link = model.joints[1].link_name
    assert f"{link}.Izz" in [labels[m] for m in lift.members]
    assert not st.determined(np.eye(theta.size)[rotors[1]])
    assert st.determined(np.eye(theta.size)[rotors[2]])  # the elbow's is seen on its own


def test_standard_error_matches_the_spread_of_the_estimate_over_noise_draws():
    """Equations along a smooth motion whose errors neighbouring windows share (AR(1), 0.4 per window):
    the stated standard error of the first rotor's group matches the spread of its least-squares
    estimate over 400 noise draws (9 % smaller), where errors taken as independent make it 40 % too small."""
    from arcollide.identify.fit import base_covariance, combination_standard_error

    model = _planar_arm()
    labels = parameter_labels(model)
    st = structure(model)
    group = st.group(labels.index("j1.rotor")).vector(st.scale.size)
    # 300 windows of 0.25 s along a smooth motion, in 3 stretches; one equation per window and joint
    t = 0.25 * np.arange(301)
    q = np.column_stack((np.sin(0.7 * t), 1.3 * np.cos(0.45 * t)))
    dq = np.column_stack((0.7 * np.cos(0.7 * t), -1.3 * 0.45 * np.sin(0.45 * t)))
    y_p, y_b = regressors(model, q, dq)
    a = (y_p[1:] - y_p[:-1] - 0.25 * y_b[:-1]).reshape(-1, st.scale.size)
    window = np.repeat(np.arange(300) % 100, 2)
    segment = np.repeat(np.arange(300) // 100, 2)
    theta = nominal_parameters(model)
    rng = np.random.default_rng(11)
    rho = 0.4
    estimates, errors = [], []
    for _ in range(400):
        noise = np.zeros((300, 2))
        noise[0] = rng.normal(size=2)
        for k in range(1, 300):
            fresh = rng.normal(size=2)
            noise[k] = fresh if k % 100 == 0 else rho * noise[k - 1] + np.sqrt(1 - rho**2) * fresh
        b = a @ theta + noise.reshape(-1)
        z, *_ = np.linalg.lstsq(a @ st.row_basis, b, rcond=None)
        fit = st.row_basis @ z
        cov, _ = base_covariance(a, a @ fit - b, st, segment, window)
        estimates.append(group @ fit)
        errors.append(combination_standard_error(group, st, cov))
    spread = float(np.std(estimates))
    assert float(np.mean(errors)) == pytest.approx(spread, rel=0.15)
