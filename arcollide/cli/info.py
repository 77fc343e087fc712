"""``arcollide info``: what is in a log, like ``ros2 bag info``."""

from __future__ import annotations


import click

from arcollide.cli.types import JOBS, robot_option
from arcollide._serialize import to_json


@click.command("info", short_help="What is in each log: topics, joints, rate, gaps.")
@click.argument("logs", nargs=-1, required=True)
@robot_option("Robot model (URDF or DH TOML); maps the log's joints to it by name.", default="none")
@click.option("--state-topic", default=None, help="JointState topic of the state [default: /joint_states].")
@click.option("--target-topic", default=None,
              help="Target topic (JointState or JointTrajectoryControllerState) [default: /joint_commands].")
@click.option("--effort", type=click.Choice(["torque", "current"]), default="torque", show_default=True,
              help="What the effort values are; 'current' converts with the model's torque constant and gear ratio.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@click.option("--jobs", type=JOBS, default=1, show_default=True, help="Worker processes over logs (0: one per core).")
def info(logs, robot_path, state_topic, target_topic, effort, as_json, jobs):
    """What is in each of LOGS (files, directories or globs), like `ros2 bag info`.

    Per log: topics with types and message counts (MCAP), joint names and how
    they map to the robot model (with --robot), duration, sample rate, dt
    jitter, gaps and dropped samples, duplicate stamps, whether target
    velocity/position is present and from where, and how velocity was obtained.
    """
    from functools import partial

    from arcollide._parallel import parallel_map
    from arcollide.logs import expand_log_paths, format_info, inspect_log

    robot = None
    if robot_path is not None:
        from arcollide.robot import load_robot

        robot = load_robot(robot_path)
    paths = expand_log_paths(logs)
    inspect = partial(inspect_log, robot=robot, robot_path=robot_path, state_topic=state_topic,
                      target_topic=target_topic, effort=effort)
    results = parallel_map(inspect, paths, jobs=jobs)
    if as_json:
        click.echo(to_json({"logs": results}))
    else:
        click.echo("\n\n".join(format_info(r) for r in results))
