"""Vectorized CDR decoding of ``sensor_msgs/msg/JointState`` and
``control_msgs/msg/JointTrajectoryControllerState``.

Why hand-written: the reference decoder (``mcap_ros2``) builds a Python
object per message and a Python float per value, which for a one-hour 1 kHz
bag is minutes of work. Here a message is walked once in Python to find its
*layout*; every other message with the same layout is decoded by numpy
slicing over all messages of a chunk at once. Tests compare the result with
``mcap_ros2``'s decoded values, array by array.

CDR (XCDR1, as rmw_fastrtps and ``mcap_ros2`` write it): a 4-byte
encapsulation header (``00 01`` little endian, ``00 00`` big endian), then
the fields in order, each primitive aligned to its size *relative to the byte
after the header*; a string is a ``uint32`` length that counts the NUL
terminator, then the bytes; a sequence is a ``uint32`` count then the
elements, with the ``float64`` elements aligned to 8 only when the sequence
is not empty.

Two messages have the same layout when they agree on every byte that steers
the walk: the encapsulation header, every length prefix and every string byte
(the names). Padding and numbers do not steer it. So a message whose bytes at
the template's "structural" offsets equal the template's is decoded at the
template's field offsets; the check itself is one vectorized comparison.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass

import numpy as np

from arcollide.logs._mcapfile import RawMessages, message_spans

# Templates kept per topic before falling back to walking each odd message.
MAX_LAYOUTS = 16


class CdrFormatError(ValueError):
    """A message does not parse as the expected CDR layout."""


@dataclass
class Layout:
    """Where things are in one message, offsets in bytes from the message start.

    Attributes
    ----------
    little : bool
        Byte order.
    span : int
        Bytes of the message the walk covers (only these are needed).
    stamp : int
        Offset of ``header.stamp`` (int32 sec, uint32 nanosec).
    names : tuple of str
        Joint names.
    fields : dict
        Field name -> (offset, count) of a ``float64`` sequence.
    structure : ByteRuns
        The bytes that determine the layout and the template's values there.
    outside_numbers : ByteRuns
        Every byte but the numbers (stamps and float64 values): the
        structural bytes with the padding between them, in fewer, longer runs.
    """

    little: bool
    span: int
    stamp: int
    names: tuple[str, ...]
    fields: dict[str, tuple[int, int]]
    structure: ByteRuns
    outside_numbers: ByteRuns

    def same_as(self) -> tuple:
        """What two messages share when their layouts are the same: byte order, span, offsets and joint
        names (messages decoded one by one past ``MAX_LAYOUTS`` get a layout each, most of them equal)."""
        return self.little, self.span, self.stamp, self.names, tuple(self.fields.items())


class ByteRuns:
    """Runs of byte offsets in a message and the template message's bytes there.

    Parameters
    ----------
    spans : list of (int, int)
        Start and end offsets, in order, not overlapping.
    data : bytes
        The template message.
    """

    def __init__(self, spans: list[tuple[int, int]], data: bytes) -> None:
        self.spans = tuple((a, b) for a, b in spans if b > a)
        template = np.frombuffer(data, dtype=np.uint8)
        # per run: its whole 8-byte words, then the bytes left over as 4, 2 and 1-byte pieces
        self._pieces: list[tuple[int, int, np.dtype, np.ndarray]] = []
        for a, b in self.spans:
            words = (b - a) // 8
            if words:
                self._pieces.append((a, 8 * words, np.dtype("<u8"), template[a:a + 8 * words].view("<u8")))
            at = a + 8 * words
            for size in (4, 2, 1):
                if b - at >= size:
                    dtype = np.dtype(f"<u{size}")
                    self._pieces.append((at, size, dtype, template[at:at + size].view(dtype)))
                    at += size

    def match(self, rows: np.ndarray) -> np.ndarray:
        """Which rows (M, width) of message bytes hold the template's bytes in every run, (M,) bool.

        Compared a word at a time where the rows lie (their bytes viewed as
        unaligned words, no copy): 2.5x faster than packing the runs into
        one array first, and this check is a third of decoding a bag.
        """
        ok = np.ones(rows.shape[0], dtype=bool)
        if rows.shape[0] == 0:
            return ok
        for at, size, dtype, template in self._pieces:
            # a view of other item size needs the last axis contiguous (rows are strided by message)
            words = rows[:, at:at + size].view(dtype)
            for k in range(template.size):
                ok &= words[:, k] == template[k]
        return ok


class _Walker:
    """Walks one CDR message, recording its structural bytes and field offsets."""

    __slots__ = ("data", "pos", "little", "_u32", "_struct", "_numbers", "end")

    def __init__(self, data: bytes) -> None:
        if len(data) < 4:
            raise CdrFormatError(f"message has {len(data)} bytes, less than the CDR header")
        if data[0] != 0 or data[1] not in (0, 1):
            raise CdrFormatError(
                f"unsupported CDR encapsulation {data[0]:02x} {data[1]:02x} "
                "(expected plain CDR, 00 01 or 00 00)"
            )
        self.data = data
        self.end = len(data)
        self.little = data[1] == 1
        self._u32 = struct.Struct("<I" if self.little else ">I").unpack_from
        self.pos = 4
        self._struct: list[tuple[int, int]] = [(0, 2)]
        self._numbers: list[tuple[int, int]] = []

    def _need(self, n: int, what: str) -> None:
        if self.pos + n > self.end:
            raise CdrFormatError(f"message ends inside {what} (byte {self.pos} of {self.end})")

    def align(self, n: int) -> None:
        r = (self.pos - 4) % n
        if r:
            self.pos += n - r

    def length(self, what: str) -> int:
        self.align(4)
        self._need(4, what)
        (v,) = self._u32(self.data, self.pos)
        self._struct.append((self.pos, self.pos + 4))
        self.pos += 4
        return v

    def string(self, what: str) -> str:
        n = self.length(what)
        self._need(n, what)
        self._struct.append((self.pos, self.pos + n))
        raw = self.data[self.pos:self.pos + n - 1] if n > 1 else b""
        self.pos += n
        try:
            return bytes(raw).decode("utf-8")
        except UnicodeDecodeError:
            raise CdrFormatError(f"{what} is not UTF-8") from None

    def strings(self, what: str) -> tuple[str, ...]:
        k = self.length(what)
        if k > self.end:
            raise CdrFormatError(f"{what} claims {k} strings in a {self.end}-byte message")
        return tuple(self.string(what) for _ in range(k))

    def f64seq(self, what: str) -> tuple[int, int]:
        k = self.length(what)
        if k == 0:
            return self.pos, 0
        self.align(8)
        self._need(8 * k, what)
        off = self.pos
        self.pos += 8 * k
        self._numbers.append((off, self.pos))
        return off, k

    def time(self, what: str) -> int:
        self.align(4)
        self._need(8, what)
        off = self.pos
        self.pos += 8
        self._numbers.append((off, self.pos))
        return off

    def layout(self, stamp: int, names: tuple[str, ...], fields: dict[str, tuple[int, int]]) -> Layout:
        runs: list[list[int]] = []
        for a, b in self._struct:
            if runs and runs[-1][1] == a:
                runs[-1][1] = b
            elif b > a:
                runs.append([a, b])
        outside, start = [], 0
        for a, b in self._numbers + [(self.pos, self.pos)]:
            outside.append((start, a))
            start = b
        data = bytes(self.data)
        return Layout(self.little, self.pos, stamp, names, fields, ByteRuns(runs, data),
                      ByteRuns(outside, data))


# -- message definitions ----------------------------------------------------

_FIELD_RE = re.compile(r"^\s*([A-Za-z0-9_/]+(?:\[[0-9<=]*\])?)\s+([A-Za-z0-9_]+)")


def main_fields(schema_text: str) -> list[tuple[str, str]]:
    """(type, name) of the top-level fields of a ``ros2msg`` schema.

    Constants (``type NAME=value``) are skipped; only the text before the first
    ``MSG:`` separator is read.
    """
    main = schema_text.split("\n" + "=" * 80, 1)[0]
    out = []
    for line in main.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line:
            continue
        m = _FIELD_RE.match(line)
        if m:
            out.append((m.group(1), m.group(2)))
    return out


def _short(t: str) -> str:
    return t.replace("/msg/", "/").split("/")[-1]


@dataclass(frozen=True)
class MessagePlan:
    """How to walk one message type, derived from its schema text."""

    kind: str  # "joint_state" or "jtc_state"
    points: tuple[str, ...] = ()  # JointTrajectoryPoint fields to walk, in order


def plan_for(schema_name: str, schema_text: str) -> MessagePlan:
    """Check a schema against what the decoder walks; return the walk plan.

    Raises
    ------
    CdrFormatError
        If the definition differs from the one the decoder understands.
    """
    fields = main_fields(schema_text)
    kinds = [(_short(t), n) for t, n in fields]
    if schema_name.endswith("JointState"):
        expected = [("Header", "header"), ("string[]", "name"), ("float64[]", "position"),
                    ("float64[]", "velocity"), ("float64[]", "effort")]
        if fields and kinds[:5] != expected:
            raise CdrFormatError(f"unexpected JointState definition: fields {fields[:6]}")
        return MessagePlan("joint_state")
    # JointTrajectoryControllerState: header, joint_names, then points. Walk
    # them up to the last one we read (reference or, in older versions, desired).
    if len(kinds) < 3 or kinds[0] != ("Header", "header") or kinds[1] != ("string[]", "joint_names"):
        raise CdrFormatError(f"unexpected JointTrajectoryControllerState definition: fields {fields[:4]}")
    points = []
    for t, n in kinds[2:]:
        if t != "JointTrajectoryPoint":
            break
        points.append(n)
    if "reference" not in points and "desired" not in points:
        raise CdrFormatError("JointTrajectoryControllerState has neither 'reference' nor 'desired'")
    last = max(points.index(p) for p in ("reference", "desired") if p in points)
    return MessagePlan("jtc_state", tuple(points[: last + 1]))


def walk(data: bytes, plan: MessagePlan) -> Layout:
    """Walk one message and return its layout."""
    w = _Walker(data)
    stamp = w.time("header.stamp")
    w.string("header.frame_id")
    if plan.kind == "joint_state":
        names = w.strings("name")
        fields = {
            "position": w.f64seq("position"),
            "velocity": w.f64seq("velocity"),
            "effort": w.f64seq("effort"),
        }
        return w.layout(stamp, names, fields)
    names = w.strings("joint_names")
    fields = {}
    for point in plan.points:
        fields[f"{point}.positions"] = w.f64seq(f"{point}.positions")
        fields[f"{point}.velocities"] = w.f64seq(f"{point}.velocities")
        if point != plan.points[-1]:
            w.f64seq(f"{point}.accelerations")
            w.f64seq(f"{point}.effort")
            w.time(f"{point}.time_from_start")
    keep = {k: v for k, v in fields.items() if k.split(".")[0] in ("reference", "desired")}
    return w.layout(stamp, names, keep)


# -- vectorized decoding ---------------------------------------------------------

def _rows(buf: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """(M, width) bytes starting at each offset: a strided view when evenly spaced."""
    m = starts.size
    if m == 0:
        return np.empty((0, width), dtype=np.uint8)
    if m == 1:
        return buf[starts[0]:starts[0] + width][None, :]
    steps = np.diff(starts)
    if steps[0] > 0 and np.all(steps == steps[0]):
        base = buf[starts[0]:]
        return np.lib.stride_tricks.as_strided(
            base, shape=(m, width), strides=(int(steps[0]), 1), writeable=False
        )
    return buf[starts[:, None] + np.arange(width)]


def _same_bytes(rows: np.ndarray, lay: Layout) -> np.ndarray:
    """Which rows (M, width) of message bytes have the template's structural bytes, (M,) bool."""
    # first every byte but the numbers (a few long runs); only where that
    # fails, the structural bytes alone: a message may differ from the
    # template in padding, which does not steer the walk
    ok = lay.outside_numbers.match(rows)
    if not ok.all():
        differ = np.flatnonzero(~ok)
        ok[differ] = lay.structure.match(rows[differ])
    return ok


