"""Model loading: DH conventions against a direct DH product, URDF details, bad files."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from arcollide.errors import RobotError
from arcollide.robot import load_robot
from arcollide.robot import dynamics as dyn


def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _t(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


AR10_ROWS = [  # Table 1 of the paper with the config's lengths: a, alpha, d, offset
    (0.0, math.pi / 2, 0.1807, math.pi / 2),
    (0.6127, 0.0, 0.0, -math.pi / 2),
    (0.57155, math.pi, 0.0, 0.0),
    (0.0, -math.pi / 2, 0.17415, -math.pi / 2),
    (0.0, math.pi / 2, 0.11985, 0.0),
    (0.0, 0.0, 0.11655, 0.0),
]


def test_ar10_follows_table_1(ar10):
    rng = np.random.default_rng(1)
    for q in rng.uniform(-np.pi, np.pi, (5, 6)):
        frames = [np.eye(4)]
        for (a, alpha, d, off), qi in zip(AR10_ROWS, q):
            frames.append(frames[-1] @ _rz(qi + off) @ _t(0, 0, d) @ _t(a, 0, 0) @ _rx(alpha))
        np.testing.assert_allclose(dyn.flange_pose(ar10, q), frames[-1], atol=1e-12)
        # Link i's COM, given in DH frame i in the file, lands where DH frame i puts it.
        for i, joint in enumerate(ar10.joints):
            com_dh = np.array(_ar10_com(i))
            expected = frames[i + 1][:3, :3] @ com_dh + frames[i + 1][:3, 3]
            np.testing.assert_allclose(dyn.point_position(ar10, q, i, joint.link.com), expected, atol=1e-12)


def _ar10_com(i):
    import tomllib

    from .conftest import CONFIGS

    return tomllib.loads((CONFIGS / "ar10.toml").read_text())["joints"][i]["com"]


MODIFIED = """
name = "planar-modified"
convention = "modified"
[[joints]]
name = "a"
a = 0.0
alpha = 0.0
d = 0.3
offset = 0.0
mass = 2.0
com = [0.1, 0.0, 0.0]
inertia = [0.01, 0.02, 0.02, 0.0, 0.0, 0.0]
[[joints]]
name = "b"
a = 0.4
alpha = "-pi/2"
d = 0.05
offset = "pi/4"
mass = 1.5
com = [0.0, 0.1, 0.02]
inertia = [0.01, 0.01, 0.005, 0.001, 0.0, 0.0]
[[joints]]
name = "c"
a = 0.35
alpha = "pi/2"
d = 0.0
offset = 0.0
mass = 1.0
com = [0.05, 0.0, 0.0]
inertia = [0.002, 0.004, 0.004, 0.0, 0.0, 0.0]
rotor_inertia = 1e-5
gear_ratio = 100.0
[tool]
xyz = [0.1, 0.0, 0.0]
"""


def test_modified_convention_matches_craig(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(MODIFIED)
    model = load_robot(path)
    rows = [(0.0, 0.0, 0.3, 0.0), (0.4, -math.pi / 2, 0.05, math.pi / 4), (0.35, math.pi / 2, 0.0, 0.0)]
    q = np.array([0.3, -1.1, 0.7])
    frame = np.eye(4)
    for (a, alpha, d, off), qi in zip(rows, q):
        frame = frame @ _rx(alpha) @ _t(a, 0, 0) @ _rz(qi + off) @ _t(0, 0, d)
    np.testing.assert_allclose(dyn.flange_pose(model, q), frame @ _t(0.1, 0, 0), atol=1e-12)
    assert model.reflected_inertia[2] == pytest.approx(1e-5 * 100.0**2)


def test_urdf_merges_fixed_links_and_reads_drives(ur5e):
    assert ur5e.joint_names[0] == "shoulder_pan_joint"
    assert ur5e.gear_ratio.tolist() == [101.0] * 6
    np.testing.assert_allclose(ur5e.tool[:3, 3], [0, 0, 0.0996])
    assert ur5e.masses.sum() == pytest.approx(3.761 + 8.058 + 2.846 + 1.37 + 1.3 + 0.365)


def test_payload_adds_mass_at_the_flange(ar10):
    from arcollide.robot import Inertial

    loaded = ar10.with_payload(Inertial(10.0, [0, 0, 0.05], np.eye(3) * 0.01))
    assert loaded.masses[-1] == pytest.approx(ar10.masses[-1] + 10.0)
    q = np.array([[0.0, 1.2, 1.0, 0.3, 0.2, 0.0]])
    extra = dyn.gravity_torque(loaded, q) - dyn.gravity_torque(ar10, q)
    assert abs(extra[0, 1]) > 50.0  # 10 kg about a metre out on the shoulder


@pytest.mark.parametrize(
    "text, message",
    [
        ("not toml = = =", "Could not read robot model"),
        ('convention = "weird"\n[[joints]]\nname="a"', "convention must be"),
        ("name = 'x'", "no [[joints]] table"),
        ('[[joints]]\nname = "a"\na = 0.0\nd = 0.1\nmass = 1.0\ncom = [0, 0]\ninertia = [1,1,1,0,0,0]',
         "'com' must be 3 finite numbers"),
        ('[[joints]]\nname = "a"\na = 0.0\nd = 0.1\nalpha = "half"\nmass = 1.0\ncom = [0, 0, 0]\ninertia = [1,1,1,0,0,0]',
         "cannot read angle"),
        ('[[joints]]\nname = "a"\na = 0.0\nd = 0.1\ncom = [0, 0, 0]\ninertia = [1,1,1,0,0,0]', "missing key 'mass'"),
    ],
)
def test_bad_dh_files_name_the_file(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(RobotError) as err:
        load_robot(path)
    assert message in str(err.value) and str(path) in str(err.value)


def test_bad_urdf_and_missing_file(tmp_path):
    with pytest.raises(RobotError, match="No such robot model file"):
        load_robot(tmp_path / "nope.urdf")
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(RobotError, match="Could not read URDF"):
        load_robot(broken)
    other = tmp_path / "model.json"
    other.write_text("{}")
    with pytest.raises(RobotError, match="unknown robot model format"):
        load_robot(other)


def test_a_branching_urdf_needs_its_tip_and_the_cli_takes_it(tmp_path, capsys):
    """An arm with a two-finger gripper (revolute knuckles): the chain branches at the hand; --tip names the flange."""
    import re as _re

    from arcollide.cli import main
    from arcollide.errors import RobotError
    from arcollide.robot import RobotFile

    configs = Path(__file__).resolve().parents[1] / "configs"
    text = (configs / "ur5e.urdf").read_text()
    last = _re.findall(r'<link name="([^"]+)"', text)[-1]  # the flange
    fingers = "".join(
        f'<link name="finger_{s}"><inertial><mass value="0.1"/><origin xyz="0 0 0.02"/>'
        f'<inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial></link>'
        f'<joint name="finger_{s}_joint" type="revolute"><parent link="{last}"/><child link="finger_{s}"/>'
        f'<axis xyz="{1 if s == "a" else -1} 0 0"/><limit lower="0" upper="0.8" effort="5" velocity="1"/></joint>'
        for s in ("a", "b"))
    urdf = tmp_path / "arm_with_gripper.urdf"
    urdf.write_text(text.replace("</robot>", fingers + "</robot>"))
    with pytest.raises(RobotError, match="branches at link .*pass --tip LINK"):
        load_robot(urdf)
    plain = load_robot(configs / "ur5e.urdf")
    model = load_robot(RobotFile(urdf, tip=last))
    assert model.joint_names == plain.joint_names
    np.testing.assert_allclose(model.tau_max, plain.tau_max)
    # the CLI: --tip travels with --robot to every load (here: info's joint mapping)
    log = tmp_path / "log.csv"
    n = len(plain.joint_names)
    cols = ["t"] + [f"{k}_{j}" for j in plain.joint_names for k in ("q", "dq", "tau")]
    rows = [",".join(["0.0"] + ["0.0"] * 3 * n), ",".join(["0.001"] + ["0.0"] * 3 * n)]
    log.write_text(",".join(cols) + "\n" + "\n".join(rows) + "\n")
    with pytest.raises(SystemExit) as exc:
        main(["info", str(log), "--robot", str(urdf), "--json"])
    assert exc.value.code == 2 and "pass --tip LINK" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["info", str(log), "--robot", str(urdf), "--tip", last, "--json"])
    out = capsys.readouterr()
    assert exc.value.code == 0, out.err
    assert '"in_file_order": true' in out.out
