"""``arcollide simulate``: synthetic sweeps, labeled collision logs, the sample data."""

from __future__ import annotations

import click

from arcollide.cli.types import FINITE_FLOAT, JOBS, robot_option
from arcollide.errors import SimError
from arcollide._serialize import to_json


def _floats(text: str | None, what: str):
    if text is None or text == "":
        return None
    try:
        return [float(x) for x in text.replace(" ", "").split(",") if x]
    except ValueError:
        raise SimError(f"--{what}: expected comma-separated numbers, got '{text}'") from None


_JSON = click.option("--json", "as_json", is_flag=True,
                     help='Print {"logs": [{"path", "labels", "truth"}]} instead of one path per line.')


def _common(fn):
    """Options every simulate command shares: robot, seeds, model error, sensors, output."""
    options = [
        robot_option("Nominal robot model (DH TOML or URDF)."),
        click.option("--robot-seed", type=int, default=0, show_default=True,
                     help="Seed of the true robot (perturbation, payload, rotor inertia); "
                          "keep it fixed so sweeps and collision logs describe one arm."),
        click.option("--seed", type=int, default=0, show_default=True,
                     help="Seed of trajectories, collisions and sensor noise."),
        click.option("--format", "fmt", type=click.Choice(["mcap", "csv", "parquet"]), default="mcap",
                     show_default=True, help="Log file format."),
        click.option("--jobs", type=JOBS, default=1, show_default=True, help="Worker processes (0: all cores)."),
        _JSON,
        click.option("--mass-error", type=FINITE_FLOAT, default=0.2, show_default=True,
                     help="Largest relative error of the true link masses."),
        click.option("--inertia-error", type=FINITE_FLOAT, default=0.2, show_default=True,
                     help="Largest relative error of the true link inertias."),
        click.option("--com-shift", type=FINITE_FLOAT, default=0.02, show_default=True,
                     help="Largest COM shift per axis in m."),
        click.option("--payload-mass", type=FINITE_FLOAT, default=None,
                     help="Payload at the flange in kg (default: drawn from 1..2 kg; 0: the same arm without it)."),
        click.option("--sensors", "sensor_name", type=click.Choice(["clean", "realistic"]), default="clean",
                     show_default=True,
                     help="Sensor model: clean (the bundled data's), or realistic (a real arm's velocity "
                          "noise, late stamps on uniform samples, more dropped samples; data/README.md). "
                          "The options below override single values of it."),
        click.option("--encoder-bits", type=int, default=None,
                     help="Motor-side encoder bits per motor turn [both models: 17]."),
        click.option("--torque-noise", type=FINITE_FLOAT, default=None,
                     help="Torque noise std as a fraction of each joint's torque limit [both: 0.001]."),
        click.option("--velocity-tau", type=FINITE_FLOAT, default=None,
                     help="Drive velocity filter time constant in s [both: 0.002]."),
        click.option("--velocity-noise", type=FINITE_FLOAT, default=None,
                     help="Std in rad/s of the reported velocity's noise (white through the drive filter) "
                          "[clean: 0, realistic: 0.0075]."),
        click.option("--jitter", type=FINITE_FLOAT, default=None, help="Time-stamp jitter std in s [both: 2e-05]."),
        click.option("--late-prob", type=FINITE_FLOAT, default=None,
                     help="Probability per sample of a late stamp (a recorder stall of 0.5-8 ms) "
                          "[clean: 0, realistic: 0.028]."),
        click.option("--drop-prob", type=FINITE_FLOAT, default=None,
                     help="Probability of a dropped sample [clean: 0.0001, realistic: 0.001]."),
        click.option("--log-rate", type=FINITE_FLOAT, default=1000.0, show_default=True,
                     help="Recorded sample rate in Hz (a divisor of 1000)."),
        click.option("--substeps", type=int, default=4, show_default=True,
                     help="Plant integration sub-steps per 1 ms control cycle."),
        click.option("--bandwidth", type=FINITE_FLOAT, default=8.0, show_default=True,
                     help="Joint controller bandwidth in Hz."),
    ]
    for opt in reversed(options):
        fn = opt(fn)
    return fn


def _setup(robot_path, robot_seed, mass_error, inertia_error, com_shift, payload_mass, sensor_name,
           encoder_bits, torque_noise, velocity_tau, velocity_noise, jitter, late_prob, drop_prob,
           log_rate, substeps, bandwidth):
    from arcollide.robot import load_robot
    from arcollide.sim import (
        ControllerConfig,
        Perturbation,
        SimSettings,
        make_true_robot,
        sensor_model,
    )

    sensors = sensor_model(sensor_name, encoder_bits=encoder_bits, velocity_tau=velocity_tau,
                           torque_noise_frac=torque_noise, velocity_noise=velocity_noise, jitter=jitter,
                           late_prob=late_prob, drop_prob=drop_prob)
    settings = SimSettings(sensors=sensors, controller=ControllerConfig(bandwidth_hz=bandwidth, substeps=substeps),
                           log_rate=log_rate)
    settings.decimation()
    nominal = load_robot(robot_path)
    perturbation = Perturbation(mass_error=mass_error, inertia_error=inertia_error, com_shift=com_shift,
                                payload_mass=payload_mass)
    robot = make_true_robot(nominal, perturbation, robot_seed=robot_seed)
    return robot, settings


