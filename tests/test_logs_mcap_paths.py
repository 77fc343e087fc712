"""The fast MCAP reader's less travelled paths, each against mcap-ros2-support's decoder.

lz4 chunks, chunks without message indexes, big-endian CDR, more distinct
message layouts than the decoder keeps templates for, and a corrupt summary.
"""

from __future__ import annotations

import struct

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as McapWriter
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from arcollide.errors import ArcollideWarning, LogError
from arcollide.logs import msgdefs, read_log
from arcollide.logs._cdr import MAX_LAYOUTS
from arcollide.logs.mcap import decode_topic

NAMES = ["joint_1", "joint_2", "joint_3"]
TOPIC = "/joint_states"
_encode = serialize_dynamic(msgdefs.JOINT_STATE, msgdefs.full_text(msgdefs.JOINT_STATE))[msgdefs.JOINT_STATE]


def _message(i: int, rng, frame: str = "", names=NAMES) -> dict:
    ns = 1_000_000_000 + i * 1_000_000
    vals = rng.standard_normal((3, len(names)))
    return {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": frame},
            "name": list(names), "position": list(vals[0]), "velocity": list(vals[1]), "effort": list(vals[2])}


def _write(path, payloads, **writer_options) -> None:
    """``payloads``: (log time ns, CDR bytes) per message, written with the plain mcap writer."""
    with open(path, "wb") as fh:
        w = McapWriter(fh, **writer_options)
        w.start(profile="ros2")
        sid = w.register_schema(msgdefs.JOINT_STATE, "ros2msg", msgdefs.full_text(msgdefs.JOINT_STATE).encode())
        cid = w.register_channel(TOPIC, "cdr", sid)
        for log_time, data in payloads:
            w.add_message(cid, log_time=log_time, data=data, publish_time=log_time)
        w.finish()


def _assert_same_as_mcap_ros2(path) -> None:
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        ref = [(m.log_time, d) for _s, _c, m, d in reader.iter_decoded_messages(topics=[TOPIC], log_time_order=False)]
    dec = decode_topic(path, TOPIC)
    assert dec.n_messages == len(ref) > 0
    assert np.array_equal(dec.log_time, [lt for lt, _ in ref])
    assert np.array_equal(dec.stamp_sec, [d.header.stamp.sec for _, d in ref])
    assert np.array_equal(dec.stamp_nanosec, [d.header.stamp.nanosec for _, d in ref])
    for key in ("position", "velocity", "effort"):
        want = np.array([[getattr(d, key)[list(d.name).index(n)] for n in dec.names] for _, d in ref])
        assert np.array_equal(dec.values[key], want), key


def _payloads(n: int, frames=None, seed: int = 0):
    rng = np.random.default_rng(seed)
    return [(1_000_000_000 + i * 1_000_000, _encode(_message(i, rng, frames[i] if frames else "")))
            for i in range(n)]


def test_lz4_chunks(tmp_path):
    path = tmp_path / "lz4.mcap"
    _write(path, _payloads(3000), compression=CompressionType.LZ4, chunk_size=64 * 1024)
    _assert_same_as_mcap_ros2(path)


@pytest.mark.parametrize("indexes", ["chunk indexes only", "no indexes"])
def test_chunks_without_message_indexes(tmp_path, indexes):
    """Chunk indexes without message indexes: each chunk is walked; no indexes at all: the file is."""
    path = tmp_path / "noindex.mcap"
    kinds = IndexType.ALL & ~IndexType.MESSAGE if indexes == "chunk indexes only" else IndexType.NONE
    _write(path, _payloads(3000), compression=CompressionType.ZSTD, chunk_size=32 * 1024, index_types=kinds)
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    chunk_indexes = summary.chunk_indexes if summary is not None else []
    assert bool(chunk_indexes) == (indexes == "chunk indexes only")
    assert not any(ci.message_index_offsets for ci in chunk_indexes)
    _assert_same_as_mcap_ros2(path)


def test_more_layouts_than_templates(tmp_path):
    """A frame id of a new length per message: 3 x MAX_LAYOUTS layouts, most decoded one by one."""
    frames = ["f" * (i % (3 * MAX_LAYOUTS)) for i in range(400)]
    path = tmp_path / "layouts.mcap"
    _write(path, _payloads(400, frames), compression=CompressionType.ZSTD)
    _assert_same_as_mcap_ros2(path)
    # 48 frame lengths, but the float64 arrays align to 8 bytes: 6 sets of offsets, each counted once
    # whether its messages matched a template or were decoded on their own
    assert decode_topic(path, TOPIC).layouts == 3 * MAX_LAYOUTS // 8