class _Rows:
    """Named arrays filled a block of rows at a time, grown by doubling when full.

    Each block is written straight into place (no per-chunk pieces joined at
    the end: for an hour of state that is a copy of 500 MB saved).
    """

    def __init__(self, capacity: int) -> None:
        self.count = 0
        self.capacity = max(int(capacity), 1)
        self.arrays: dict[str, np.ndarray] = {}

    def reserve(self, m: int) -> None:
        """Make room for ``m`` more rows."""
        if self.count + m <= self.capacity:
            return
        self.capacity = max(2 * self.capacity, self.count + m)
        for name, arr in self.arrays.items():
            grown = np.empty((self.capacity,) + arr.shape[1:], dtype=arr.dtype)
            grown[: self.count] = arr[: self.count]
            self.arrays[name] = grown

    def put(self, name: str, block: np.ndarray, dtype) -> None:
        """Write ``block`` (m, ...) at the next free rows of array ``name`` (after :meth:`reserve`)."""
        arr = self.arrays.get(name)
        if arr is None:
            arr = self.arrays[name] = np.empty((self.capacity,) + block.shape[1:], dtype=dtype)
        arr[self.count : self.count + block.shape[0]] = block

    def get(self, name: str) -> np.ndarray:
        """The filled rows of ``name``; an exact-size copy when most of the room is unused."""
        arr = self.arrays[name]
        if self.count < 0.9 * arr.shape[0]:
            return arr[: self.count].copy()
        return arr[: self.count]


