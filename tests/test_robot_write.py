"""Writing identified models back: the file loads to the same dynamics, in its own format."""

from __future__ import annotations

import numpy as np
import pytest

from arcollide.errors import RobotError
from arcollide.robot import Inertial, load_robot
from arcollide.robot import dynamics as dyn
from arcollide.robot.write import write_model


def _changed(model, seed):
    rng = np.random.default_rng(seed)
    links = [
        Inertial(j.link.mass * rng.uniform(0.85, 1.15), j.link.com + rng.uniform(-0.01, 0.01, 3),
                 j.link.inertia * rng.uniform(0.9, 1.1))
        for j in model.joints
    ]
    rotor = model.rotor_inertia * rng.uniform(0.8, 1.2, model.n) + 1e-6
    payload = Inertial(1.3, [0.0, 0.01, 0.04], np.diag([2e-3, 2e-3, 1e-3]))
    return links, rotor, payload


@pytest.mark.parametrize("which, suffix", [("ar10", ".toml"), ("ur5e", ".urdf")])
def test_written_model_reloads_to_the_same_dynamics(request, tmp_path, which, suffix):
    nominal = request.getfixturevalue(which)
    links, rotor, payload = _changed(nominal, 3)
    out = write_model(nominal, links, rotor, payload, tmp_path / f"fitted{suffix}", {"tool": "test"})
    reloaded = load_robot(out)
    expected = nominal.with_links(links).with_rotor_inertia(rotor).with_payload(payload)
    rng = np.random.default_rng(0)
    q = rng.uniform(-3, 3, (10, nominal.n))

    np.testing.assert_allclose(dyn.mass_matrix(reloaded, q), dyn.mass_matrix(expected, q), rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(dyn.gravity_torque(reloaded, q), dyn.gravity_torque(expected, q), rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(reloaded.rotor_inertia, rotor, rtol=1e-9)
    assert reloaded.joint_names == nominal.joint_names


def test_format_must_match(ar10, tmp_path):
    links, rotor, payload = _changed(ar10, 1)
    with pytest.raises(RobotError, match="must be .toml"):
        write_model(ar10, links, rotor, payload, tmp_path / "x.urdf", {})
    assert not (tmp_path / "x.urdf").exists()
