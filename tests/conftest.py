"""Shared fixtures: the bundled robot models."""

from __future__ import annotations

from pathlib import Path

import pytest

from arcollide.robot import load_robot

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DATA = ROOT / "data"


@pytest.fixture(scope="session")
def ar10():
    """The default robot: AR10 from its DH table (configs/ar10.toml)."""
    return load_robot(CONFIGS / "ar10.toml")


@pytest.fixture(scope="session")
def ur5e():
    """The second bundled model, from URDF (configs/ur5e.urdf)."""
    return load_robot(CONFIGS / "ur5e.urdf")