@dataclass
class _Group:
    layout: Layout
    rows: _Rows


def _extract(group: _Group, rows: np.ndarray, sel_log, sel_chunk, sel_rec) -> None:
    lay = group.layout
    e = "<" if lay.little else ">"
    out = group.rows
    out.reserve(rows.shape[0])
    out.put("sec", rows[:, lay.stamp:lay.stamp + 4].view(e + "i4")[:, 0], np.int64)
    out.put("nsec", rows[:, lay.stamp + 4:lay.stamp + 8].view(e + "u4")[:, 0], np.int64)
    out.put("log_time", sel_log, np.uint64)
    out.put("chunk", sel_chunk, np.int64)
    out.put("record", sel_rec, np.int64)
    for name, (off, k) in lay.fields.items():
        if k:
            out.put(name, rows[:, off:off + 8 * k].view(e + "f8"), np.float64)
    out.count += rows.shape[0]


@dataclass
class DecodedTopic:
    """All messages of one topic, in recording order (their order in the file).

    Attributes
    ----------
    names : tuple of str
        Joint names of the first message; every array's columns follow them.
    log_time : ndarray of int64, shape (M,)
        MCAP log time in ns.
    stamp_sec, stamp_nanosec : ndarray of int64, shape (M,)
        ``header.stamp``.
    values : dict of str -> ndarray (M, n)
        Each float64 field, NaN where a message left it empty (a read-only
        view of one NaN for a field no message fills).
    present : dict of str -> ndarray of bool (M,)
        Whether each message filled the field.
    layouts : int
        How many distinct layouts the messages had (1 for a regular bag).
    """

    names: tuple[str, ...]
    log_time: np.ndarray
    stamp_sec: np.ndarray
    stamp_nanosec: np.ndarray
    values: dict[str, np.ndarray]
    present: dict[str, np.ndarray]
    layouts: int

    @property
    def n_messages(self) -> int:
        return int(self.log_time.size)


