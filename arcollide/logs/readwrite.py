"""``read_log`` and ``write_log``: one entry point for every log format."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from arcollide._storage import as_path
from arcollide.errors import LogError
from arcollide.logs.derivative import DEFAULT_CUTOFF_HZ
from arcollide.logs.jointlog import JointLog
from arcollide.logs.paths import is_rosbag2_dir

EFFORT_KINDS = ("torque", "current")


def _resolve(path: Path) -> Path:
    if path.is_dir():
        if not is_rosbag2_dir(path):
            raise LogError(f"{path}: is a directory, not a log (nor a rosbag2 bag directory)")
        bags = sorted(path.glob("*.mcap"))
        if len(bags) != 1:
            raise LogError(f"{path}: bag directory holds {len(bags)} .mcap files; name one of them")
        return bags[0]
    return path


def _match_robot(log: JointLog, robot) -> JointLog:
    wanted = list(robot.joint_names)
    missing = [n for n in wanted if n not in log.joint_names]
    extra = [n for n in log.joint_names if n not in wanted]
    if missing:
        raise LogError(
            f"{log.source}: joint names do not match the robot model: missing {missing}"
            + (f", not in the model {extra}" if extra else "")
        )
    out = log.reorder(wanted)
    # the reader's own dict, set in place: a replace() would check every array again
    out.metadata["extra_joints"] = extra
    return out


def _current_to_torque(log: JointLog, robot) -> JointLog:
    """tau = i * K_t * G, joint by joint (model order)."""
    kt = np.asarray(robot.torque_constant, dtype=np.float64)
    gear = np.asarray(robot.gear_ratio, dtype=np.float64)
    if np.any(kt == 0):
        zero = [n for n, k in zip(robot.joint_names, kt) if k == 0]
        raise LogError(f"{log.source}: effort given as current, but the robot model has no "
                       f"torque constant for joints {zero}")
    meta = dict(log.metadata)
    meta["effort_source"] = "current"
    meta["effort_conversion"] = "tau = i * torque_constant * gear_ratio"
    return replace(log, tau=log.tau * (kt * gear), metadata=meta)


@dataclass(frozen=True)
class Reading:
    """How a log's samples are put before a detector: the times its filters step on and the velocity.

    Attributes
    ----------
    time_base : str
        ``stamps``, ``nominal`` or ``auto`` (:func:`arcollide.logs.timebase.on_time_base`).
    velocity : str
        ``log``, ``positions`` or ``auto`` (:func:`arcollide.logs.velocity.on_velocity`),
        taken on that time base.
    """

    time_base: str = "stamps"
    velocity: str = "log"

    def apply(self, log: JointLog) -> JointLog:
        """The log on this time base, with this velocity (the same object when both are the log's own)."""
        if self.time_base != "stamps":
            from arcollide.logs.timebase import on_time_base

            log = on_time_base(log, self.time_base)
        if self.velocity != "log":
            from arcollide.logs.velocity import on_velocity

            log = on_velocity(log, self.velocity)
        return log


def read_log(
    path: str | Path,
    robot=None,
    state_topic: str | None = None,
    target_topic: str | None = None,
    effort: str = "torque",
    velocity_cutoff_hz: float = DEFAULT_CUTOFF_HZ,
    reading: Reading | None = None,
) -> JointLog:
    """Read a joint log (``.mcap``, ``.csv``, ``.parquet`` or a rosbag2 directory).

    Parameters
    ----------
    path : str or Path
        Log file; a rosbag2 bag directory stands for its single ``.mcap``.
    robot : RobotModel, optional
        Joints are matched to ``robot.joint_names`` by name and put in that
        order; a model joint missing from the log is an error (naming the
        missing joints and the log's extra ones); extra log joints (a gripper,
        say) are dropped and listed in ``metadata["extra_joints"]``.
    state_topic : str, optional
        MCAP only; default ``/joint_states``.
    target_topic : str, optional
        MCAP only; default ``/joint_commands`` when present (see
        :func:`arcollide.logs.mcap.resolve_target_topic`). An explicit topic
        must exist.
    effort : {"torque", "current"}
        What the effort values are. ``"current"`` [A] converts to joint torque
        [N m] with ``tau = i * robot.torque_constant * robot.gear_ratio``
        (needs ``robot``).
    velocity_cutoff_hz : float
        Low-pass cutoff [Hz] when velocity must be differentiated from position.
    reading : Reading, optional
        The time base and velocity the log comes with (default: its own
        stamps and velocity), for work that places things in time on the
        base a detector steps on (tune's and sensitivity's virtual contacts).

    Returns
    -------
    JointLog
        ``metadata`` has ``format``, ``velocity_source`` (``"recorded"`` or
        ``"differentiated"``), ``duplicate_stamps_dropped``,
        ``file_joint_names`` and, for MCAP, the topics.

    Raises
    ------
    LogError
        Any problem with the file, with one line naming it.
    """
    path = _resolve(as_path(path))
    if effort not in EFFORT_KINDS:
        raise LogError(f"{path}: effort must be 'torque' or 'current', not {effort!r}")
    if effort == "current" and robot is None:
        raise LogError(f"{path}: effort given as current needs a robot model (torque constants)")
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        from arcollide.logs.mcap import read_mcap

        joints = list(robot.joint_names) if robot is not None else None
        log = read_mcap(path, state_topic=state_topic, target_topic=target_topic, joints=joints,
                        velocity_cutoff_hz=velocity_cutoff_hz)
    elif suffix in (".csv", ".parquet"):
        if not path.is_file():
            raise LogError(f"No such file: {path}")
        if state_topic is not None or target_topic is not None:
            raise LogError(f"{path}: topics apply to MCAP bags only, not {suffix} logs")
        from arcollide.logs.tabular import read_csv, read_parquet

        reader = read_csv if suffix == ".csv" else read_parquet
        log = reader(path, velocity_cutoff_hz=velocity_cutoff_hz)
        if robot is not None:
            log = _match_robot(log, robot)
    elif not path.exists():
        raise LogError(f"No such file: {path}")
    else:
        raise LogError(f"{path}: unknown log format '{suffix}' (expected .mcap, .csv or .parquet)")
    # the reader's own dict, set in place: a replace() would check every array again
    log.metadata.setdefault("effort_source", "torque")
    if effort == "current":
        log = _current_to_torque(log, robot)
    return log if reading is None else reading.apply(log)


def write_log(log: JointLog, path: str | Path, **options) -> Path:
    """Write a log; the format follows the suffix (``.mcap``, ``.csv``, ``.parquet``).

    Parameters
    ----------
    log : JointLog
    path : str or Path
        Written atomically: a failure leaves no partial file.
    **options
        MCAP only: ``state_topic``, ``target_topic``, ``target_type``,
        ``chunk_size`` (see :func:`arcollide.logs.mcap.write_mcap`).

    Returns
    -------
    Path
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".mcap":
        from arcollide.logs.mcap import write_mcap

        return write_mcap(log, path, **options)
    if options:
        raise LogError(f"{path}: options {sorted(options)} apply to MCAP only")
    if suffix == ".csv":
        from arcollide.logs.tabular import write_csv

        return write_csv(log, path)
    if suffix == ".parquet":
        from arcollide.logs.tabular import write_parquet

        return write_parquet(log, path)
    raise LogError(f"{path}: unknown log format '{suffix}' (expected .mcap, .csv or .parquet)")
