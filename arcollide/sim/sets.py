"""Sets of simulated logs written to a directory, and the bundled sample data.

``simulate_sweeps`` and ``simulate_collisions`` are what ``arcollide simulate
sweeps|collisions`` run; ``make_sample_data`` writes the set in ``data/``
(``arcollide simulate sample-data --out data``) with a ``MANIFEST`` of
sha256 sums so a test can regenerate one file and compare bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from arcollide._fileio import atomic_path, sha256_file
from arcollide._parallel import parallel_map
from arcollide.errors import SimError
from arcollide.robot.model import RobotModel
from arcollide.sim.datasets import (
    FORMATS,
    SimSettings,
    TrueRobot,
    _joint_index,
    make_true_robot,
    simulate_collision_log,
    simulate_sweep_log,
)
from arcollide.sim.output import write_simulated
from arcollide.sim.perturb import Perturbation


@dataclass(frozen=True)
class _SweepTask:
    robot: TrueRobot
    joint: int
    speeds: tuple | None
    seed: int
    settings: SimSettings
    out: Path
    fmt: str
    plateau: float
    show: bool


@dataclass(frozen=True)
class _CollisionTask:
    robot: TrueRobot
    index: int
    duration: float
    n_collisions: int
    seed: int
    settings: SimSettings
    out: Path
    fmt: str
    stem: str
    ee_speed: float
    force_range: tuple
    show: bool


def _run_sweep(task: _SweepTask) -> Path:
    name = task.robot.nominal.joint_names[task.joint]
    sim = simulate_sweep_log(
        task.robot, task.joint, task.speeds, seed=task.seed, settings=task.settings,
        plateau=task.plateau, progress=f"sweep {name}" if task.show else None,
    )
    return write_simulated(sim, task.out, f"sweep_{name}", task.fmt, labeled=False)


def _run_collision(task: _CollisionTask) -> Path:
    sim = simulate_collision_log(
        task.robot, task.duration, task.n_collisions, seed=task.seed, index=task.index,
        settings=task.settings, ee_speed=task.ee_speed, force_range=task.force_range,
        progress=task.stem if task.show else None,
    )
    return write_simulated(sim, task.out, task.stem, task.fmt, labeled=True)


def _check_format(fmt: str) -> str:
    fmt = fmt.lower()
    if fmt not in FORMATS:
        raise SimError(f"unknown output format '{fmt}' (choose {', '.join(FORMATS)})")
    return fmt


def simulate_sweeps(
    robot: TrueRobot,
    out: str | Path,
    joints=None,
    speeds=None,
    seed: int = 0,
    settings: SimSettings | None = None,
    fmt: str = "mcap",
    plateau: float = 2.5,
    jobs: int = 1,
    progress: bool = True,
) -> list[Path]:
    """Write one sweep log per joint: ``OUT/sweep_<joint>.<fmt>`` plus truth files.

    Parameters
    ----------
    robot : TrueRobot
    out : path
        Output directory.
    joints : sequence of str or int, optional
        Joints to sweep (default all).
    speeds : sequence of float, optional
        Speeds in rad/s (default 10 log-spaced levels 0.01..1.5 rad/s).
    seed : int
        Noise seed.
    fmt : str
        ``mcap``, ``csv`` or ``parquet``.
    plateau : float
        Target seconds per constant-speed pass (ranges: see
        :func:`arcollide.sim.trajectory.sweep_range`).
    jobs : int
        Worker processes (0: one per core).
    """
    fmt = _check_format(fmt)
    settings = settings or SimSettings()
    model = robot.nominal
    idx = list(range(model.n)) if not joints else [_joint_index(model, j) for j in joints]
    speeds_t = None if speeds is None else tuple(float(s) for s in speeds)
    show = progress and jobs == 1
    tasks = [_SweepTask(robot, j, speeds_t, seed, settings, Path(out), fmt, plateau, show) for j in idx]
    return parallel_map(_run_sweep, tasks, jobs=jobs, progress="sweeps" if progress else None)


def simulate_collisions(
    robot: TrueRobot,
    out: str | Path,
    n_logs: int = 4,
    duration: float = 60.0,
    n_collisions: int = 5,
    seed: int = 0,
    free: bool = False,
    settings: SimSettings | None = None,
    fmt: str = "mcap",
    ee_speed: float = 0.4,
    force_range: tuple[float, float] = (5.0, 150.0),
    jobs: int = 1,
    progress: bool = True,
    prefix: str | None = None,
) -> list[Path]:
    """Write ``n_logs`` random point-to-point logs with collisions (or none, ``free``).

    Files: ``OUT/<prefix>_<i>.<fmt>`` (prefix ``collisions`` or ``free``) with
    ``.labels.csv`` and ``.truth.toml`` beside each.
    """
    fmt = _check_format(fmt)
    if n_logs < 1:
        raise SimError(f"number of logs must be at least 1, got {n_logs}")
    settings = settings or SimSettings()
    k = 0 if free else int(n_collisions)
    prefix = prefix or ("free" if free else "collisions")
    show = progress and jobs == 1
    tasks = [
        _CollisionTask(robot, i, float(duration), k, seed, settings, Path(out), fmt,
                       f"{prefix}_{i + 1:02d}", ee_speed, tuple(force_range), show)
        for i in range(n_logs)
    ]
    return parallel_map(_run_collision, tasks, jobs=jobs, progress="logs" if progress else None)


# -- the bundled sample set -------------------------------------------------------

SAMPLE_SEED = 2026
"""Seed of the bundled logs (noise, trajectories, collisions)."""
SAMPLE_ROBOT_SEED = 0
"""Robot seed of the bundled true robot (the default of ``--robot-seed``)."""


def sample_plan() -> list[dict]:
    """The bundled set, piece by piece (what ``make_sample_data`` writes).

    Sweeps of all joints are recorded at 100 Hz (friction identification
    needs no more, and it keeps the set small); collision and collision-free
    logs at the full 1 kHz.
    """
    return [
        {"name": "sweeps", "kind": "sweeps", "log_rate": 100.0, "plateau": 1.5},
        {"name": "collisions", "kind": "collisions", "n_logs": 3, "duration": 16.0, "n_collisions": 4},
        {"name": "free", "kind": "free", "n_logs": 2, "duration": 10.0},
    ]


def make_sample_data(nominal: RobotModel, out: str | Path, jobs: int = 1, only: str | None = None,
                     progress: bool = True) -> list[Path]:
    """Write the bundled sample set and its ``MANIFEST`` (sha256 per file).

    Parameters
    ----------
    nominal : RobotModel
        ``configs/ar10.toml``.
    out : path
        Directory (``data``).
    only : str, optional
        Regenerate just one file of the set, by log stem (``free_02``,
        ``sweep_joint_6``, ...); the MANIFEST is left alone.
    """
    out = Path(out)
    robot = make_true_robot(nominal, Perturbation(), robot_seed=SAMPLE_ROBOT_SEED)
    sweep_paths: list[Path] = []
    tasks: list[_CollisionTask] = []
    for piece in sample_plan():
        if piece["kind"] == "sweeps":
            joints = [j for j in nominal.joint_names if only is None or f"sweep_{j}" == only]
            if joints:
                sweep_paths += simulate_sweeps(
                    robot, out, joints=joints, seed=SAMPLE_SEED, settings=SimSettings(log_rate=piece["log_rate"]),
                    plateau=piece["plateau"], jobs=jobs, progress=progress,
                )
            continue
        free = piece["kind"] == "free"
        for i in range(piece["n_logs"]):
            stem = f"{piece['name']}_{i + 1:02d}"
            if only is None or stem == only:
                tasks.append(_CollisionTask(
                    robot, i, piece["duration"], 0 if free else piece["n_collisions"], SAMPLE_SEED,
                    SimSettings(), out, "mcap", stem, 0.4, (5.0, 150.0), progress and jobs == 1,
                ))
    paths = sweep_paths + parallel_map(_run_collision, tasks, jobs=jobs,
                                       progress="logs" if progress and tasks else None)
    if only is not None:
        if not paths:
            raise SimError(f"'{only}' is not a file of the sample set")
        return paths
    write_manifest(out)
    return paths


def write_manifest(directory: str | Path) -> Path:
    """``MANIFEST``: ``sha256  name`` for every data file in ``directory`` (sorted)."""
    directory = Path(directory)
    lines = []
    for p in sorted(directory.iterdir()):
        if p.is_file() and p.name not in ("MANIFEST", "README.md") and not p.name.startswith("."):
            lines.append(f"{sha256_file(p)}  {p.name}")
    path = directory / "MANIFEST"
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def read_manifest(directory: str | Path) -> dict[str, str]:
    """File name -> sha256 from ``MANIFEST``."""
    path = Path(directory) / "MANIFEST"
    if not path.is_file():
        raise SimError(f"No MANIFEST in {directory}")
    out = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.strip():
            digest, name = line.split(None, 1)
            out[name.strip()] = digest
    return out