class JointNameMismatch(CdrFormatError):
    """Messages of one topic name different joints."""


class TopicDecoder:
    """Incremental decoder of one channel: :meth:`feed` chunks, then :meth:`finish`.

    Parameters
    ----------
    plan : MessagePlan
        From :func:`plan_for`.
    expected : int
        Messages expected (the file's statistics), room made for them at
        once; more are taken all the same.
    """

    def __init__(self, plan: MessagePlan, expected: int = 0) -> None:
        self.plan = plan
        self.expected = expected
        self._groups: list[_Group] = []
        self._singles: list[_Group] = []

    def feed(self, raw: RawMessages) -> None:
        """Decode the messages of one chunk."""
        _decode_chunk(raw, self.plan, self._groups, self._singles, self.expected)

    def finish(self) -> DecodedTopic:
        """All messages decoded so far, in recording order (their order in the file).

        Raises
        ------
        CdrFormatError
            If messages disagree on the joint set or give a field a length
            other than the joint count.
        """
        return _assemble(self._groups + self._singles)


def decode(raw_chunks, plan: MessagePlan) -> DecodedTopic:
    """Decode every message of one channel.

    Parameters
    ----------
    raw_chunks : iterable of RawMessages
        The channel's message records, chunk by chunk.
    plan : MessagePlan
        From :func:`plan_for`.

    Raises
    ------
    CdrFormatError
        If a message is malformed (naming the field), or messages disagree on
        the joint set or give a field a length other than the joint count.
    """
    dec = TopicDecoder(plan)
    for raw in raw_chunks:
        dec.feed(raw)
    return dec.finish()


