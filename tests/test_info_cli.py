"""``arcollide info`` and the bad-input contract: exit 2, one stderr line naming the file."""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap_ros2.writer import Writer

import arcollide.cli
from arcollide.logs import JointLog, write_log
from arcollide.logs import msgdefs

AR10 = Path(__file__).resolve().parents[1] / "configs" / "ar10.toml"
AR10_NAMES = [f"joint_{i}" for i in range(1, 7)]


def run(args, capsys):
    """Run the console entry point; return (exit code, stdout, stderr)."""
    with pytest.raises(SystemExit) as exc:
        arcollide.cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def assert_user_error(args, capsys, path, *fragments):
    code, out, err = run(args, capsys)
    assert code == 2, (code, out, err)
    lines = err.strip("\n").splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert str(path) in lines[0], lines[0]
    for frag in fragments:
        assert frag in lines[0], lines[0]
    return lines[0]


def make_log(n=300, names=AR10_NAMES, target=True, t=None):
    rng = np.random.default_rng(5)
    k = len(names)
    t = np.arange(n) / 1000.0 if t is None else t
    n = t.size
    kw = {"dq_ref": rng.standard_normal((n, k)), "q_ref": rng.standard_normal((n, k))} if target else {}
    return JointLog(t=t, q=rng.standard_normal((n, k)), dq=rng.standard_normal((n, k)),
                    tau=rng.standard_normal((n, k)), joint_names=names, **kw)


@pytest.fixture
def good_bag(tmp_path):
    return write_log(make_log(), tmp_path / "good.mcap")