def _report(paths, as_json: bool) -> None:
    """The written logs, one per line, or as JSON with their sidecars."""
    from pathlib import Path

    if not as_json:
        for p in paths:
            click.echo(str(p))
        return
    from arcollide.logs import labels_path_for

    rows = []
    for p in map(Path, paths):
        labels, truth = labels_path_for(p), p.with_suffix(".truth.toml")
        rows.append({"path": str(p), "labels": str(labels) if labels.exists() else None,
                     "truth": str(truth) if truth.exists() else None})
    click.echo(to_json({"logs": rows}))


@click.group("simulate")
def simulate() -> None:
    """Synthetic logs of a perturbed "true" robot: sweeps, collisions, sample data.

    Each log comes with <stem>.truth.toml (true friction, model error,
    payload, rotor inertia, per-collision peak external torque and phase)
    and, for collision and collision-free logs, <stem>.labels.csv.
    """


@simulate.command("sweeps")
@click.option("--joints", default=None, help="Comma-separated joint names (default: all).")
@click.option("--speeds", default=None,
              help="Comma-separated speeds in rad/s (default: 10 log-spaced levels 0.01..1.5).")
@click.option("--plateau", type=FINITE_FLOAT, default=2.5, show_default=True,
              help="Target seconds per constant-speed pass; the range per speed is "
                   "clip(speed * plateau, 0.04, 1.0) rad, the same in both directions.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output directory.")
@_common
def sweeps(joints, speeds, plateau, out, robot_path, robot_seed, seed, fmt, jobs, as_json, **kw) -> None:
    """One back-and-forth constant-speed sweep log per joint, other joints held."""
    from arcollide._fileio import check_output
    from arcollide.errors import SimError
    from arcollide.sim import simulate_sweeps

    check_output(out, SimError, "--out", directory=True)

    robot, settings = _setup(robot_path, robot_seed, **kw)
    joint_list = [j for j in joints.split(",") if j] if joints else None
    paths = simulate_sweeps(robot, out, joints=joint_list, speeds=_floats(speeds, "speeds"), seed=seed,
                            settings=settings, fmt=fmt, plateau=plateau, jobs=jobs)
    _report(paths, as_json)


@simulate.command("collisions")
@click.option("--n-logs", type=int, default=4, show_default=True, help="Number of logs.")
@click.option("--duration", type=FINITE_FLOAT, default=60.0, show_default=True, help="Seconds per log.")
@click.option("--collisions", "n_collisions", type=int, default=5, show_default=True,
              help="Collisions per log.")
@click.option("--free", is_flag=True, help="Collision-free logs (labels sidecar with only the header).")
@click.option("--ee-speed", type=FINITE_FLOAT, default=0.4, show_default=True, help="Typical end-effector speed in m/s.")
@click.option("--min-force", type=FINITE_FLOAT, default=5.0, show_default=True, help="Smallest peak contact force in N.")
@click.option("--max-force", type=FINITE_FLOAT, default=150.0, show_default=True, help="Largest peak contact force in N.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output directory.")
@_common
def collisions(n_logs, duration, n_collisions, free, ee_speed, min_force, max_force, out,
               robot_path, robot_seed, seed, fmt, jobs, as_json, **kw) -> None:
    """Random point-to-point logs with labeled collisions (or --free)."""
    from arcollide._fileio import check_output
    from arcollide.errors import SimError
    from arcollide.sim import simulate_collisions

    check_output(out, SimError, "--out", directory=True)

    robot, settings = _setup(robot_path, robot_seed, **kw)
    paths = simulate_collisions(robot, out, n_logs=n_logs, duration=duration, n_collisions=n_collisions,
                                seed=seed, free=free, settings=settings, fmt=fmt, ee_speed=ee_speed,
                                force_range=(min_force, max_force), jobs=jobs)
    _report(paths, as_json)


@simulate.command("sample-data")
@click.option("--out", default="data", show_default=True, type=click.Path(file_okay=False),
              help="Output directory.")
@robot_option("Nominal robot model.")
@click.option("--only", default=None, help="Regenerate one log of the set by stem (e.g. free_02).")
@click.option("--jobs", type=JOBS, default=1, show_default=True, help="Worker processes (0: all cores).")
@_JSON
def sample_data(out, robot_path, only, jobs, as_json) -> None:
    """Regenerate the bundled sample set (data/), bit for bit, and its MANIFEST."""
    from arcollide._fileio import check_output
    from arcollide.errors import SimError
    from arcollide.robot import load_robot
    from arcollide.sim import make_sample_data

    check_output(out, SimError, "--out", directory=True)

    paths = make_sample_data(load_robot(robot_path), out, jobs=jobs, only=only)
    _report(paths, as_json)
