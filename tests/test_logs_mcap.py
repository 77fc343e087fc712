"""MCAP reading and writing: the vectorized decoder against mcap_ros2, time
handling, joint matching, target alignment, determinism."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer

from arcollide.errors import LogError
from arcollide.logs import JointLog, read_log, write_log
from arcollide.logs import msgdefs
from arcollide.logs.mcap import decode_topic

NAMES = ["joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6"]


def make_log(n_samples=400, names=NAMES, rate=1000.0, target=True, seed=0, t0=0.0):
    rng = np.random.default_rng(seed)
    n = len(names)
    t = t0 + np.arange(n_samples) / rate
    q = rng.standard_normal((n_samples, n))
    dq = rng.standard_normal((n_samples, n))
    tau = rng.standard_normal((n_samples, n)) * 20
    kw = {}
    if target:
        kw = {"dq_ref": rng.standard_normal((n_samples, n)), "q_ref": rng.standard_normal((n_samples, n))}
    return JointLog(t=t, q=q, dq=dq, tau=tau, joint_names=names, **kw)


def reference(path, topic):
    """Every message of ``topic`` decoded by mcap_ros2's generic decoder."""
    out = []
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        # recording order, as arcollide reads (the reader's default sorts by log time)
        for _s, _c, message, msg in reader.iter_decoded_messages(topics=[topic], log_time_order=False):
            out.append((message.log_time, msg))
    return out


def assert_joint_state_identical(path, topic):
    ref = reference(path, topic)
    dec = decode_topic(path, topic)
    assert dec.n_messages == len(ref) > 0
    assert dec.names == tuple(ref[0][1].name)
    assert np.array_equal(dec.log_time, [lt for lt, _ in ref])
    assert np.array_equal(dec.stamp_sec, [m.header.stamp.sec for _, m in ref])
    assert np.array_equal(dec.stamp_nanosec, [m.header.stamp.nanosec for _, m in ref])
    for key in ("position", "velocity", "effort"):
        rows = [getattr(m, key) for _, m in ref]
        if all(len(r) == 0 for r in rows):
            assert not dec.present[key].any()
            assert dec.values[key].shape == (len(ref), len(dec.names)) and np.isnan(dec.values[key]).all()
            continue
        # Columns follow the first message's names; map each message by name.
        expect = np.array([[r[list(m.name).index(nm)] for nm in dec.names]
                           for (_, m), r in zip(ref, rows)])
        assert np.array_equal(dec.values[key], expect), key
    return dec, ref


@pytest.fixture
def bag(tmp_path):
    log = make_log()
    path = write_log(log, tmp_path / "run.mcap")
    return log, path


def test_a_field_no_message_fills_is_one_nan_view_not_an_array_in_memory(bag):
    _log, path = bag
    dec, _ = assert_joint_state_identical(path, "/joint_commands")  # a target without effort
    effort = dec.values["effort"]
    assert effort.strides == (0, 0) and not effort.flags.writeable


def test_fast_decoder_matches_mcap_ros2_joint_state(bag):
    log, path = bag
    dec, _ = assert_joint_state_identical(path, "/joint_states")
    assert dec.layouts == 1
    assert_joint_state_identical(path, "/joint_commands")


def test_fast_decoder_matches_mcap_ros2_alphabetical_names(tmp_path):
    names = ["wrist_3", "shoulder_pan", "elbow", "wrist_1", "shoulder_lift", "wrist_2"]
    log = make_log(names=names).reorder(sorted(names))
    path = write_log(log, tmp_path / "alpha.mcap")
    dec, ref = assert_joint_state_identical(path, "/joint_states")
    assert list(dec.names) == sorted(names)
    # read_log with a model in another order reorders by name.
    model = SimpleNamespace(joint_names=tuple(names))
    out = read_log(path, robot=model)
    assert out.joint_names == tuple(names)
    back = log.reorder(names)
    for key in ("q", "dq", "tau", "dq_ref", "q_ref"):
        assert np.array_equal(getattr(out, key), getattr(back, key)), key


