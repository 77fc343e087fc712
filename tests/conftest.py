"""Shared fixtures: the bundled robot models; the compiled kernels or their numpy formulations."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from arcollide.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DATA = ROOT / "data"


def require_compiled(module, what: str):
    """``module`` (a compiled kernel of arcollide._compiled), or skip where it was not built.

    ``ARCOLLIDE_REQUIRE_KERNEL`` (set by .ci/run) turns the skip into a failure, so a
    build that lost its extensions cannot pass by testing the numpy formulations only.
    """
    if module is None:
        if os.environ.get("ARCOLLIDE_REQUIRE_KERNEL"):
            pytest.fail(f"ARCOLLIDE_REQUIRE_KERNEL is set but {what} was not built")
        pytest.skip(f"{what} was not built (no C compiler at install)")
    return module


@pytest.fixture(params=["compiled", "numpy"])
def recurrences(request, monkeypatch):
    """Run a test with the compiled recurrences, then with the numpy scans they replace."""
    from arcollide import _compiled

    if request.param == "compiled":
        require_compiled(_compiled.recurrences(), "the compiled recurrence kernel")
    else:
        monkeypatch.setattr(_compiled, "recurrences", lambda: None)
    return request.param


@pytest.fixture(scope="session")
def ar10():
    """The default robot: AR10 from its DH table (configs/ar10.toml)."""
    return load_robot(CONFIGS / "ar10.toml")


@pytest.fixture(scope="session")
def ur5e():
    """The second bundled model, from URDF (configs/ur5e.urdf)."""
    return load_robot(CONFIGS / "ur5e.urdf")


@pytest.fixture(scope="session")
def true_ar10(ar10):
    """The simulator's default true AR10 (masses, inertias, payload and rotors perturbed; robot seed 0)."""
    from arcollide.sim import Perturbation, make_true_robot

    return make_true_robot(ar10, Perturbation(), robot_seed=0)


@pytest.fixture(scope="session")
def sensor_model_logs(ar10):
    """6 s of collision-free motion of the default true AR10, one log per sensor model (clean, realistic)."""
    from arcollide.sim import SimSettings, make_true_robot, sensor_model, simulate_collision_log

    robot = make_true_robot(ar10)
    return {name: simulate_collision_log(robot, duration=6.0, n_collisions=0, seed=11,
                                         settings=SimSettings(sensors=sensor_model(name))).log
            for name in ("clean", "realistic")}
