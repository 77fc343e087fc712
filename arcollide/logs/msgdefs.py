"""ROS 2 message definitions, concatenated the way rosbag2 stores them in MCAP.

``ros2 bag record -s mcap`` stores each channel's schema with encoding
``ros2msg``: the text of the topic type's ``.msg`` file, followed by the text of
every type it depends on, each introduced by a line of 80 ``=`` and a
``MSG: pkg/Type`` line. rosbag2 (``LocalMessageDefinitionSource``) walks the
dependencies depth first, visiting the dependencies of one file in sorted
order and each type once; the texts below are the Humble ``.msg`` files and
the order reproduces that walk.
"""

from __future__ import annotations

JOINT_STATE = "sensor_msgs/msg/JointState"
JTC_STATE = "control_msgs/msg/JointTrajectoryControllerState"

_SEPARATOR = "=" * 80 + "\n"

_MSG_TEXT: dict[str, str] = {
    "sensor_msgs/JointState": (
        "# This is a message that holds data to describe the state of a set of torque controlled joints.\n"
        "#\n"
        "# The state of each joint (revolute or prismatic) is defined by:\n"
        "#  * the position of the joint (rad or m),\n"
        "#  * the velocity of the joint (rad/s or m/s) and\n"
        "#  * the effort that is applied in the joint (Nm or N).\n"
        "#\n"
        "# Each joint is uniquely identified by its name\n"
        "# The header specifies the time at which the joint states were recorded. All the joint states\n"
        "# in one message have to be recorded at the same time.\n"
        "#\n"
        "# This message consists of a multiple arrays, one for each part of the joint state.\n"
        "# The goal is to make each of the fields optional. When e.g. your joints have no\n"
        "# effort associated with them, you can leave the effort array empty.\n"
        "#\n"
        "# All arrays in this message should have the same size, or be empty.\n"
        "# This is the only way to uniquely associate the joint name with the correct\n"
        "# states.\n"
        "\n"
        "std_msgs/Header header\n"
        "\n"
        "string[] name\n"
        "float64[] position\n"
        "float64[] velocity\n"
        "float64[] effort\n"
    ),
    "std_msgs/Header": (
        "# Standard metadata for higher-level stamped data types.\n"
        "# This is generally used to communicate timestamped data\n"
        "# in a particular coordinate frame.\n"
        "\n"
        "# Two-integer timestamp that is expressed as seconds and nanoseconds.\n"
        "builtin_interfaces/Time stamp\n"
        "\n"
        "# Transform frame with which this data is associated.\n"
        "string frame_id\n"
    ),
    "builtin_interfaces/Time": (
        "# This message communicates ROS Time defined here:\n"
        "# https://design.ros2.org/articles/clock_and_time.html\n"
        "\n"
        "# The seconds component, valid over all int32 values.\n"
        "int32 sec\n"
        "\n"
        "# The nanoseconds component, valid in the range [0, 10e9).\n"
        "uint32 nanosec\n"
    ),
    "builtin_interfaces/Duration": (
        "# Duration defines a period between two time points.\n"
        "# Messages of this datatype are of ROS Time following this design:\n"
        "# https://design.ros2.org/articles/clock_and_time.html\n"
        "\n"
        "# Seconds component, range is valid over any possible int32 value.\n"
        "int32 sec\n"
        "\n"
        "# Nanoseconds component in the range of [0, 10e9).\n"
        "uint32 nanosec\n"
    ),
    "control_msgs/JointTrajectoryControllerState": (
        "# This message presents current controller state of JTC\n"
        "\n"
        "# Header timestamp should be update time of controller state\n"
        "std_msgs/Header header\n"
        "\n"
        "string[] joint_names\n"
        "# The set point, that is, desired state.\n"
        "trajectory_msgs/JointTrajectoryPoint reference\n"
        "# Current value of the process (ie: latest sensor measurement on the controlled value).\n"
        "trajectory_msgs/JointTrajectoryPoint feedback\n"
        "# The error of the controlled value, essentially reference - feedback (for a regular PID implementation).\n"
        "trajectory_msgs/JointTrajectoryPoint error\n"
        "# Current output of the controller.\n"
        "trajectory_msgs/JointTrajectoryPoint output\n"
        "# -- deprecated --\n"
        "trajectory_msgs/JointTrajectoryPoint desired\n"
        "trajectory_msgs/JointTrajectoryPoint actual\n"
        "\n"
        "string[] multi_dof_joint_names\n"
        "# The set point, that is, desired state.\n"
        "trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_reference\n"
        "# Current value of the process (ie: latest sensor measurement on the controlled value).\n"
        "trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_feedback\n"
        "# The error of the controlled value, essentially reference - feedback (for a regular PID implementation).\n"
        "trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_error\n"
        "# Current output of the controller.\n"
        "trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_output\n"
        "# -- deprecated --\n"
        "trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_desired\n"
        "trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_actual\n"
    ),
    "trajectory_msgs/JointTrajectoryPoint": (
        "# Each trajectory point specifies either positions[, velocities[, accelerations]]\n"
        "# or positions[, effort] for the trajectory to be executed.\n"
        "# All specified values are in the same order as the joint names in JointTrajectory.msg.\n"
        "\n"
        "# Single DOF joint positions for each joint relative to their \"0\" position.\n"
        "# The units depend on the specific joint type: radians for revolute and\n"
        "# continuous joints and meters for prismatic joints.\n"
        "float64[] positions\n"
        "\n"
        "# The rate of change in position of each joint. Units are joint type dependent.\n"
        "# Radians/second for revolute and continuous joints, and meters/second for\n"
        "# prismatic joints.\n"
        "float64[] velocities\n"
        "\n"
        "# Rate of change in velocity of each joint. Units are joint type dependent.\n"
        "# Radians/second^2 for revolute and continuous joints, and meters/second^2 for\n"
        "# prismatic joints.\n"
        "float64[] accelerations\n"
        "\n"
        "# The torque or the force to be applied at each joint. For revolute/continuous\n"
        "# joints effort denotes a torque in newton-meters. For prismatic joints, effort\n"
        "# denotes a force in newtons.\n"
        "float64[] effort\n"
        "\n"
        "# Desired time from the trajectory start to arrive at this trajectory point.\n"
        "builtin_interfaces/Duration time_from_start\n"
    ),
    "trajectory_msgs/MultiDOFJointTrajectoryPoint": (
        "# Each multi-dof joint can specify a transform (up to 6 DOF).\n"
        "geometry_msgs/Transform[] transforms\n"
        "\n"
        "# There can be a velocity specified for the origin of the joint.\n"
        "geometry_msgs/Twist[] velocities\n"
        "\n"
        "# There can be an acceleration specified for the origin of the joint.\n"
        "geometry_msgs/Twist[] accelerations\n"
        "\n"
        "# Desired time from the trajectory start to arrive at this trajectory point.\n"
        "builtin_interfaces/Duration time_from_start\n"
    ),
    "geometry_msgs/Transform": (
        "# This represents the transform between two coordinate frames in free space.\n"
        "\n"
        "Vector3 translation\n"
        "Quaternion rotation\n"
    ),
    "geometry_msgs/Quaternion": (
        "# This represents an orientation in free space in quaternion form.\n"
        "\n"
        "float64 x 0\n"
        "float64 y 0\n"
        "float64 z 0\n"
        "float64 w 1\n"
    ),
    "geometry_msgs/Vector3": (
        "# This represents a vector in free space.\n"
        "\n"
        "# This is semantically different than a point.\n"
        "# A vector is always anchored at the origin.\n"
        "# When a transform is applied to a vector, only the rotational component is applied.\n"
        "\n"
        "float64 x\n"
        "float64 y\n"
        "float64 z\n"
    ),
    "geometry_msgs/Twist": (
        "# This expresses velocity in free space broken into its linear and angular parts.\n"
        "\n"
        "Vector3  linear\n"
        "Vector3  angular\n"
    ),
}