def test_fast_decoder_matches_mcap_ros2_controller_state(tmp_path):
    log = make_log()
    path = write_log(log, tmp_path / "jtc.mcap", target_type="controller_state")
    ref = reference(path, "/joint_commands")
    dec = decode_topic(path, "/joint_commands")
    assert dec.names == tuple(ref[0][1].joint_names)
    assert np.array_equal(dec.stamp_sec, [m.header.stamp.sec for _, m in ref])
    assert np.array_equal(dec.stamp_nanosec, [m.header.stamp.nanosec for _, m in ref])
    for point in ("reference", "desired"):
        for field in ("positions", "velocities"):
            expect = np.array([getattr(getattr(m, point), field) for _, m in ref])
            assert np.array_equal(dec.values[f"{point}.{field}"], expect)
    out = read_log(path)
    assert out.metadata["target_type"] == msgdefs.JTC_STATE
    assert np.array_equal(out.dq_ref, log.dq_ref) and np.array_equal(out.q_ref, log.q_ref)


def _raw_writer(path, schema_name=msgdefs.JOINT_STATE):
    fh = open(path, "wb")
    w = Writer(fh)
    schema = w.register_msgdef(schema_name, msgdefs.full_text(schema_name))
    return fh, w, schema


def _js(sec, nsec, names, pos, vel, eff, frame=""):
    return {"header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": frame},
            "name": list(names), "position": list(pos), "velocity": list(vel), "effort": list(eff)}


def test_mixed_layouts_fall_back_correctly(tmp_path):
    """Messages whose layout changes (frame id length, name order, empty
    velocity) are decoded like the reference decoder does."""
    path = tmp_path / "mixed.mcap"
    fh, w, schema = _raw_writer(path)
    rng = np.random.default_rng(1)
    for i in range(300):
        names = NAMES if i % 7 else list(reversed(NAMES))
        frame = "base" * (i % 5)
        vals = rng.standard_normal((3, 6))
        w.write_message("/joint_states", schema, _js(1, i * 1000, names, vals[0], vals[1], vals[2], frame),
                        log_time=1_000_000_000 + i * 1000)
    w.finish()
    fh.close()
    dec, _ = assert_joint_state_identical(path, "/joint_states")
    assert dec.layouts > 1


def test_zero_stamp_uses_log_time_and_empty_velocity_is_differentiated(tmp_path):
    path = tmp_path / "nostamp.mcap"
    fh, w, schema = _raw_writer(path)
    t = np.arange(2000) / 500.0
    q = np.column_stack([np.sin(2 * np.pi * 1.0 * t), 0.5 * t])
    for i in range(t.size):
        w.write_message("/joint_states", schema, _js(0, 0, ["a", "b"], q[i], [], [0.0, 1.0]),
                        log_time=int(round(t[i] * 1e9)) + 5_000_000_000)
    w.finish()
    fh.close()
    # Empty velocity: effort follows without 8-byte alignment, as mcap_ros2 reads it.
    assert_joint_state_identical(path, "/joint_states")
    log = read_log(path)
    assert np.allclose(log.t, t + 5.0, atol=1e-12, rtol=0)
    assert log.metadata["velocity_source"] == "differentiated"
    assert "Butterworth" in log.metadata["velocity_filter"]
    inner = slice(100, -100)
    expect = np.column_stack([2 * np.pi * np.cos(2 * np.pi * t), 0.5 * np.ones_like(t)])
    assert np.max(np.abs(log.dq[inner] - expect[inner])) < 1e-3 * 2 * np.pi


