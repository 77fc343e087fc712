"""Low-level MCAP access: validation, topics, and raw message records by chunk.

The ``mcap`` library reads the summary section (schemas, channels, chunk
indexes, statistics). Message records are then located without building one
Python object per message: each chunk is read and decompressed once, and the
message index records that follow it give, per channel, the log time and the
byte offset of every message in the decompressed chunk as two ``uint64``
arrays. Files without a summary or without message indexes are walked record
by record (slower, still correct).

Consecutive chunks are decompressed one after another into one buffer and
handed on as a batch (:data:`BATCH_BYTES`), by a thread that works
:data:`READ_AHEAD` batches ahead of the decoder: the decoder's cost per call
is paid per batch, not per chunk, and zstd runs on a second core. Each
chunk is still checked on its own: its size, its message indexes, and that
no record runs past it into the next chunk of the batch.
"""

from __future__ import annotations

import struct
import warnings
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
from mcap.exceptions import McapError

from arcollide._storage import as_path
from arcollide.errors import ArcollideWarning, LogError

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_DATA_END, _OP_METADATA = 0x06, 0x07, 0x0F, 0x0C
# opcode (1) + record length (8) + channel id (2) + sequence (4) + log time (8)
# + publish time (8): the message payload starts this many bytes into the record.
MESSAGE_DATA_OFFSET = 31
_U64 = struct.Struct("<Q")
_U32 = struct.Struct("<I")
_U16 = struct.Struct("<H")
# Chunks are handed to the decoder in batches of consecutive chunks of about
# this many decompressed bytes: a rosbag2 chunk (768 KiB) holds some 1300
# messages of each of two topics, few enough that the decoder's fixed cost
# per call is a third of its time; in batches of 4 MiB the decode of the
# 10-minute bag takes 0.25 s instead of 0.34 (bench_mcap.py's bag).
BATCH_BYTES = 4 << 20
# Batches read and decompressed ahead of the decoder: two keep the reading
# thread busy while the caller decodes the batch before.
READ_AHEAD = 2
# A chunk claiming more decompressed bytes than this ratio to its compressed
# size (plus 1 MiB) is not believed before it is decompressed: no buffer is
# made for it in advance (a damaged size must not ask for terabytes).
_CREDIBLE_RATIO = 1024


@dataclass(frozen=True)
class ChannelInfo:
    """One MCAP channel: topic, message type and message count."""

    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    metadata: dict[str, str]
    message_count: int


@dataclass
class RawMessages:
    """Message records of one channel inside one decompressed chunk buffer.

    Attributes
    ----------
    buffer : ndarray of uint8
        Decompressed chunk records (or the file itself for unchunked files).
    record_offsets : ndarray of int64
        Offset of each message record in ``buffer``.
    log_times : ndarray of uint64
        MCAP log time of each message in ns.
    chunk_offset : int
        File offset of the (first) chunk, used with ``record_offsets`` to
        restore the order in which the ``mcap`` reader yields messages.
    record_limits : ndarray of int64, optional
        Where the chunk of each record ends in ``buffer`` (a batch of chunks
        shares one buffer; a record must not run into the next chunk). None:
        the end of ``buffer``.
    """

    buffer: np.ndarray
    record_offsets: np.ndarray
    log_times: np.ndarray
    chunk_offset: int
    record_limits: np.ndarray | None = None


@dataclass
class _Scan:
    channels: dict[int, ChannelInfo] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)


