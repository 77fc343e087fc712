"""Joint logs: the :class:`JointLog` type, readers and writers, labels sidecars.

Formats (docs/formats.md, Logs): ROS 2 MCAP bags (``sensor_msgs/msg/JointState``
state, JointState or ``control_msgs/msg/JointTrajectoryControllerState``
target), CSV and Parquet tables, and ``<log stem>.labels.csv`` sidecars.
"""

from arcollide.logs.derivative import DEFAULT_CUTOFF_HZ, differentiate
from arcollide.logs.inspect import format_info, inspect_log, timing
from arcollide.logs.jointlog import JointLog
from arcollide.logs.labels import (
    Labels,
    labels_path_for,
    read_labels,
    validate_labels,
    write_labels,
)
from arcollide.logs.mcap import DEFAULT_STATE_TOPIC, DEFAULT_TARGET_TOPIC
from arcollide.logs.paths import LOG_SUFFIXES, expand_log_paths
from arcollide.logs.readwrite import Reading, read_log, write_log

__all__ = [
    "DEFAULT_CUTOFF_HZ",
    "DEFAULT_STATE_TOPIC",
    "DEFAULT_TARGET_TOPIC",
    "JointLog",
    "LOG_SUFFIXES",
    "Labels",
    "differentiate",
    "expand_log_paths",
    "format_info",
    "inspect_log",
    "labels_path_for",
    "read_labels",
    "read_log",
    "timing",
    "validate_labels",
    "write_labels",
    "write_log",
]
