"""ROS 2 bags in MCAP storage: fast reader and deterministic writer.

Reading
-------
State comes from a ``sensor_msgs/msg/JointState`` topic (default
``/joint_states``), target from a ``sensor_msgs/msg/JointState`` topic
(default ``/joint_commands``: ``velocity`` is the target velocity,
``position`` the target position) or a
``control_msgs/msg/JointTrajectoryControllerState`` topic (its ``reference``,
or ``desired`` where ``reference`` is empty or absent, as older
joint_trajectory_controller versions publish it).

* Sample time: ``header.stamp``; a message whose stamp is exactly zero (a
  publisher that never set it) uses its MCAP log time instead.
* Messages are taken in recording order (their order in the file, counted
  from 1 in messages), not sorted by log time. Stamps that go backwards in
  that order, or a stamp repeated with other data, are an error; a message
  repeated with its stamp and data is dropped and counted in
  ``metadata["duplicate_stamps_dropped"]`` (:mod:`arcollide.logs.timeorder`).
* Empty ``velocity`` in every message: velocity is differentiated from
  position (see :func:`arcollide.logs.derivative.differentiate`), recorded as
  ``metadata["velocity_source"] = "differentiated"``.
* Target on its own clock: each target joint signal is linearly interpolated
  at the state sample times; before the first and after the last target
  sample the first/last target value is held
  (``metadata["target_alignment"]``).

Writing
-------
:func:`write_mcap` writes what ``ros2 bag record -s mcap`` writes: profile
``ros2``, schema encoding ``ros2msg`` with rosbag2's concatenated definition,
message encoding ``cdr``, zstd chunks with message indexes and a summary,
channel metadata ``offered_qos_profiles``, and a ``rosbag2`` metadata record
with the bag's ``serialized_metadata``. Log times are the stamps (no wall
clock anywhere), so the same log always gives the same bytes.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from arcollide._fileio import atomic_path
from arcollide._storage import as_path
from arcollide.errors import LogError
from arcollide.logs import _cdrwrite, msgdefs
from arcollide.logs._cdr import CdrFormatError, DecodedTopic, TopicDecoder, plan_for
from arcollide.logs._mcapfile import ChannelInfo, McapFile
from arcollide.logs.derivative import DEFAULT_CUTOFF_HZ, differentiate
from arcollide.logs.jointlog import JointLog
from arcollide.logs.timeorder import check_time_order

DEFAULT_STATE_TOPIC = "/joint_states"
DEFAULT_TARGET_TOPIC = "/joint_commands"
JOINT_STATE_TYPES = ("sensor_msgs/msg/JointState", "sensor_msgs/JointState")
JTC_STATE_TYPES = (
    "control_msgs/msg/JointTrajectoryControllerState",
    "control_msgs/JointTrajectoryControllerState",
)

# What rosbag2 (Humble) stores as a channel's offered QoS: reliable,
# volatile, keep-last, infinite deadline/lifespan/lease.
_QOS_YAML = (
    "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n"
    "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  avoid_ros_namespace_conventions: false"
)


# -- reading ---------------------------------------------------------------------

def _type_ok(ch: ChannelInfo, types: Sequence[str]) -> bool:
    return ch.schema_name in types and ch.message_encoding == "cdr"


def _describe(ch: ChannelInfo) -> str:
    kind = ch.schema_name or "<no schema>"
    if ch.message_encoding != "cdr":
        kind += f" ({ch.message_encoding} encoded)"
    return kind


def _topic_channels(f: McapFile, topic: str, types: Sequence[str], role: str) -> list[ChannelInfo]:
    chans = f.channels_on(topic)
    if not chans:
        topics = f.topic_list()
        there = ", ".join(topics) if topics else "none (the recording is empty)"
        raise LogError(f"{f.path}: {role} topic {topic} is not in the file; topics there: {there}")
    good = [c for c in chans if _type_ok(c, types)]
    if not good:
        found = ", ".join(sorted({_describe(c) for c in chans}))
        want = " or ".join(t for t in types if "/msg/" in t)
        raise LogError(f"{f.path}: {role} topic {topic} has type {found}, expected {want} (cdr)")
    return good


def _plan(f: McapFile, ch: ChannelInfo):
    try:
        text = ch.schema_data.decode("utf-8") if ch.schema_encoding == "ros2msg" else ""
        return plan_for(ch.schema_name, text)
    except (CdrFormatError, UnicodeDecodeError) as exc:
        raise LogError(f"{f.path}: {ch.topic}: {exc}") from None


def _expected(f: McapFile, chans: Sequence[ChannelInfo]) -> int:
    """Messages the file's statistics count on ``chans``, as room for the decoder to make at once.

    Capped at one message per 16 bytes of the file (a message's stamps alone
    take more, compressed): a damaged count must not ask for terabytes.
    """
    return min(sum(c.message_count for c in chans), f.size // 16)


def _stamps_ns(dec: DecodedTopic) -> np.ndarray:
    ns = dec.stamp_sec * 1_000_000_000 + dec.stamp_nanosec
    unset = (dec.stamp_sec == 0) & (dec.stamp_nanosec == 0)
    return np.where(unset, dec.log_time, ns)


def _time_order(path: Path, topic: str, dec: DecodedTopic, t_ns: np.ndarray) -> np.ndarray:
    """Mask of the messages to keep: repeats dropped, damage raised (:mod:`arcollide.logs.timeorder`)."""
    return check_time_order(
        t_ns, list(dec.values.values()), f"{path}: {topic}",
        lambda i: f"message {i + 1}",
    )


def _match_joints(path: Path, where: str, names: Sequence[str], wanted: Sequence[str]) -> list[int]:
    missing = [n for n in wanted if n not in names]
    if missing:
        extra = [n for n in names if n not in wanted]
        raise LogError(
            f"{path}: joint names on {where} do not match the robot model: missing {missing}"
            + (f", not in the model {extra}" if extra else "")
        )
    return [list(names).index(n) for n in wanted]


def _require_all(path: Path, topic: str, dec: DecodedTopic, name: str) -> str:
    """'all', 'none' or raise when only some messages fill field ``name``."""
    present = dec.present[name]
    if present.all():
        return "all"
    if not present.any():
        return "none"
    i = int(np.argmin(present))
    raise LogError(f"{path}: {topic}: {name} is empty in message {i} but not in others")


def resolve_target_topic(f: McapFile, target_topic: str | None) -> str | None:
    """Target topic to read: the given one, the default, or the only controller state.

    ``None`` asks for the default: ``/joint_commands`` if present, else the one
    ``JointTrajectoryControllerState`` topic if there is exactly one, else no
    target.
    """
    if target_topic is not None:
        return target_topic
    if f.channels_on(DEFAULT_TARGET_TOPIC):
        return DEFAULT_TARGET_TOPIC
    jtc = sorted({c.topic for c in f.channels.values() if _type_ok(c, JTC_STATE_TYPES)})
    return jtc[0] if len(jtc) == 1 else None


def read_mcap(
    path: str | Path,
    state_topic: str | None = None,
    target_topic: str | None = None,
    joints: Sequence[str] | None = None,
    velocity_cutoff_hz: float = DEFAULT_CUTOFF_HZ,
) -> JointLog:
    """Read joint state and target from a ROS 2 MCAP bag.

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file.
    state_topic : str, optional
        ``sensor_msgs/msg/JointState`` topic; default ``/joint_states``.
    target_topic : str, optional
        Target topic (JointState or JointTrajectoryControllerState). Given
        explicitly it must exist; ``None`` takes the default if there is one
        (see :func:`resolve_target_topic`).
    joints : sequence of str, optional
        Joint names wanted, in order (the robot model's). Joints of the file
        not listed are dropped and named in ``metadata["extra_joints"]``.
    velocity_cutoff_hz : float
        Low-pass cutoff in Hz used when velocity must be differentiated.

    Returns
    -------
    JointLog
        t [s] (the bag's own clock), q [rad], dq [rad/s], tau [N m] (the
        ``effort`` field as recorded), dq_ref [rad/s] and q_ref [rad] when the
        target has them.

    Raises
    ------
    LogError
        Missing/invalid/truncated file, absent topic (listing the topics
        present), wrong message type, joints not matching ``joints``, empty
        topic, time going backwards, or NaN/Inf values; one line naming the file.
    """
    path = as_path(path)
    state_topic = state_topic or DEFAULT_STATE_TOPIC
    f = McapFile(path)
    state_chans = _topic_channels(f, state_topic, JOINT_STATE_TYPES, "state")
    target = resolve_target_topic(f, target_topic)
    target_chans: list[ChannelInfo] = []
    if target is not None:
        if target == state_topic:
            raise LogError(f"{path}: target topic {target} is the state topic")
        target_chans = _topic_channels(f, target, JOINT_STATE_TYPES + JTC_STATE_TYPES, "target")
        kinds = {c.schema_name.replace("/msg/", "/") for c in target_chans}
        if len(kinds) > 1:
            raise LogError(f"{path}: target topic {target} mixes message types {sorted(kinds)}")

    state_dec = TopicDecoder(_plan(f, state_chans[0]), _expected(f, state_chans))
    target_dec = TopicDecoder(_plan(f, target_chans[0]), _expected(f, target_chans)) if target_chans else None
    state_ids = {c.id for c in state_chans}
    target_ids = {c.id for c in target_chans}
    try:
        for chunk in f.iter_raw(state_ids | target_ids):
            for cid, raw in chunk.items():
                if cid in state_ids:
                    state_dec.feed(raw)
                elif target_dec is not None:
                    target_dec.feed(raw)
        state = state_dec.finish()
    except CdrFormatError as exc:
        raise LogError(f"{path}: cannot decode {state_topic} or {target}: {exc}") from None
    except (ValueError, IndexError) as exc:
        raise LogError(f"{path}: corrupt message data ({exc})") from None
    if state.n_messages == 0:
        raise LogError(f"{path}: state topic {state_topic} has no messages (empty log)")

    names = list(state.names)
    if not names:
        raise LogError(f"{path}: messages on {state_topic} name no joints")
    cols = list(range(len(names))) if joints is None else _match_joints(path, state_topic, names, joints)
    out_names = [names[c] for c in cols]
    if _require_all(path, state_topic, state, "position") != "all":
        raise LogError(f"{path}: {state_topic}: position is empty")
    if _require_all(path, state_topic, state, "effort") != "all":
        raise LogError(f"{path}: {state_topic}: effort is empty; arcollide needs the motor torque")
    velocity_kind = _require_all(path, state_topic, state, "velocity")

    t_ns = _stamps_ns(state)
    keep = _time_order(path, state_topic, state, t_ns)
    dropped = int((~keep).sum())

    def pick(a: np.ndarray) -> np.ndarray:
        a = a if cols == list(range(len(names))) else a[:, cols]
        return a if dropped == 0 else a[keep]

    t_ns = t_ns[keep]
    t = t_ns / 1e9
    q = pick(state.values["position"])
    tau = pick(state.values["effort"])
    meta: dict = {
        "format": "mcap",
        "state_topic": state_topic,
        "state_messages": state.n_messages,
        "file_joint_names": names,
        "duplicate_stamps_dropped": dropped,
        "topics": [
            {"topic": c.topic, "type": c.schema_name, "encoding": c.message_encoding,
             "messages": c.message_count}
            for c in sorted(f.channels.values(), key=lambda c: (c.topic, c.id))
        ],
        "decoder_layouts": state.layouts,
    }
    if joints is not None:
        meta["extra_joints"] = [n for n in names if n not in out_names]
    _check_finite(path, state_topic, t, {"position": q, "effort": tau}, out_names)
    if velocity_kind == "all":
        dq = pick(state.values["velocity"])
        _check_finite(path, state_topic, t, {"velocity": dq}, out_names)
        meta["velocity_source"] = "recorded"
    else:
        dq, how = differentiate(t, q, cutoff_hz=velocity_cutoff_hz)
        meta["velocity_source"] = "differentiated"
        meta["velocity_filter"] = how

    dq_ref = q_ref = None
    meta["target_has_velocity"] = meta["target_has_position"] = False
    if target_dec is not None:
        try:
            tdec = target_dec.finish()
        except CdrFormatError as exc:
            raise LogError(f"{path}: cannot decode {target}: {exc}") from None
        meta["target_topic"] = target
        meta["target_type"] = target_chans[0].schema_name
        meta["target_messages"] = tdec.n_messages
        if tdec.n_messages == 0:
            if target_topic is not None:
                raise LogError(f"{path}: target topic {target} has no messages")
            meta["target_topic"] = None
        else:
            dq_ref, q_ref = _target(path, target, tdec, out_names, t_ns, meta)
    else:
        meta["target_topic"] = None
    try:
        return JointLog(t=t, q=q, dq=dq, tau=tau, joint_names=tuple(out_names), dq_ref=dq_ref,
                        q_ref=q_ref, source=path, metadata=meta)
    except LogError as exc:
        raise LogError(str(exc)) from None


def _check_finite(path: Path, topic: str, t: np.ndarray, arrays: dict, names: Sequence[str]) -> None:
    for key, arr in arrays.items():
        # a sum is finite exactly when every value is: look closer only when it is not
        if np.isfinite(arr.sum()):
            continue
        bad = ~np.isfinite(arr)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise LogError(
                f"{path}: {topic}: {key} of joint {names[j]} is {arr[i, j]} at t={t[i]:.6f} s "
                f"(sample {i}); {int(bad.sum())} non-finite values in all"
            )


def _target(path: Path, topic: str, dec: DecodedTopic, names: Sequence[str], t_ns: np.ndarray,
            meta: dict) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Target velocity and position aligned to the state stamps ``t_ns``."""
    if "position" in dec.values:  # JointState target
        pos_key, vel_key = "position", "velocity"
        pos, vel = dec.values["position"], dec.values["velocity"]
        pos_present, vel_present = dec.present["position"], dec.present["velocity"]
    else:  # JointTrajectoryControllerState: reference, else desired
        ref = "reference" if "reference.positions" in dec.values else None
        des = "desired" if "desired.positions" in dec.values else None
        pos_key, vel_key = "reference.positions", "reference.velocities"

        def choose(kind: str):
            a_key = f"{ref}.{kind}" if ref else None
            b_key = f"{des}.{kind}" if des else None
            if a_key and b_key:
                use_a = dec.present[a_key]
                vals = np.where(use_a[:, None], dec.values[a_key], dec.values[b_key])
                return vals, use_a | dec.present[b_key]
            key = a_key or b_key
            return dec.values[key], dec.present[key]

        pos, pos_present = choose("positions")
        vel, vel_present = choose("velocities")
    cols = _match_joints(path, topic, dec.names, names)
    tt_ns = _stamps_ns(dec)
    keep = _time_order(path, topic, dec, tt_ns)
    all_kept = bool(keep.all())
    tt = tt_ns if all_kept else tt_ns[keep]
    out = []
    for vals, present, key in ((vel, vel_present, vel_key), (pos, pos_present, pos_key)):
        if not present.any():
            out.append(None)
            continue
        if not present.all():
            i = int(np.argmin(present))
            raise LogError(f"{path}: {topic}: {key} is empty in message {i} but not in others")
        # copies only where joints are picked or repeats dropped (an hour's target is 170 MB)
        v = vals if cols == list(range(vals.shape[1])) else vals[:, cols]
        v = v if all_kept else v[keep]
        # a sum is finite exactly when every value is: look closer only when it is not
        bad = None if np.isfinite(v.sum()) else ~np.isfinite(v)
        if bad is not None and bad.any():
            i, j = np.argwhere(bad)[0]
            raise LogError(f"{path}: {topic}: {key} of joint {names[j]} is {v[i, j]} "
                           f"at t={tt[i] / 1e9:.6f} s")
        if tt.size == t_ns.size and np.array_equal(tt, t_ns):
            out.append(np.ascontiguousarray(v))
            meta["target_alignment"] = "same stamps as state"
        else:
            # Interpolate on times relative to the first state sample so the
            # float64 conversion keeps sub-microsecond resolution.
            x = (t_ns - t_ns[0]) / 1e9
            xp = (tt - t_ns[0]) / 1e9
            out.append(np.column_stack([np.interp(x, xp, v[:, j]) for j in range(v.shape[1])]))
            meta["target_alignment"] = "linear interpolation at state stamps, held outside"
    meta["target_has_velocity"] = out[0] is not None
    meta["target_has_position"] = out[1] is not None
    return out[0], out[1]


# -- writing ---------------------------------------------------------------------

_WRITE_BLOCK = 8192

def _seconds_to_ns(log: JointLog, path: Path) -> np.ndarray:
    ns = np.round(log.t * 1e9)
    if ns[0] < 0:
        raise LogError(f"{path}: cannot store negative times in MCAP (log starts at {log.t[0]} s)")
    if ns[-1] >= 2**31 * 1e9:
        raise LogError(f"{path}: time {log.t[-1]} s does not fit a ROS stamp (int32 seconds)")
    ns = ns.astype(np.int64)
    if np.any(np.diff(ns) <= 0):
        raise LogError(f"{path}: samples closer than 1 ns cannot be stored in MCAP")
    return ns


def _rosbag2_metadata(path: Path, topics: list[tuple[str, str, int]], start_ns: int,
                      end_ns: int) -> str:
    """The YAML rosbag2 stores under ``serialized_metadata`` (bag format 5)."""
    total = sum(n for _, _, n in topics)
    lines = [
        "rosbag2_bagfile_information:",
        "  version: 5",
        "  storage_identifier: mcap",
        "  duration:",
        f"    nanoseconds: {end_ns - start_ns}",
        "  starting_time:",
        f"    nanoseconds_since_epoch: {start_ns}",
        f"  message_count: {total}",
        "  topics_with_message_count:",
    ]
    qos = _QOS_YAML.replace("\n", "\\n")
    for name, ros_type, count in topics:
        lines += [
            "    - topic_metadata:",
            f"        name: {name}",
            f"        type: {ros_type}",
            "        serialization_format: cdr",
            f"        offered_qos_profiles: \"{qos}\"",
            f"      message_count: {count}",
        ]
    lines += [
        '  compression_format: ""',
        '  compression_mode: ""',
        "  relative_file_paths:",
        f"    - {path.name}",
        "  files:",
        f"    - path: {path.name}",
        "      starting_time:",
        f"        nanoseconds_since_epoch: {start_ns}",
        "      duration:",
        f"        nanoseconds: {end_ns - start_ns}",
        f"      message_count: {total}",
    ]
    return "\n".join(lines)


def write_mcap(
    log: JointLog,
    path: str | Path,
    state_topic: str = DEFAULT_STATE_TOPIC,
    target_topic: str = DEFAULT_TARGET_TOPIC,
    target_type: str = "joint_state",
    chunk_size: int = 768 * 1024,
) -> Path:
    """Write a log as a ROS 2 MCAP bag, deterministically.

    Parameters
    ----------
    log : JointLog
        Must start at t >= 0 s (MCAP log times are unsigned ns).
    path : str or Path
        Output ``.mcap``; written atomically.
    state_topic, target_topic : str
        Topic names. The target is written only if the log has ``dq_ref`` or
        ``q_ref``.
    target_type : {"joint_state", "controller_state"}
        ``sensor_msgs/msg/JointState`` (position = q_ref, velocity = dq_ref) or
        ``control_msgs/msg/JointTrajectoryControllerState`` (``reference`` and
        the deprecated ``desired`` = target, ``feedback``/``actual`` = state,
        ``error`` = their difference).
    chunk_size : int
        Uncompressed chunk size in bytes (rosbag2's default is 768 KiB).

    Returns
    -------
    Path
        The written file.
    """
    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapWriter

    from arcollide import __version__

    path = Path(path)
    if target_type not in ("joint_state", "controller_state"):
        raise LogError(f"{path}: unknown target_type {target_type!r}")
    ns = _seconds_to_ns(log, path)
    names = list(log.joint_names)
    n_joints = len(names)
    has_target = log.dq_ref is not None or log.q_ref is not None
    n = len(ns)
    state = _cdrwrite.joint_state_template(names, {"position": n_joints, "velocity": n_joints, "effort": n_joints})
    target_ros_type = msgdefs.JOINT_STATE if target_type == "joint_state" else msgdefs.JTC_STATE
    target = _target_template(log, names, target_type) if has_target else None
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        writer = McapWriter(fh, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        writer.start(profile="ros2", library=f"arcollide {__version__}")
        qos = {"offered_qos_profiles": _QOS_YAML}
        state_schema = writer.register_schema(msgdefs.JOINT_STATE, "ros2msg",
                                              msgdefs.full_text(msgdefs.JOINT_STATE).encode())
        state_channel = writer.register_channel(state_topic, "cdr", state_schema, metadata=qos)
        if has_target:
            target_schema = state_schema if target_type == "joint_state" else writer.register_schema(
                msgdefs.JTC_STATE, "ros2msg", msgdefs.full_text(msgdefs.JTC_STATE).encode())
            target_channel = writer.register_channel(target_topic, "cdr", target_schema, metadata=qos)
        for b0 in range(0, n, _WRITE_BLOCK):
            sl = slice(b0, min(n, b0 + _WRITE_BLOCK))
            stamps = ns[sl]
            state_rows = _cdrwrite.encode(state, stamps, {"position": log.q[sl], "velocity": log.dq[sl],
                                                          "effort": log.tau[sl]})
            target_rows = _cdrwrite.encode(target, stamps, _target_values(log, sl)) if has_target else None
            for i, t_ns in enumerate(stamps.tolist()):
                # state, then its target: the order a recorder receives them in
                writer.add_message(state_channel, log_time=t_ns, data=state_rows[i].tobytes(), publish_time=t_ns)
                if target_rows is not None:
                    writer.add_message(target_channel, log_time=t_ns, data=target_rows[i].tobytes(),
                                       publish_time=t_ns)
        topics = [(state_topic, msgdefs.JOINT_STATE, n)]
        if has_target:
            topics.append((target_topic, target_ros_type, n))
        writer.add_metadata("rosbag2", {
            "serialized_metadata": _rosbag2_metadata(path, topics, int(ns[0]), int(ns[-1])),
            "ROS_DISTRO": "humble",
        })
        writer.finish()
    return path


def _target_template(log: JointLog, names: list[str], target_type: str) -> _cdrwrite.Template:
    k = len(names)
    pos = k if log.q_ref is not None else 0
    vel = k if log.dq_ref is not None else 0
    if target_type == "joint_state":
        return _cdrwrite.joint_state_template(names, {"position": pos, "velocity": vel})
    counts = {}
    for point, p, v in (("reference", pos, vel), ("desired", pos, vel), ("feedback", k, k), ("actual", k, k),
                        ("error", pos, vel)):
        counts[f"{point}.positions"], counts[f"{point}.velocities"] = p, v
    return _cdrwrite.controller_state_template(names, counts)


def _target_values(log: JointLog, sl: slice) -> dict[str, np.ndarray]:
    """Every float field a target template can have, for the samples ``sl`` (unused ones are ignored)."""
    q, dq = log.q[sl], log.dq[sl]
    out = {"feedback.positions": q, "feedback.velocities": dq, "actual.positions": q, "actual.velocities": dq}
    if log.q_ref is not None:
        ref = log.q_ref[sl]
        out.update({"position": ref, "reference.positions": ref, "desired.positions": ref,
                    "error.positions": ref - q})
    if log.dq_ref is not None:
        ref = log.dq_ref[sl]
        out.update({"velocity": ref, "reference.velocities": ref, "desired.velocities": ref,
                    "error.velocities": ref - dq})
    return out


def decode_topic(path: str | Path, topic: str = DEFAULT_STATE_TOPIC) -> DecodedTopic:
    """Decode every message of one JointState or controller-state topic, raw.

    No time handling, no joint matching: the stamps, log times and float64
    fields exactly as stored (for tests against the reference decoder, and for
    users who want the raw arrays).

    Parameters
    ----------
    path : str or Path
        The ``.mcap`` file.
    topic : str
        A ``sensor_msgs/msg/JointState`` or
        ``control_msgs/msg/JointTrajectoryControllerState`` topic.

    Returns
    -------
    DecodedTopic
        ``values`` holds ``position``/``velocity``/``effort`` (JointState) or
        ``reference.positions``... (controller state), NaN where a message
        left a field empty.
    """
    path = as_path(path)
    f = McapFile(path)
    chans = _topic_channels(f, topic, JOINT_STATE_TYPES + JTC_STATE_TYPES, "requested")
    dec = TopicDecoder(_plan(f, chans[0]), _expected(f, chans))
    ids = {c.id for c in chans}
    try:
        for chunk in f.iter_raw(ids):
            for raw in chunk.values():
                dec.feed(raw)
        return dec.finish()
    except CdrFormatError as exc:
        raise LogError(f"{path}: cannot decode {topic}: {exc}") from None