def write_raw(path, messages, schema_name=msgdefs.JOINT_STATE, schema_text=None, topic="/joint_states"):
    with open(path, "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef(schema_name, schema_text or msgdefs.full_text(schema_name))
        for log_time, msg in messages:
            w.write_message(topic, schema, msg, log_time=log_time)
        w.finish()
    return path


def js(ns, pos, names=("a", "b")):
    return {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": ""},
            "name": list(names), "position": list(pos), "velocity": [0.0] * len(pos),
            "effort": [0.0] * len(pos)}


# -- bad input ------------------------------------------------------------------

def test_missing_file(tmp_path, capsys):
    p = tmp_path / "nope.mcap"
    assert_user_error(["info", p], capsys, p, "No such file")


def test_not_an_mcap(tmp_path, capsys):
    p = tmp_path / "text.mcap"
    p.write_text("this is not a bag\n" * 10)
    assert_user_error(["info", p], capsys, p, "not an MCAP file")


def test_truncated_mcap(good_bag, tmp_path, capsys):
    data = good_bag.read_bytes()
    p = tmp_path / "cut.mcap"
    p.write_bytes(data[: len(data) // 2])
    assert_user_error(["info", p], capsys, p, "truncated")


def test_topic_absent_lists_topics(good_bag, capsys):
    line = assert_user_error(["info", good_bag, "--state-topic", "/robot/joints"], capsys, good_bag,
                             "/robot/joints", "not in the file")
    assert "/joint_states" in line and "/joint_commands" in line
    assert_user_error(["info", good_bag, "--target-topic", "/cmd"], capsys, good_bag, "/cmd")


def test_wrong_message_type(tmp_path, capsys):
    p = write_raw(tmp_path / "string.mcap", [(1, {"data": "hi"})], "std_msgs/msg/String", "string data\n")
    assert_user_error(["info", p], capsys, p, "std_msgs/msg/String", "expected sensor_msgs/msg/JointState")


def test_joint_names_do_not_match_model(tmp_path, capsys):
    names = ["shoulder", "elbow", "joint_3", "joint_4", "joint_5", "joint_6"]
    p = write_log(make_log(names=names), tmp_path / "other.mcap")
    line = assert_user_error(["info", p, "--robot", AR10], capsys, p, "do not match the robot model")
    assert "['joint_1', 'joint_2']" in line and "['shoulder', 'elbow']" in line
    c = write_log(make_log(names=names), tmp_path / "other.csv")
    assert_user_error(["info", c, "--robot", AR10], capsys, c, "missing ['joint_1', 'joint_2']")


def test_nan_and_inf_values(tmp_path, capsys):
    p = write_raw(tmp_path / "nan.mcap", [(i + 1, js(10**9 + i * 10**6, [0.0, np.nan if i == 7 else 1.0]))
                                          for i in range(20)])
    assert_user_error(["info", p], capsys, p, "position of joint b is nan")
    log = make_log(target=False)
    c = write_log(log, tmp_path / "inf.csv")
    text = c.read_text().splitlines()
    fields = text[5].split(",")
    fields[3] = "inf"
    text[5] = ",".join(fields)
    c.write_text("\n".join(text) + "\n")
    assert_user_error(["info", c], capsys, c, "is inf")


def test_time_going_backwards(tmp_path, capsys):
    stamps = [1.0, 1.001, 1.002, 1.0015, 1.003]
    p = write_raw(tmp_path / "back.mcap",
                  [(i + 1, js(int(s * 1e9), [0.0, 0.0])) for i, s in enumerate(stamps)])
    assert_user_error(["info", p], capsys, p, "time goes backwards at message 4", "after message 3",
                      "1.001500000 s", "1.002000000 s")


def test_empty_logs(tmp_path, capsys):
    p = write_raw(tmp_path / "none.mcap", [])
    assert_user_error(["info", p], capsys, p, "recording is empty")
    c = tmp_path / "empty.csv"
    c.write_text("t,q_a,dq_a,tau_a\n")
    assert_user_error(["info", c], capsys, c, "empty")
    # A state channel registered but never published on.
    from mcap.writer import Writer as McapWriter

    p = tmp_path / "silent.mcap"
    with open(p, "wb") as fh:
        w = McapWriter(fh)
        w.start(profile="ros2")
        schema = w.register_schema(msgdefs.JOINT_STATE, "ros2msg", msgdefs.full_text(msgdefs.JOINT_STATE).encode())
        w.register_channel("/joint_states", "cdr", schema)
        w.finish()
    assert_user_error(["info", p], capsys, p, "/joint_states has no messages")
    # One sample is not empty: reported, with no rate.
    q = write_log(make_log(n=1), tmp_path / "one.mcap")
    code, out, _ = run(["info", q], capsys)
    assert code == 0 and re.search(r"Samples: +1 ", out)


def test_console_script_subprocess(good_bag, tmp_path):
    exe = shutil.which("arcollide") or str(Path(sys.executable).parent / "arcollide")
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(good_bag.read_bytes()[:1000])
    res = subprocess.run([exe, "info", str(bad)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert len(res.stderr.strip().splitlines()) == 1 and str(bad) in res.stderr
    res = subprocess.run([exe, "info", str(good_bag), "--json"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["logs"][0]["samples"] == 300


# -- good input -----------------------------------------------------------------

def test_info_table_and_json(tmp_path, capsys):
    t = np.delete(np.arange(1000) / 1000.0, np.arange(500, 510))  # 10 samples dropped
    log = make_log(names=sorted(AR10_NAMES, reverse=True), t=t)
    bag = write_log(log, tmp_path / "gap.mcap")
    csv = write_log(log, tmp_path / "gap.csv")
    code, out, err = run(["info", bag, csv], capsys)
    assert code == 0, err
    assert "/joint_states" in out and "<- state" in out and "<- target" in out
    assert "Gaps:        1" in out and "~10 samples missing" in out
    assert "velocity and position from /joint_commands" in out

    code, out, err = run(["info", tmp_path, "--json", "--robot", AR10], capsys)
    assert code == 0, err
    logs = json.loads(out)["logs"]
    assert [Path(x["path"]).name for x in logs] == ["gap.csv", "gap.mcap"]
    for info in logs:
        assert info["gaps"] == 1 and info["missing_samples"] == 10
        assert info["samples"] == 990
        assert info["sample_rate_hz"] == pytest.approx(1000.0)
        assert info["duration_s"] == pytest.approx(0.999)
        assert info["target"]["velocity"] and info["target"]["position"]
        assert info["joint_names"] == sorted(AR10_NAMES, reverse=True)
        assert info["in_file_order"] is False
        by_name = {m["file_joint"]: m["model_index"] for m in info["mapping"]}
        assert by_name == {n: i for i, n in enumerate(AR10_NAMES)}
        assert info["velocity_source"] == "recorded"
    mcap_info = logs[1]
    assert {t["topic"]: t["messages"] for t in mcap_info["topics"]} == {"/joint_states": 990,
                                                                      "/joint_commands": 990}


def test_info_reports_the_encoder_step(tmp_path, capsys):
    """Quantized positions: info names the count per joint; random (unquantized) ones: none."""
    log = make_log(n=2000)
    count = 2.0 * np.pi / (2**17 * 100)
    creep = np.cumsum(np.random.default_rng(2).standard_normal(log.q.shape) * 0.7 * count, axis=0)
    q = np.round(creep / count) * count
    q[:, 5] = log.q[:, 5]                                # one joint left unquantized
    path = write_log(dataclasses.replace(log, q=q), tmp_path / "enc.mcap")
    code, out, err = run(["info", path, "--json"], capsys)
    assert code == 0, err
    steps = json.loads(out)["logs"][0]["position_step_rad"]
    assert list(steps) == list(AR10_NAMES)
    assert all(steps[n] == pytest.approx(count, rel=1e-6) for n in AR10_NAMES[:5])
    assert steps[AR10_NAMES[5]] == 0.0
    code, out, err = run(["info", path], capsys)
    assert code == 0, err
    assert f"{AR10_NAMES[0]} 0.479 urad" in out and f"{AR10_NAMES[5]} -" in out and "Encoder:" in out