# Dependencies of each file, sorted as rosbag2 visits them (a std::set).
_DEPENDENCIES: dict[str, tuple[str, ...]] = {
    "sensor_msgs/JointState": ("std_msgs/Header",),
    "std_msgs/Header": ("builtin_interfaces/Time",),
    "builtin_interfaces/Time": (),
    "builtin_interfaces/Duration": (),
    "control_msgs/JointTrajectoryControllerState": (
        "std_msgs/Header",
        "trajectory_msgs/JointTrajectoryPoint",
        "trajectory_msgs/MultiDOFJointTrajectoryPoint",
    ),
    "trajectory_msgs/JointTrajectoryPoint": ("builtin_interfaces/Duration",),
    "trajectory_msgs/MultiDOFJointTrajectoryPoint": (
        "builtin_interfaces/Duration",
        "geometry_msgs/Transform",
        "geometry_msgs/Twist",
    ),
    "geometry_msgs/Transform": ("geometry_msgs/Quaternion", "geometry_msgs/Vector3"),
    "geometry_msgs/Quaternion": (),
    "geometry_msgs/Vector3": (),
    "geometry_msgs/Twist": ("geometry_msgs/Vector3",),
}


def full_text(ros_type: str) -> str:
    """Schema text rosbag2 writes for ``ros_type`` (e.g. ``sensor_msgs/msg/JointState``).

    Parameters
    ----------
    ros_type : str
        Type name with or without the ``/msg/`` part.

    Returns
    -------
    str
        The type's ``.msg`` text followed by a ``MSG:`` section per dependency.
    """
    root = ros_type.replace("/msg/", "/")
    if root not in _MSG_TEXT:
        raise KeyError(f"no bundled message definition for {ros_type}")
    seen = {root}
    parts = [_MSG_TEXT[root]]

    def visit(name: str) -> None:
        for dep in _DEPENDENCIES[name]:
            if dep in seen:
                continue
            seen.add(dep)
            parts.append("\n" + _SEPARATOR + f"MSG: {dep}\n" + _MSG_TEXT[dep])
            visit(dep)

    visit(root)
    return "".join(parts)
