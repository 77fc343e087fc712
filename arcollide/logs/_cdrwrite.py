"""Vectorized CDR encoding of the two message types arcollide writes.

Why hand-written: ``mcap_ros2``'s writer encodes one Python dict per message
and a Python float per value, 7.3 s for one minute of a 1 kHz six-joint log
with its target (the reader takes 0.24 s), and it registers channels only
through private attributes, so rosbag2's channel metadata could not be set
through it. Every message of a log has the same layout (the joint names are
fixed, each array has one value per joint or none, the frame id is empty), so
the bytes of one *template* message are built once and the stamps and
float64 values of a block of messages are written into an (M, L) byte array
by numpy slicing. Tests compare the bytes with ``mcap_ros2``'s encoder and
the decoded values with its decoder.

CDR as ``mcap_ros2`` and rmw_fastrtps write it (XCDR1, little endian): the
encapsulation header ``00 01 00 00``, then the fields in order, each
primitive aligned to its size relative to the byte after the header; a
string is a ``uint32`` length counting the NUL terminator, then the bytes; a
sequence is a ``uint32`` count, then the elements, ``float64`` elements
aligned to 8 only when the sequence is not empty (the decoder in
:mod:`arcollide.logs._cdr` reads the same rules).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

_HEADER = b"\x00\x01\x00\x00"
_POINT_FIELDS = ("positions", "velocities", "accelerations", "effort")
# The six MultiDOFJointTrajectoryPoint fields of a controller state; arcollide's arms have none.
_MULTI_DOF_POINTS = ("reference", "feedback", "error", "output", "desired", "actual")


@dataclass(frozen=True)
class Template:
    """The bytes of one message and where its variable parts go.

    Attributes
    ----------
    data : ndarray of uint8, shape (L,)
        The whole message with zero stamps and values.
    stamp : int
        Byte offset of ``header.stamp`` (int32 sec, uint32 nanosec).
    fields : dict
        Field name (``position``, ``reference.velocities``, ...) ->
        (byte offset, number of float64 values).
    """

    data: np.ndarray
    stamp: int
    fields: dict[str, tuple[int, int]]


class _Builder:
    """Appends CDR fields with zero values and records the offsets of the variable ones."""

    def __init__(self) -> None:
        self.body = bytearray()
        self.fields: dict[str, tuple[int, int]] = {}

    def _align(self, n: int) -> None:
        self.body += b"\0" * (-len(self.body) % n)

    def _offset(self) -> int:
        return len(_HEADER) + len(self.body)

    def u32(self, value: int) -> None:
        self._align(4)
        self.body += struct.pack("<I", value)

    def time(self) -> int:
        """A ``builtin_interfaces/Time`` or ``Duration`` of zero; returns its offset."""
        self._align(4)
        off = self._offset()
        self.body += bytes(8)
        return off

    def string(self, text: str) -> None:
        raw = text.encode("utf-8")
        self.u32(len(raw) + 1)
        self.body += raw + b"\0"

    def strings(self, texts: Sequence[str]) -> None:
        self.u32(len(texts))
        for text in texts:
            self.string(text)

    def doubles(self, name: str | None, count: int) -> None:
        self.u32(count)
        if count:
            self._align(8)
            if name is not None:
                self.fields[name] = (self._offset(), count)
            self.body += bytes(8 * count)

    def template(self, stamp: int) -> Template:
        data = np.frombuffer(_HEADER + bytes(self.body), dtype=np.uint8).copy()
        data.setflags(write=False)
        return Template(data, stamp, dict(self.fields))


def joint_state_template(names: Sequence[str], counts: Mapping[str, int]) -> Template:
    """``sensor_msgs/msg/JointState`` with an empty frame id.

    Parameters
    ----------
    names : sequence of str
        Joint names.
    counts : mapping
        ``position``, ``velocity``, ``effort`` -> number of values (the joint
        count, or 0 for an empty field).
    """
    b = _Builder()
    stamp = b.time()
    b.string("")
    b.strings(names)
    for key in ("position", "velocity", "effort"):
        b.doubles(key, counts.get(key, 0))
    return b.template(stamp)


def controller_state_template(names: Sequence[str], counts: Mapping[str, int]) -> Template:
    """``control_msgs/msg/JointTrajectoryControllerState`` (Humble) with an empty frame id.

    Parameters
    ----------
    names : sequence of str
        Joint names.
    counts : mapping
        ``<point>.<field>`` (``reference.positions``, ``feedback.velocities``,
        ...) -> number of values; fields not named are empty. Accelerations,
        effort and every ``time_from_start`` are empty or zero, and the
        multi-DOF part is empty.
    """
    b = _Builder()
    stamp = b.time()
    b.string("")
    b.strings(names)
    for point in ("reference", "feedback", "error", "output", "desired", "actual"):
        for field in _POINT_FIELDS:
            key = f"{point}.{field}"
            b.doubles(key, counts.get(key, 0))
        b.time()  # time_from_start
    b.strings(())  # multi_dof_joint_names
    for _ in _MULTI_DOF_POINTS:
        b.u32(0)  # transforms
        b.u32(0)  # velocities
        b.u32(0)  # accelerations
        b.time()  # time_from_start
    return b.template(stamp)


def encode(template: Template, stamp_ns: np.ndarray, values: Mapping[str, np.ndarray]) -> np.ndarray:
    """The messages of a block, one row of bytes each.

    Parameters
    ----------
    template : Template
        Layout of every message of the block.
    stamp_ns : ndarray of int64, shape (M,)
        ``header.stamp`` in ns, >= 0 and below 2^31 s.
    values : mapping
        Each template field -> float64 array (M, k).

    Returns
    -------
    ndarray of uint8, shape (M, L)
    """
    m = stamp_ns.size
    rows = np.repeat(template.data[None, :], m, axis=0)
    stamps = np.empty((m, 2), dtype="<u4")
    stamps[:, 0] = stamp_ns // 1_000_000_000  # int32 sec, non-negative: same bits as uint32
    stamps[:, 1] = stamp_ns % 1_000_000_000
    rows[:, template.stamp:template.stamp + 8] = stamps.view(np.uint8).reshape(m, 8)
    for key, (off, k) in template.fields.items():
        block = np.ascontiguousarray(values[key], dtype="<f8").reshape(m, k)
        rows[:, off:off + 8 * k] = block.view(np.uint8).reshape(m, 8 * k)
    return rows