class _BigEndianCdr:
    """A JointState in XCDR1 big endian (encapsulation 00 00), written field by field."""

    def __init__(self) -> None:
        self.body = bytearray()

    def _align(self, n: int) -> None:
        self.body += b"\0" * (-len(self.body) % n)

    def u32(self, v: int, fmt: str = ">I") -> None:
        self._align(4)
        self.body += struct.pack(fmt, v)

    def string(self, s: str) -> None:
        self.u32(len(s) + 1)
        self.body += s.encode() + b"\0"

    def doubles(self, values) -> None:
        self.u32(len(values))
        if len(values):
            self._align(8)
            self.body += struct.pack(f">{len(values)}d", *values)

    @classmethod
    def joint_state(cls, msg: dict) -> bytes:
        w = cls()
        w.u32(msg["header"]["stamp"]["sec"], ">i")
        w.u32(msg["header"]["stamp"]["nanosec"])
        w.string(msg["header"]["frame_id"])
        w.u32(len(msg["name"]))
        for name in msg["name"]:
            w.string(name)
        for key in ("position", "velocity", "effort"):
            w.doubles(msg[key])
        return b"\x00\x00\x00\x00" + bytes(w.body)


def test_big_endian_cdr(tmp_path):
    rng = np.random.default_rng(3)
    msgs = [_message(i, rng, frame="base" if i % 3 else "") for i in range(500)]
    assert _BigEndianCdr.joint_state(msgs[0])[4:] != _encode(msgs[0])[4:]  # really another byte order
    path = tmp_path / "be.mcap"
    _write(path, [(1_000_000_000 + i * 1_000_000, _BigEndianCdr.joint_state(m)) for i, m in enumerate(msgs)])
    _assert_same_as_mcap_ros2(path)
    log = read_log(path)
    assert np.array_equal(log.q, [m["position"] for m in msgs])


def _footer(data: bytes) -> tuple[int, int]:
    """Offset of the footer record and the summary start it names."""
    foot = len(data) - 8 - 29  # magic, then opcode (1), length (8), summary start, summary offset start, crc
    _op, _len, summary_start, _offsets, _crc = struct.unpack_from("<BQQQI", data, foot)
    return foot, summary_start


@pytest.mark.parametrize("damage", ["overwritten", "pointing past the end"])
def test_corrupt_summary_is_read_around_with_a_warning(tmp_path, capsys, damage):
    good = tmp_path / "good.mcap"
    _write(good, _payloads(2000), compression=CompressionType.ZSTD, chunk_size=32 * 1024)
    data = bytearray(good.read_bytes())
    foot, summary_start = _footer(data)
    if damage == "overwritten":
        data[summary_start + 20:summary_start + 60] = b"\xff" * 40
    else:
        struct.pack_into("<Q", data, foot + 9, len(data) + 100)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    with pytest.warns(ArcollideWarning, match=r"bad\.mcap: the MCAP summary cannot be read"):
        log = read_log(bad)
    assert np.array_equal(log.q, read_log(good).q)
    from arcollide.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["info", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 0 and len(err) == 1 and err[0].startswith("arcollide: warning: ") and str(bad) in err[0]


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4])
def test_damaged_chunk_is_one_line_naming_the_file_and_byte(tmp_path, compression):
    path = tmp_path / "chunk.mcap"
    _write(path, _payloads(2000), compression=compression, chunk_size=32 * 1024)
    with open(path, "rb") as fh:
        first = min(ci.chunk_start_offset for ci in make_reader(fh).get_summary().chunk_indexes)
    data = bytearray(path.read_bytes())
    data[first + 80:first + 200] = b"\x00" * 120  # inside the compressed records
    path.write_bytes(bytes(data))
    with pytest.raises(LogError, match=rf"chunk\.mcap: corrupt MCAP chunk at byte {first} .*decompress") as exc:
        read_log(path)
    assert "\n" not in str(exc.value)


