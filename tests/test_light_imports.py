"""Light command paths do not import the heavy dependencies.

`arcollide --help`, loading a friction file or a DH robot model, and reading
an MCAP log for `info` must not import cvxpy (convex fits), yourdfpy and
trimesh (URDF parsing), matplotlib (figures) or pandas (tables): together
they take seconds to import, which every small CI job would pay. Each case
runs in a fresh interpreter, since this test process has imported them all.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from arcollide.friction import FrictionSet, JointFriction, write_friction
from arcollide.logs import JointLog, write_log

from .conftest import CONFIGS

HEAVY = ("cvxpy", "yourdfpy", "trimesh", "matplotlib", "pandas")


def imported_after(code: str) -> set[str]:
    """Top-level packages of HEAVY (and numpy, scipy) imported by running ``code`` in a new interpreter."""
    probe = (
        "import json, sys\n"
        f"{code}\n"
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))\n"
    )
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    loaded = set(json.loads(res.stdout.strip().splitlines()[-1]))
    return loaded & set(HEAVY + ("numpy", "scipy"))


def test_help_imports_no_numerical_package():
    # click's group help lists every command's short help, so it imports every command module
    code = (
        "import click\n"
        "from arcollide.cli import cli\n"
        "text = cli.get_help(click.Context(cli, info_name='arcollide'))\n"
        "assert 'fit-friction' in text and 'report' in text\n"
    )
    assert imported_after(code) == set()


@pytest.fixture
def friction_file(tmp_path):
    fs = FrictionSet({
        "joint_1": JointFriction("joint_1", "coulomb_viscous", {"Fc": 2.0, "sigma2": 1.0}),
        "joint_2": JointFriction("joint_2", "stribeck",
                                 {"Fc": 1.0, "Fs": 1.5, "vs": 0.05, "delta": 2.0, "sigma2": 0.5}),
    })
    return write_friction(tmp_path / "friction.toml", fs)


def test_loading_friction_and_dh_robot_imports_no_heavy_package(friction_file):
    code = (
        "from arcollide.friction import load_friction\n"
        "from arcollide.robot import load_robot\n"
        f"fs = load_friction({str(friction_file)!r})\n"
        "assert fs.joint_names == ('joint_1', 'joint_2')\n"
        f"model = load_robot({str(CONFIGS / 'ar10.toml')!r})\n"
        "assert model.n == 6\n"
    )
    assert imported_after(code) & set(HEAVY) == set()


def test_reading_an_mcap_log_for_info_imports_no_heavy_package(tmp_path):
    t = np.arange(200) / 1000.0
    rng = np.random.default_rng(0)
    log = JointLog(t=t, q=rng.standard_normal((200, 2)), dq=rng.standard_normal((200, 2)),
                   tau=rng.standard_normal((200, 2)), joint_names=("a", "b"))
    path = write_log(log, tmp_path / "run.mcap")
    code = (
        "from arcollide.logs import inspect_log\n"
        f"info = inspect_log({str(path)!r})\n"
        "assert info['samples'] == 200\n"
    )
    # nor scipy: its start-up (scipy.ndimage alone) costs more than decoding a 10-minute bag's state
    assert imported_after(code) & set(HEAVY + ("scipy",)) == set()


def test_detect_with_the_bundled_detector_imports_no_scipy(tmp_path):
    # its threshold rise and presliding friction take running maxima and minima (arcollide/_windows.py):
    # scipy.ndimage's import alone was 0.2 s of a 10-second log's 0.6 s detect
    from .conftest import DATA

    joints = [f"joint_{i}" for i in range(1, 7)]
    friction = write_friction(tmp_path / "friction.toml", FrictionSet(
        {j: JointFriction(j, "coulomb_viscous", {"Fc": 2.0, "sigma2": 1.0}) for j in joints}))
    code = (
        "from arcollide.detect import load_detector\n"
        "from arcollide.detect.run import run_one\n"
        "from arcollide.friction import load_friction\n"
        "from arcollide.robot import load_robot\n"
        f"config = load_detector({str(CONFIGS / 'ar10-detector.toml')!r})\n"
        "assert config.presliding is not None and config.threshold_rise\n"
        f"out = run_one({str(DATA / 'free_01.mcap')!r}, load_robot({str(CONFIGS / 'ar10.toml')!r}), "
        f"load_friction({str(friction)!r}), config)\n"
        "assert out.duration_s > 5\n"
    )
    assert imported_after(code) & set(HEAVY + ("scipy",)) == set()


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_reading_a_tabular_log_imports_no_pandas(tmp_path, suffix):
    # pyarrow's to_numpy imports pandas (0.3-0.5 s); the columns are read as views of Arrow's buffers
    t = np.arange(300) / 1000.0
    rng = np.random.default_rng(0)
    log = JointLog(t=t, q=rng.standard_normal((300, 2)), dq=rng.standard_normal((300, 2)),
                   tau=rng.standard_normal((300, 2)), joint_names=("a", "b"))
    path = write_log(log, tmp_path / f"run{suffix}")
    code = (
        "import numpy as np\n"
        "from arcollide.logs import read_log\n"
        f"log = read_log({str(path)!r})\n"
        "assert log.n_samples == 300\n"
    )
    assert imported_after(code) & set(HEAVY) == set()