def test_target_on_its_own_clock_is_interpolated_and_held(tmp_path):
    path = tmp_path / "clock.mcap"
    fh, w, schema = _raw_writer(path)
    t = 10.0 + np.arange(1000) / 1000.0
    for i, ti in enumerate(t):
        ns = int(round(ti * 1e9))
        w.write_message("/joint_states", schema,
                        _js(ns // 10**9, ns % 10**9, ["a"], [0.0], [0.0], [0.0]), log_time=ns)
    # Target at 100 Hz, offset by 3 ms, starting 0.2 s late, stopping early.
    tt = 10.203 + np.arange(50) / 100.0
    for ti in tt:
        ns = int(round(ti * 1e9))
        w.write_message("/joint_commands", schema,
                        _js(ns // 10**9, ns % 10**9, ["a"], [], [2.0 * ti], []), log_time=ns)
    w.finish()
    fh.close()
    log = read_log(path)
    assert log.q_ref is None and log.dq_ref is not None
    inside = (log.t >= tt[0]) & (log.t <= tt[-1])
    assert np.allclose(log.dq_ref[inside, 0], 2.0 * log.t[inside], atol=1e-9)
    assert np.all(log.dq_ref[log.t < tt[0], 0] == pytest.approx(2.0 * tt[0]))
    assert np.all(log.dq_ref[log.t > tt[-1], 0] == pytest.approx(2.0 * tt[-1]))
    assert "interpolation" in log.metadata["target_alignment"]


def test_repeated_message_dropped_and_counted_other_data_on_one_stamp_is_an_error(tmp_path):
    def write(path, data_of):
        fh, w, schema = _raw_writer(path)
        for i in range(100):
            k = i if i < 50 else i - 1  # message 51 repeats the stamp of message 50
            w.write_message("/joint_states", schema, _js(1, k * 1000000, ["a"], [data_of(i)], [0.0], [0.0]),
                            log_time=10**9 + i)
        w.finish()
        fh.close()
        return path

    log = read_log(write(tmp_path / "dup.mcap", lambda i: float(i if i != 50 else 49)))
    assert log.n_samples == 99
    assert log.metadata["duplicate_stamps_dropped"] == 1
    assert log.q[49, 0] == 49.0 and log.q[50, 0] == 51.0
    path = write(tmp_path / "clash.mcap", float)
    with pytest.raises(LogError) as exc:
        read_log(path)
    msg = str(exc.value)
    assert str(path) in msg and "message 51 has the stamp of message 50" in msg and "1.049000000 s" in msg


@pytest.mark.parametrize("log_time_is_stamp", [True, False])
def test_clock_jumping_back_is_an_error_whatever_the_log_time(tmp_path, log_time_is_stamp):
    """Stamps jump back 0.5 s at message 1001 and run on: not sorted, not de-duplicated away."""
    path = tmp_path / "jump.mcap"
    fh, w, schema = _raw_writer(path)
    for k in range(2000):
        stamp = k * 1_000_000 if k < 1000 else (k - 500) * 1_000_000
        w.write_message("/joint_states", schema, _js(0, stamp, ["a"], [k * 1e-3], [1.0], [0.1 * k]),
                        log_time=stamp if log_time_is_stamp else k * 1_000_000)
    w.finish()
    fh.close()
    with pytest.raises(LogError) as exc:
        read_log(path)
    msg = str(exc.value)
    assert str(path) in msg and "\n" not in msg
    assert "time goes backwards at message 1001" in msg and "after message 1000" in msg
    assert "0.500000000 s" in msg and "0.999000000 s" in msg


def test_effort_as_current_converts_with_model(bag):
    log, path = bag
    model = SimpleNamespace(joint_names=tuple(NAMES), torque_constant=np.linspace(0.1, 0.6, 6),
                            gear_ratio=np.array([160, 160, 120, 100, 100, 100.0]))
    out = read_log(path, robot=model, effort="current")
    assert np.array_equal(out.tau, log.tau * (model.torque_constant * model.gear_ratio))
    assert out.metadata["effort_source"] == "current"
    with pytest.raises(LogError, match="needs a robot model"):
        read_log(path, effort="current")


def test_model_mismatch_names_missing_and_extra(bag):
    _, path = bag
    model = SimpleNamespace(joint_names=("joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_7"))
    with pytest.raises(LogError, match=r"missing \['joint_7'\].*not in the model \['joint_6'\]"):
        read_log(path, robot=model)
    # Extra joints alone (a gripper) are dropped and reported.
    model = SimpleNamespace(joint_names=("joint_2", "joint_1"))
    out = read_log(path, robot=model)
    assert out.joint_names == ("joint_2", "joint_1")
    assert out.metadata["extra_joints"] == ["joint_3", "joint_4", "joint_5", "joint_6"]


def test_writer_is_deterministic_and_rosbag2_like(tmp_path):
    log = make_log(n_samples=300)
    # Bytes depend on the log and the file name (rosbag2 metadata lists it) only.
    a = write_log(log, tmp_path / "x" / "run.mcap").read_bytes()
    b = write_log(log, tmp_path / "y" / "run.mcap").read_bytes()
    assert a == b
    with open(tmp_path / "x" / "run.mcap", "rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == "ros2"
    schema = next(s for s in summary.schemas.values() if s.name == msgdefs.JOINT_STATE)
    assert schema.encoding == "ros2msg"
    text = schema.data.decode()
    assert "\n\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in text
    assert "\n" + "=" * 80 + "\nMSG: builtin_interfaces/Time\n" in text
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr"
        assert "offered_qos_profiles" in ch.metadata
    assert "rosbag2" in meta and "message_count: 600" in meta["rosbag2"]["serialized_metadata"]
    # Chunk and data CRCs check out when the whole file is streamed.
    from mcap.reader import NonSeekingReader

    with open(tmp_path / "x" / "run.mcap", "rb") as fh:
        assert sum(1 for _ in NonSeekingReader(fh, validate_crcs=True).iter_messages()) == 600


def test_many_chunks_decode_like_mcap_ros2(tmp_path):
    """A bag of many small chunks: more than are read ahead at once, so their buffers are reused."""
    log = make_log(n_samples=3000, seed=4)
    path = write_log(log, tmp_path / "chunks.mcap", chunk_size=16 * 1024)
    from arcollide.logs._mcapfile import McapFile

    assert len(McapFile(path)._summary.chunk_indexes) > 20
    assert_joint_state_identical(path, "/joint_states")
    assert_joint_state_identical(path, "/joint_commands")
    back = read_log(path)
    for key in ("q", "dq", "tau", "dq_ref", "q_ref"):
        assert np.array_equal(getattr(back, key), getattr(log, key)), key


def test_round_trip_exact_with_and_without_target(tmp_path):
    for target in (True, False):
        log = make_log(target=target, t0=1.7e9)  # epoch-like stamps
        out = read_log(write_log(log, tmp_path / f"rt{target}.mcap"))
        assert out.joint_names == log.joint_names
        for key in ("q", "dq", "tau", "dq_ref", "q_ref"):
            a, b = getattr(out, key), getattr(log, key)
            assert (a is None and b is None) or np.array_equal(a, b), key
        # Stamps are integer ns: equal to within half a ns plus float64 rounding.
        assert np.max(np.abs(out.t - log.t)) <= 0.5e-9 + 4 * np.spacing(log.t[-1])
        again = read_log(write_log(out, tmp_path / "again.mcap"))
        assert np.array_equal(again.t, out.t)
    small = make_log()  # t = k / 1000 exactly: bit-identical
    assert np.array_equal(read_log(write_log(small, tmp_path / "s.mcap")).t, small.t)


def test_unchunked_file_without_summary_reads_the_same(tmp_path):
    """Files without chunks/indexes are walked record by record."""
    from mcap.writer import IndexType
    from mcap.writer import Writer as McapWriter
    from mcap_ros2._dynamic import serialize_dynamic

    log = make_log(n_samples=50, target=False)
    path = tmp_path / "plain.mcap"
    enc = serialize_dynamic(msgdefs.JOINT_STATE, msgdefs.full_text(msgdefs.JOINT_STATE))[msgdefs.JOINT_STATE]
    with open(path, "wb") as fh:
        w = McapWriter(fh, use_chunking=False, index_types=IndexType.NONE, use_summary_offsets=False,
                       repeat_channels=False, repeat_schemas=False, use_statistics=False)
        w.start(profile="ros2")
        sid = w.register_schema(msgdefs.JOINT_STATE, "ros2msg", msgdefs.full_text(msgdefs.JOINT_STATE).encode())
        cid = w.register_channel("/joint_states", "cdr", sid)
        for i in range(log.n_samples):
            ns = int(round(log.t[i] * 1e9))
            data = enc(_js(ns // 10**9, ns % 10**9, NAMES, log.q[i], log.dq[i], log.tau[i]))
            w.add_message(cid, log_time=ns, data=data, publish_time=ns)
        w.finish()
    out = read_log(path)
    assert np.array_equal(out.q, log.q) and np.array_equal(out.tau, log.tau)


def test_rosbag2_directory_reads_as_its_mcap(tmp_path):
    from arcollide.logs import expand_log_paths

    bag = tmp_path / "rosbag2_2026_01_01"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  version: 5\n")
    log = make_log(n_samples=20)
    inner = write_log(log, bag / "rosbag2_2026_01_01_0.mcap")
    assert expand_log_paths([bag]) == [inner]
    assert np.array_equal(read_log(bag).q, log.q)


def test_damaged_files_give_one_line_log_errors(tmp_path):
    """Flipped bytes, overwritten runs and cuts (with the end magic restored so
    the file looks complete) never escape as anything but a LogError."""
    data = write_log(make_log(n_samples=2000), tmp_path / "ok.mcap").read_bytes()
    rng = np.random.default_rng(0)
    path = tmp_path / "damaged.mcap"
    for trial in range(60):
        d = bytearray(data)
        i = int(rng.integers(8, len(d) - 8))
        if trial % 3 == 0:
            d[i] ^= 0xFF
        elif trial % 3 == 1:
            d[i:i + 64] = rng.integers(0, 256, 64, dtype=np.uint8).tobytes()
        else:
            d = d[:i] + data[-8:]
        path.write_bytes(bytes(d))
        try:
            read_log(path)
        except LogError as exc:
            assert "\n" not in str(exc) and str(path) in str(exc)