def _prefixed_str(buf, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError("string runs past the end of its record")
    return bytes(buf[pos:pos + n]).decode("utf-8"), pos + n



def _metadata_record(buf, pos: int) -> tuple[str, dict[str, str]]:
    """Name and string map of an MCAP metadata record whose body starts at ``pos``."""
    name, pos = _prefixed_str(buf, pos)
    (map_len,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + map_len
    meta = {}
    while pos < end:
        k, pos = _prefixed_str(buf, pos)
        v, pos = _prefixed_str(buf, pos)
        meta[k] = v
    return name, meta

def _parse_schema(buf, pos: int) -> tuple[int, str, str, bytes]:
    (sid,) = _U16.unpack_from(buf, pos)
    name, pos = _prefixed_str(buf, pos + 2)
    encoding, pos = _prefixed_str(buf, pos)
    (n,) = _U32.unpack_from(buf, pos)
    return sid, name, encoding, bytes(buf[pos + 4:pos + 4 + n])


def _parse_channel(buf, pos: int) -> tuple[int, int, str, str, dict[str, str]]:
    cid, sid = struct.unpack_from("<HH", buf, pos)
    topic, pos = _prefixed_str(buf, pos + 4)
    encoding, pos = _prefixed_str(buf, pos)
    (map_len,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + map_len
    meta: dict[str, str] = {}
    while pos < end:
        key, pos = _prefixed_str(buf, pos)
        value, pos = _prefixed_str(buf, pos)
        meta[key] = value
    return cid, sid, topic, encoding, meta


def _decompress(compression: str, data, size: int):
    """The chunk records ``data`` holds, exactly ``size`` bytes of them.

    ValueError, naming the compression, when the records do not decompress
    or come out another size.
    """
    records = _records(compression, data, size)
    if len(records) != size:
        raise ValueError(f"chunk decompressed to {len(records)} bytes, expected {size}")
    return records


def _records(compression: str, data, size: int):
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        try:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise ValueError(f"zstd chunk does not decompress: {exc}") from None
    if compression == "lz4":
        import lz4.frame

        try:
            return lz4.frame.decompress(data)
        except RuntimeError as exc:  # what lz4.frame raises for a damaged frame
            raise ValueError(f"lz4 chunk does not decompress: {exc}") from None
    raise ValueError(f"unsupported chunk compression '{compression}'")


class _BatchBuffer:
    """A zstd decompressor and one buffer it fills, batch of chunks after batch.

    Reusing the buffer saves a new allocation (and its page faults) per
    batch; what is decompressed into it lasts until its next batch.
    """

    def __init__(self) -> None:
        import zstandard

        self.decompressor = zstandard.ZstdDecompressor()
        self.buffer = np.empty(0, dtype=np.uint8)
        self.error = zstandard.ZstdError

    def reserve(self, size: int) -> np.ndarray:
        """The first ``size`` bytes of the buffer, grown when short (its contents lost)."""
        if self.buffer.size < size:
            self.buffer = np.empty(size, dtype=np.uint8)
        return self.buffer[:size]

    def decompress_into(self, data, out: np.ndarray) -> None:
        """Decompress the zstd frame ``data`` into ``out``, which it must fill exactly.

        ValueError when the frame holds fewer or more bytes, or does not decompress.
        """
        size = out.size
        try:
            reader = self.decompressor.stream_reader(data)
            view = memoryview(out)
            got = 0
            while got < size:
                k = reader.readinto(view[got:])
                if k == 0:
                    raise ValueError(f"chunk decompressed to {got} bytes, expected {size}")
                got += k
            if reader.read(1):
                raise ValueError(f"chunk decompressed to more than the {size} bytes expected")
        except self.error as exc:
            raise ValueError(f"zstd chunk does not decompress: {exc}") from None


def _chunk_payload(raw, pos: int = 0):
    """Compression, compressed records (a slice of ``raw``), decompressed size (bytes), and
    start and end log times (ns) of the Chunk record at ``raw[pos]``."""
    if raw[pos] != _OP_CHUNK:
        raise ValueError(f"expected a chunk record, found opcode {raw[pos]:#x}")
    start, end, usize, _crc = struct.unpack_from("<QQQI", raw, pos + 9)
    compression, p = _prefixed_str(raw, pos + 9 + 28)
    (n,) = _U64.unpack_from(raw, p)
    p += 8
    if p + n > len(raw):
        raise ValueError("chunk is cut short")
    return compression, raw[p:p + n], usize, start, end


def _parse_chunk(raw, pos: int = 0) -> tuple[bytes, int, int]:
    """Decompressed records of the Chunk record at ``raw[pos]``; also its start/end times."""
    compression, data, usize, start, end = _chunk_payload(raw, pos)
    return _decompress(compression, data, usize), start, end


class _Payload(NamedTuple):
    """One chunk as read, before it goes into its batch's buffer."""

    raw: bytes
    """The chunk record and the message index records after it."""
    data: memoryview
    """The compressed records (a view into ``raw``)."""
    size: int
    """Their decompressed size, bytes."""
    records: bytes | memoryview | None
    """The records already decompressed where they are not zstd or their size is not
    credible; None: zstd, decompressed straight into the batch buffer."""


def _batches(chunks):
    """Consecutive chunk indexes grouped to about ``BATCH_BYTES`` decompressed (by the summary's sizes)."""
    batch, total = [], 0
    for ci in chunks:
        size = int(ci.uncompressed_size)
        if batch and total + size > BATCH_BYTES:
            yield batch
            batch, total = [], 0
        batch.append(ci)
        total += size
    if batch:
        yield batch


# What reading a damaged summary section raises: the mcap library's own errors, and the
# struct/decoding errors of records cut or overwritten.
_SUMMARY_ERRORS = (McapError, ValueError, struct.error, IndexError, KeyError, EOFError)


class McapFile:
    """An MCAP file opened for reading joint logs.

    Parameters
    ----------
    path : Path or RemotePath
        The ``.mcap`` file, local or behind a URL (read through its
        ``open()``: the summary, then chunk by chunk, never copied whole).

    Raises
    ------
    LogError
        Missing file, not an MCAP file (bad magic), truncated (no footer), or
        an unreadable summary section; always naming the file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = as_path(path)
        if not self.path.is_file():
            raise LogError(f"No such file: {self.path}")
        self.size = self.path.stat().st_size
        with self.path.open("rb") as fh:
            head = fh.read(len(MAGIC))
            if head != MAGIC:
                raise LogError(f"{self.path}: not an MCAP file (bad magic bytes at the start)")
            fh.seek(max(0, self.size - len(MAGIC)))
            tail = fh.read(len(MAGIC))
        if self.size < 2 * len(MAGIC) + 9 + 20 or tail != MAGIC:
            raise LogError(
                f"{self.path}: MCAP file is truncated (it ends without the footer, "
                f"{self.size} bytes; the recording was cut off - `mcap recover` can salvage "
                f"the complete chunks)"
            )
        self._summary = None
        self._scan: _Scan | None = None
        self.channels: dict[int, ChannelInfo] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        summary_error = None
        try:
            self._load_summary()
        except _SUMMARY_ERRORS as exc:
            # the data section alone holds every record a log needs; the summary only indexes it
            summary_error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
            self._summary = None
            self.channels, self.metadata = {}, {}
        if self._summary is None or not self._summary.chunk_indexes:
            self._linear_scan()  # a damaged data section is one LogError; a warning before it would repeat it
        if summary_error is not None:
            warnings.warn(f"{self.path}: the MCAP summary cannot be read ({summary_error}); "
                          "read the whole file record by record instead (slower)", ArcollideWarning, stacklevel=2)

    # -- summary ----------------------------------------------------------------
    def _load_summary(self) -> None:
        from mcap.reader import SeekingReader

        with self.path.open("rb") as fh:
            reader = SeekingReader(fh)
            summary = reader.get_summary()
            if summary is None:
                return
            metadata = {}
            for index in summary.metadata_indexes:
                fh.seek(index.offset)
                raw = fh.read(index.length)
                if raw and raw[0] == _OP_METADATA:
                    name, meta = _metadata_record(raw, 9)
                    metadata[name] = meta
        counts = dict(summary.statistics.channel_message_counts) if summary.statistics else None
        if counts is None and summary.chunk_indexes:
            # No statistics record: message counts come from the message indexes.
            counts = self._count_from_indexes(summary)
        self._summary = summary
        self.metadata = metadata
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            self.channels[cid] = ChannelInfo(
                id=cid, topic=ch.topic, message_encoding=ch.message_encoding,
                schema_name=schema.name if schema else "",
                schema_encoding=schema.encoding if schema else "",
                schema_data=bytes(schema.data) if schema else b"",
                metadata=dict(ch.metadata), message_count=int((counts or {}).get(cid, 0)),
            )

    def _count_from_indexes(self, summary) -> dict[int, int]:
        counts: dict[int, int] = {}
        with self.path.open("rb") as fh:
            for ci in summary.chunk_indexes:
                for cid, off in ci.message_index_offsets.items():
                    fh.seek(off + 9 + 2)
                    (n,) = _U32.unpack(fh.read(4))
                    counts[cid] = counts.get(cid, 0) + n // 16
        return counts

    # -- linear scan (no summary) ---------------------------------------------
    def _linear_scan(self) -> None:
        """Read channels, schemas and message positions by walking every record."""
        data = self.path.read_bytes()
        schemas: dict[int, tuple[str, str, bytes]] = {}
        channels: dict[int, tuple[int, str, str, dict[str, str]]] = {}
        counts: dict[int, int] = {}
        per_buffer: list[tuple[bytes, int, dict[int, list[tuple[int, int]]]]] = []

        def walk(buf: bytes, base: int, top: bool) -> None:
            pos = len(MAGIC) if top else 0
            end = len(buf) - (len(MAGIC) if top else 0)
            found: dict[int, list[tuple[int, int]]] = {}
            while pos + 9 <= end:
                op = buf[pos]
                (length,) = _U64.unpack_from(buf, pos + 1)
                body = pos + 9
                if body + length > end:
                    raise LogError(f"{self.path}: MCAP record at byte {base + pos} runs past the end "
                                   f"of the file (truncated or corrupt)")
                if op == _OP_SCHEMA:
                    sid, name, enc, sdata = _parse_schema(buf, body)
                    schemas[sid] = (name, enc, sdata)
                elif op == _OP_CHANNEL:
                    cid, sid, topic, enc, meta = _parse_channel(buf, body)
                    channels[cid] = (sid, topic, enc, meta)
                elif op == _OP_MESSAGE:
                    cid, _seq, log_time = struct.unpack_from("<HIQ", buf, body)
                    found.setdefault(cid, []).append((log_time, pos))
                    counts[cid] = counts.get(cid, 0) + 1
                elif op == _OP_CHUNK and top:
                    records, _s, _e = _parse_chunk(buf, pos)
                    walk(records, base + pos, top=False)
                elif op == _OP_METADATA and top:
                    name, meta = _metadata_record(buf, body)
                    self.metadata[name] = meta
                elif op in (_OP_DATA_END, _OP_FOOTER) and top:
                    break  # past the data section: the summary repeats what was read, or is damaged
                pos = body + length
            if found:
                per_buffer.append((buf, base, found))

        try:
            walk(data, 0, top=True)
        except LogError:
            raise
        except (ValueError, struct.error, IndexError) as exc:
            raise LogError(f"{self.path}: corrupt MCAP data ({exc})") from None
        for cid, (sid, topic, enc, meta) in channels.items():
            name, senc, sdata = schemas.get(sid, ("", "", b""))
            self.channels[cid] = ChannelInfo(
                id=cid, topic=topic, message_encoding=enc, schema_name=name,
                schema_encoding=senc, schema_data=sdata, metadata=meta,
                message_count=counts.get(cid, 0),
            )
        self._scan = _Scan()
        self._linear_buffers = per_buffer

    # -- public ---------------------------------------------------------------
    def channels_on(self, topic: str) -> list[ChannelInfo]:
        """Channels publishing ``topic`` (normally one)."""
        return [c for c in self.channels.values() if c.topic == topic]

    def topic_list(self) -> list[str]:
        """Topics in the file, sorted."""
        return sorted({c.topic for c in self.channels.values()})

    def iter_raw(self, channel_ids: set[int]):
        """Yield ``{channel_id: RawMessages}`` per chunk, for the given channels.

        A chunk's buffer is reused for the next chunk: copy what is kept of it
        before asking for the next one.

        Raises
        ------
        LogError
            If a chunk or its message index cannot be read.
        """
        if self._summary is None or not self._summary.chunk_indexes:
            for buf, base, found in self._linear_buffers:
                arr = np.frombuffer(buf, dtype=np.uint8)
                out = {}
                for cid, items in found.items():
                    if cid in channel_ids:
                        lt = np.array([i[0] for i in items], dtype=np.uint64)
                        off = np.array([i[1] for i in items], dtype=np.int64)
                        out[cid] = RawMessages(arr, off, lt, base)
                if out:
                    yield out
            return
        chunks = [
            ci for ci in sorted(self._summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
            if not ci.message_index_offsets or channel_ids & set(ci.message_index_offsets)
        ]
        yield from self._read_ahead(list(_batches(chunks)), channel_ids)

    def _read_ahead(self, batches, channel_ids: set[int]):
        """The batches of chunks read and decompressed by one thread, ``READ_AHEAD`` batches ahead.

        zstd and the file read release the GIL, so on a second core they run
        while the caller decodes the batch before (``bench_mcap.py``). One
        file handle, used only by that thread; one buffer per batch in flight
        plus the caller's.
        """
        from concurrent.futures import ThreadPoolExecutor

        buffers = [_BatchBuffer() for _ in range(READ_AHEAD + 1)]
        with self.path.open("rb") as fh, ThreadPoolExecutor(1, thread_name_prefix="mcap-read") as pool:
            pending: deque = deque()
            try:
                for i, batch in enumerate(batches):
                    pending.append(pool.submit(self._read_batch, fh, batch, channel_ids,
                                               buffers[i % len(buffers)]))
                    if len(pending) > READ_AHEAD:
                        out = pending.popleft().result()
                        if out:
                            yield out
                while pending:
                    out = pending.popleft().result()
                    if out:
                        yield out
            finally:
                # a caller that stops early (an error, a generator closed) leaves nothing running
                for fut in pending:
                    fut.cancel()

    def _corrupt(self, ci, exc) -> LogError:
        return LogError(f"{self.path}: corrupt MCAP chunk at byte {ci.chunk_start_offset} ({exc})")

    def _read_batch(self, fh, batch, channel_ids: set[int], into: _BatchBuffer) -> dict[int, RawMessages]:
        """The messages on ``channel_ids`` of the consecutive chunks ``batch``, in one buffer of ``into``.

        Each chunk is checked on its own (sizes, message indexes, records
        inside their chunk) and a failure names it.
        """
        loaded: list[_Payload] = []
        for ci in batch:
            try:
                loaded.append(self._read_payload(fh, ci))
            except (ValueError, struct.error, IndexError) as exc:
                raise self._corrupt(ci, exc) from None
        buf = into.reserve(sum(pl.size for pl in loaded))
        at = 0
        parts: dict[int, list[tuple[np.ndarray, np.ndarray, int]]] = {}
        for ci, pl in zip(batch, loaded):
            view = buf[at:at + pl.size]
            try:
                if pl.records is None:
                    into.decompress_into(pl.data, view)
                else:
                    view[:] = np.frombuffer(pl.records, dtype=np.uint8)
                found = self._chunk_messages(pl.raw, ci, view, channel_ids)
            except (ValueError, struct.error, IndexError) as exc:
                raise self._corrupt(ci, exc) from None
            for cid, (offsets, log_times) in found.items():
                parts.setdefault(cid, []).append((offsets + at, log_times, at + pl.size))
            at += pl.size
        out: dict[int, RawMessages] = {}
        for cid, pieces in parts.items():
            offsets = np.concatenate([o for o, _t, _e in pieces])
            log_times = np.concatenate([t for _o, t, _e in pieces])
            limits = np.repeat(np.array([e for _o, _t, e in pieces], dtype=np.int64),
                               [o.size for o, _t, _e in pieces])
            out[cid] = RawMessages(buf, offsets, log_times, batch[0].chunk_start_offset, limits)
        return out

    def _read_payload(self, fh, ci) -> _Payload:
        """Chunk ``ci`` read from ``fh``, with its message indexes (see :class:`_Payload`)."""
        fh.seek(ci.chunk_start_offset)
        raw = fh.read(ci.chunk_length + ci.message_index_length)
        if len(raw) < ci.chunk_length:
            raise LogError(f"{self.path}: MCAP file is truncated inside the chunk at byte "
                           f"{ci.chunk_start_offset}")
        # a view, not a copy, of the chunk record (a bytes slice copies)
        compression, data, usize, _s, _e = _chunk_payload(memoryview(raw)[:ci.chunk_length])
        records = None
        if compression != "zstd" or usize > _CREDIBLE_RATIO * len(data) + (1 << 20):
            records = _decompress(compression, data, usize)
        return _Payload(raw, data, usize, records)

    def _chunk_messages(self, raw, ci, records: np.ndarray, channel_ids: set[int]):
        """Per channel of ``channel_ids``: record offsets in ``records`` (int64) and log times
        (uint64, ns) of chunk ``ci``'s messages, from its message indexes or, without them, by walking it."""
        out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        if ci.message_index_offsets:
            for cid, off in ci.message_index_offsets.items():
                if cid not in channel_ids:
                    continue
                p = off - ci.chunk_start_offset
                if not ci.chunk_length <= p < len(raw) - 15 or raw[p] != _OP_MESSAGE_INDEX:
                    raise ValueError("message index offset does not point at a message index")
                (n,) = _U32.unpack_from(raw, p + 9 + 2)
                pairs = np.frombuffer(raw, dtype="<u8", count=n // 8, offset=p + 9 + 2 + 4)
                pairs = pairs.reshape(-1, 2)
                offsets = pairs[:, 1].astype(np.int64)
                if offsets.size and (offsets.max() + MESSAGE_DATA_OFFSET > records.size or offsets.min() < 0):
                    raise ValueError("message index points outside its chunk")
                out[cid] = (offsets, pairs[:, 0].astype(np.uint64))
            return out
        # No message index: walk the chunk's records.
        found: dict[int, list[tuple[int, int]]] = {}
        data = memoryview(records)
        pos, end = 0, len(data)
        while pos + 9 <= end:
            op = data[pos]
            (length,) = _U64.unpack_from(data, pos + 1)
            if op == _OP_MESSAGE:
                cid, _seq, log_time = struct.unpack_from("<HIQ", data, pos + 9)
                if cid in channel_ids:
                    found.setdefault(cid, []).append((log_time, pos))
            pos += 9 + length
        for cid, items in found.items():
            out[cid] = (np.array([i[1] for i in items], dtype=np.int64),
                        np.array([i[0] for i in items], dtype=np.uint64))
        return out


def message_spans(raw: RawMessages) -> tuple[np.ndarray, np.ndarray]:
    """Payload offset and length (bytes) of each message record in ``raw.buffer``.

    Raises
    ------
    ValueError
        If an offset does not point at a message record of consistent length.
    """
    buf, off = raw.buffer, raw.record_offsets
    if off.size == 0:
        return off, off
    steps = np.diff(off)
    if steps.size and steps[0] > 0 and off[-1] + 9 <= buf.size and np.all(steps == steps[0]):
        # evenly spaced records (one message size per channel, the usual bag):
        # a strided view of the record heads instead of gathering them byte by byte
        head = np.lib.stride_tricks.as_strided(buf[off[0]:], shape=(off.size, 9),
                                               strides=(int(steps[0]), 1), writeable=False)
    else:
        head = buf[off[:, None] + np.arange(9)]
    if np.any(head[:, 0] != _OP_MESSAGE):
        raise ValueError("message index points at something that is not a message record")
    lengths = np.ascontiguousarray(head[:, 1:]).view("<u8").ravel().astype(np.int64)
    data_len = lengths - (MESSAGE_DATA_OFFSET - 9)
    limit = buf.size if raw.record_limits is None else raw.record_limits
    if np.any(data_len < 0) or np.any(off + 9 + lengths > limit):
        raise ValueError("message record runs past the end of its chunk")
    return off + MESSAGE_DATA_OFFSET, data_len


__all__ = ["ChannelInfo", "McapFile", "RawMessages", "message_spans", "MAGIC"]