def _assemble(groups: list[_Group]) -> DecodedTopic:
    if not groups:
        return DecodedTopic((), np.empty(0, np.int64), np.empty(0, np.int64),
                            np.empty(0, np.int64), {}, {}, 0)
    canonical = groups[0].layout.names
    field_names = list(groups[0].layout.fields)
    n = len(canonical)
    # fields some message fills (a target topic's effort is usually empty in all)
    filled = {f for g in groups for f, (_off, k) in g.layout.fields.items() if k}
    parts_log, parts_chunk, parts_rec, parts_sec, parts_nsec = [], [], [], [], []
    parts_val = {f: [] for f in field_names}
    parts_present = {f: [] for f in field_names}
    for g in groups:
        names = g.layout.names
        if sorted(names) != sorted(canonical) or len(set(names)) != len(names):
            extra = sorted(set(names) - set(canonical))
            missing = sorted(set(canonical) - set(names))
            raise JointNameMismatch(
                f"messages name different joints (first message {list(canonical)}; another "
                f"lacks {missing} and adds {extra})" if (extra or missing) else
                f"a message repeats a joint name: {list(names)}"
            )
        perm = [names.index(c) for c in canonical]
        parts_log.append(g.rows.get("log_time"))
        parts_chunk.append(g.rows.get("chunk"))
        parts_rec.append(g.rows.get("record"))
        parts_sec.append(g.rows.get("sec"))
        parts_nsec.append(g.rows.get("nsec"))
        m = g.rows.count
        for f in field_names:
            off, k = g.layout.fields[f]
            if k == 0:
                parts_present[f].append(np.zeros(m, dtype=bool))
                # a field empty in every message is one NaN view below, not (M, n) of them in memory
                if f in filled:
                    parts_val[f].append(np.full((m, n), np.nan))
                continue
            if k != len(names):
                raise CdrFormatError(f"{f} has {k} values for {len(names)} joints")
            arr = g.rows.get(f)
            parts_val[f].append(arr[:, perm] if perm != list(range(n)) else arr)
            parts_present[f].append(np.ones(m, dtype=bool))
    # uint64 ns as int64: the same bits (log times are below 2^63), no copy
    log_time = (np.concatenate(parts_log) if len(parts_log) > 1 else parts_log[0]).view(np.int64)
    # recording order (chunk, then place in it), not log time: sorting by log time would hide a
    # clock that jumps back in a file whose log times are its header stamps
    chunk = np.concatenate(parts_chunk)
    record = np.concatenate(parts_rec)
    later_chunk = chunk[1:] > chunk[:-1]
    in_order = bool(np.all(later_chunk | ((chunk[1:] == chunk[:-1]) & (record[1:] > record[:-1]))))
    # already in recording order (one layout, the usual bag): no sort needed
    order = np.arange(chunk.size) if in_order else np.lexsort((record, chunk))
    identity = in_order or bool(np.all(order == np.arange(order.size)))

    def arrange(parts):
        a = np.concatenate(parts) if len(parts) > 1 else parts[0]
        return a if identity else a[order]

    return DecodedTopic(
        names=canonical,
        log_time=log_time if identity else log_time[order],
        stamp_sec=arrange(parts_sec),
        stamp_nanosec=arrange(parts_nsec),
        values={f: np.ascontiguousarray(arrange(parts_val[f]), dtype=np.float64) if f in filled
                else np.broadcast_to(np.float64(np.nan), (chunk.size, n)) for f in field_names},
        present={f: arrange(parts_present[f]) for f in field_names},
        layouts=len({g.layout.same_as() for g in groups}),
    )


def _decode_chunk(raw: RawMessages, plan: MessagePlan, groups: list[_Group],
                  singles: list[_Group], expected: int = 0) -> None:
    buf = raw.buffer
    starts, lengths = message_spans(raw)
    remaining = np.arange(starts.size)
    chunk_ids = np.full(starts.size, raw.chunk_offset, dtype=np.int64)

    def take(group: _Group, idx: np.ndarray) -> np.ndarray:
        """Decode the messages of ``idx`` that match ``group``; return the rest."""
        lay = group.layout
        fits = lengths[idx] >= lay.span
        cand = idx[fits]
        if cand.size == 0:
            return idx
        rows = _rows(buf, starts[cand], lay.span)
        ok = _same_bytes(rows, lay)
        if not ok.any():
            return idx
        sel = cand[ok]
        rows_sel = rows if ok.all() else rows[ok]
        _extract(group, rows_sel, raw.log_times[sel], chunk_ids[sel], raw.record_offsets[sel])
        matched = np.zeros(starts.size, dtype=bool)
        matched[sel] = True
        return idx[~matched[idx]]

    for g in groups:
        if remaining.size == 0:
            return
        remaining = take(g, remaining)
    while remaining.size:
        i = remaining[0]
        data = buf[starts[i]:starts[i] + lengths[i]].tobytes()
        lay = walk(data, plan)
        if len(groups) < MAX_LAYOUTS:
            # room for every expected message in the first layout (a regular bag has one)
            g = _Group(lay, _Rows(expected if not groups else remaining.size))
            groups.append(g)
            remaining = take(g, remaining)
        else:
            # Too many distinct layouts to keep as templates: decode this
            # message on its own (never matched against later messages).
            g = _Group(lay, _Rows(1))
            rows = np.frombuffer(data, dtype=np.uint8)[None, : lay.span]
            _extract(g, rows, raw.log_times[[i]], chunk_ids[[i]], raw.record_offsets[[i]])
            singles.append(g)
            remaining = remaining[1:]
