"""fit-friction against the simulator's sweeps and LuGre truth files (bundled data/).

The bundled sweeps (``data/sweep_joint_<k>.mcap`` with ``.truth.toml``) are
simulated with dynamic LuGre friction, sensor noise and quantization, a PD
controller and a perturbed robot (payload). The fitted steady-state curve of
every joint must be within 3 % RMS of the true one over the swept speeds.
Skipped where the bundled data are not present (a source checkout without
``data/``); ``tests/benchmarks/bench_friction.py DIR`` runs the same check on
any directory of simulated sweeps.
"""

from pathlib import Path

import pytest

from arcollide.friction import fit_friction, robot_gravity
from arcollide.friction.synthetic import relative_rms_error

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"
SWEEPS = sorted(DATA.glob("sweep_joint_*.mcap")) if DATA.is_dir() else []

pytestmark = pytest.mark.skipif(not SWEEPS, reason="bundled sweeps (data/sweep_joint_*.mcap) not present")


@pytest.fixture(scope="module")
def bundled():
    from arcollide.logs import read_log
    from arcollide.robot import load_robot
    from arcollide.sim.output import read_truth

    robot = load_robot(ROOT / "configs" / "ar10.toml")
    logs = [read_log(p, robot=robot) for p in SWEEPS]
    truths = {}
    for p in SWEEPS:
        truth = read_truth(p.with_name(p.stem + ".truth.toml"))
        joint = truth["sweep"]["joint"]
        tr = truth["friction"][joint]
        truths[joint] = {"Fc": tr["fc"], "Fs": tr["fs"], "vs": tr["vs"],
                         "delta": tr["delta"], "sigma2": tr["sigma2"]}
    return robot, logs, truths


def test_bundled_sweeps_meet_accuracy_bar(bundled):
    robot, logs, truths = bundled
    result = fit_friction(logs, gravity=robot_gravity(robot))
    assert set(result.joints) == set(truths)
    for joint, truth in truths.items():
        a = result.joints[joint]
        lo, hi = float(a.speeds.min()), float(a.speeds.max())
        assert len(a.levels) >= 8
        err = relative_rms_error(a.chosen, a.fit.params, "stribeck", truth, lo, hi)
        assert err < 0.03, (joint, a.chosen, err)
        # The paper's model alone, reported for comparison, also holds on these joints.
        err_paper = relative_rms_error("paper", a.fits["paper"].params, "stribeck", truth, lo, hi)
        assert err_paper < 0.04, (joint, err_paper)