def test_chunks_read_in_batches_match_the_reference(tmp_path, monkeypatch):
    """Small chunks, decoded a batch of chunks at a time (one buffer), read as mcap_ros2 reads them."""
    from arcollide.logs import _mcapfile

    path = tmp_path / "small_chunks.mcap"
    _write(path, _payloads(3000), compression=CompressionType.ZSTD, chunk_size=8 * 1024)
    with open(path, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    # batches of five chunks, so the bag is more batches than the reading thread reads ahead
    monkeypatch.setattr(_mcapfile, "BATCH_BYTES", 5 * max(ci.uncompressed_size for ci in chunks))
    assert len(chunks) > 5 * (_mcapfile.READ_AHEAD + 2)
    _assert_same_as_mcap_ros2(path)


def test_record_running_into_the_next_chunk_of_its_batch_is_refused(tmp_path):
    """Chunks share a buffer in a batch: a record whose length runs past its own chunk is still damage."""
    path = tmp_path / "long_record.mcap"
    _write(path, _payloads(2000), compression=CompressionType.NONE, chunk_size=16 * 1024)
    with open(path, "rb") as fh:
        first = min(make_reader(fh).get_summary().chunk_indexes, key=lambda ci: ci.chunk_start_offset)
    data = bytearray(path.read_bytes())
    (off,) = first.message_index_offsets.values()
    (n,) = struct.unpack_from("<I", data, off + 9 + 2)
    last = struct.unpack_from(f"<{n // 8}Q", data, off + 9 + 2 + 4)[-1]
    # the records of an uncompressed chunk start after its header: opcode, length, three times, crc,
    # an empty compression string and the records' length
    record = first.chunk_start_offset + 9 + 8 + 8 + 8 + 4 + 4 + 8 + last
    assert data[record] == 0x05  # a message record
    (length,) = struct.unpack_from("<Q", data, record + 1)
    struct.pack_into("<Q", data, record + 1, length + 200)
    path.write_bytes(bytes(data))
    with pytest.raises(LogError, match=r"long_record\.mcap: .*runs past the end of its chunk"):
        read_log(path)


def _jtc_message(names, q, dq, q_ref, dq_ref) -> dict:
    """What a controller state with this target looks like as mcap_ros2's encoder takes it."""
    zero = {"sec": 0, "nanosec": 0}

    def point(pos, vel):
        return {"positions": pos, "velocities": vel, "accelerations": [], "effort": [], "time_from_start": zero}

    ref = point(list(q_ref) if q_ref is not None else [], list(dq_ref) if dq_ref is not None else [])
    fb = point(list(q), list(dq))
    err = point([a - b for a, b in zip(q_ref, q)] if q_ref is not None else [],
                [a - b for a, b in zip(dq_ref, dq)] if dq_ref is not None else [])
    md = {"transforms": [], "velocities": [], "accelerations": [], "time_from_start": zero}
    return {"header": {"stamp": {"sec": 12, "nanosec": 345}, "frame_id": ""}, "joint_names": list(names),
            "reference": ref, "feedback": fb, "error": err, "output": point([], []), "desired": ref, "actual": fb,
            "multi_dof_joint_names": [], **{f"multi_dof_{k}": md for k in
                                            ("reference", "feedback", "error", "output", "desired", "actual")}}


@pytest.mark.parametrize("target", ["position and velocity", "velocity only", "position only", "none"])
@pytest.mark.parametrize("target_type", ["joint_state", "controller_state"])
def test_writer_bytes_are_mcap_ros2_s(tmp_path, target, target_type):
    """Every message the vectorized writer makes is byte for byte what mcap_ros2's encoder makes."""
    from arcollide.logs import JointLog, write_log

    rng = np.random.default_rng(7)
    m, names = 40, ["b_joint", "a", "joint_with_a_long_name"]
    arr = lambda: rng.standard_normal((m, len(names))) * 10.0 ** rng.integers(-9, 4, (m, len(names)))  # noqa: E731
    log = JointLog(t=12.000000345 + np.arange(m) * 1e-3, q=arr(), dq=arr(), tau=arr(), joint_names=names,
                   q_ref=arr() if "position" in target else None, dq_ref=arr() if "velocity" in target else None)
    path = write_log(log, tmp_path / "w.mcap") if target_type == "joint_state" else None
    if path is None:
        from arcollide.logs.mcap import write_mcap

        path = write_mcap(log, tmp_path / "w.mcap", target_type="controller_state")
    encoders = {t: serialize_dynamic(t, msgdefs.full_text(t))[t] for t in (msgdefs.JOINT_STATE, msgdefs.JTC_STATE)}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        records = [(c.topic, s.name, msg) for s, c, msg in reader.iter_messages(log_time_order=False)]
    assert len(records) == m * (1 if target == "none" else 2)
    state = [r for r in records if r[0] == TOPIC]
    for i, (_, schema, msg) in enumerate(state):
        ns = int(round(log.t[i] * 1e9))
        want = {"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9}, "frame_id": ""},
                "name": names, "position": list(log.q[i]), "velocity": list(log.dq[i]), "effort": list(log.tau[i])}
        assert msg.data == encoders[schema](want), i
    for i, (_, schema, msg) in enumerate(r for r in records if r[0] != TOPIC):
        q_ref = log.q_ref[i] if log.q_ref is not None else None
        dq_ref = log.dq_ref[i] if log.dq_ref is not None else None
        if schema == msgdefs.JOINT_STATE:
            want = {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}, "name": names,
                    "position": list(q_ref) if q_ref is not None else [],
                    "velocity": list(dq_ref) if dq_ref is not None else [], "effort": []}
        else:
            want = _jtc_message(names, log.q[i], log.dq[i], q_ref, dq_ref)
        ns = int(round(log.t[i] * 1e9))
        want["header"]["stamp"] = {"sec": ns // 10**9, "nanosec": ns % 10**9}
        assert msg.data == encoders[schema](want), i
