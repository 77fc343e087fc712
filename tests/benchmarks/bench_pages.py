"""Benchmark: arcollide's commands with and without numpy's huge-page advice (arcollide/_pages.py).

Run as a script (not collected by pytest)::

    python tests/benchmarks/bench_pages.py [--data DIR] [--repeats 3] [--part detect,info,tune]

The command line sets ``NUMPY_MADVISE_HUGEPAGE=0`` unless the environment
sets it; the baseline, named and measured in the same run, is the same
command with ``NUMPY_MADVISE_HUGEPAGE=1`` (numpy's own default on Linux).
Each command runs as a subprocess, the two settings alternately, so a change
of load on a shared machine hits both alike; printed are the medians of
wall time and the ratio. The commands:

* ``detect``: ``arcollide detect`` of the one-hour Parquet log of
  ``bench_detect.py --full --data DIR`` (made there if missing), with a
  rate+residual detector and Coulomb-viscous friction;
* ``info``: ``arcollide info`` of a 10-minute bag (``bench_mcap.py``'s, made
  into DIR if missing);
* ``tune``: ``arcollide tune`` on the bundled ``data/`` logs, 200 candidates.

How much huge pages cost depends on the kernel's THP ``defrag`` setting and
on how full memory is (``/sys/kernel/mm/transparent_hugepage/defrag`` and
the page cache are printed).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EXE = Path(sys.executable).parent / "arcollide"
ENV = "NUMPY_MADVISE_HUGEPAGE"


def timed_run(cmd: list[str], hugepage: str) -> float:
    env = dict(os.environ, **{ENV: hugepage})
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def compare(name: str, cmd: list[str], repeats: int) -> None:
    times: dict[str, list[float]] = {"1": [], "0": []}
    for _ in range(repeats):
        for setting in ("1", "0"):
            times[setting].append(timed_run(cmd, setting))
    with_hp, without = statistics.median(times["1"]), statistics.median(times["0"])
    print(f"{name:>7}: {ENV}=1 (baseline) {with_hp:6.2f} s, =0 (arcollide's) {without:6.2f} s: "
          f"{with_hp / without:.2f}x  (runs: {', '.join(f'{x:.2f}' for x in times['1'])} | "
          f"{', '.join(f'{x:.2f}' for x in times['0'])})", flush=True)


def detect_inputs(data: Path, tmp: Path) -> list[str]:
    log = data / "bench_detect_60min.parquet"
    if not log.is_file():
        subprocess.run([sys.executable, str(ROOT / "tests" / "benchmarks" / "bench_detect.py"), "--full",
                        "--repeats", "1", "--data", str(data)], check=True, stdout=subprocess.DEVNULL)
    from arcollide.detect import DetectorConfig, GateSettings, write_detector
    from arcollide.friction import FrictionSet, JointFriction, write_friction
    from arcollide.robot import load_robot

    model = load_robot(ROOT / "configs" / "ar10.toml")
    friction = write_friction(tmp / "friction.toml", FrictionSet(
        {j: JointFriction(j, "coulomb_viscous", {"Fc": 2.0, "sigma2": 1.0}) for j in model.joint_names}))
    detector = write_detector(tmp / "detector.toml", DetectorConfig(
        kind="rate+residual", gain=50.0, thresholds={"rate": 400.0, "residual": 30.0},
        gate=GateSettings(kind="velocity_error", threshold=0.05, hold_s=0.2), debounce=3))
    return [str(EXE), "detect", str(log), "--robot", str(ROOT / "configs" / "ar10.toml"),
            "--friction", str(friction), "--detector", str(detector)]


def info_inputs(data: Path) -> list[str]:
    bag = data / "bench_info_10min.mcap"
    if not bag.is_file():
        subprocess.run([sys.executable, str(ROOT / "tests" / "benchmarks" / "bench_mcap.py"), "--seconds", "600",
                        "--repeats", "1", "--reference-repeats", "1", "--keep", str(bag)], check=True,
                       stdout=subprocess.DEVNULL)
    return [str(EXE), "info", str(bag)]


def tune_inputs(tmp: Path) -> list[str]:
    friction = tmp / "bundled_friction.toml"
    sweeps = sorted(str(p) for p in (ROOT / "data").glob("sweep_joint_*.mcap"))
    subprocess.run([str(EXE), "fit-friction", *sweeps, "--robot", str(ROOT / "configs" / "ar10.toml"),
                    "--out", str(friction)], check=True, cwd=ROOT,
                   stdout=subprocess.DEVNULL)
    logs = sorted(str(p) for p in (ROOT / "data").glob("*.mcap") if not p.name.startswith("sweep"))
    return [str(EXE), "tune", *logs, "--friction", str(friction), "--out", str(tmp / "tuned.toml"),
            "--max-candidates", "200"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(tempfile.gettempdir()) / "arcollide-bench",
                    help="folder of the one-hour log and the 10-minute bag, made once and reused")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--part", default="detect,info,tune")
    args = ap.parse_args()
    args.data.mkdir(parents=True, exist_ok=True)
    thp = Path("/sys/kernel/mm/transparent_hugepage")
    for name in ("enabled", "defrag"):
        f = thp / name
        print(f"THP {name}: {f.read_text().strip() if f.is_file() else 'unknown'}")
    meminfo = dict(line.split(":", 1) for line in Path("/proc/meminfo").read_text().splitlines()
                   if ":" in line) if Path("/proc/meminfo").is_file() else {}
    if meminfo:
        print(f"memory: {meminfo['MemFree'].strip()} free, {meminfo['Cached'].strip()} page cache; "
              f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    parts = set(args.part.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if "detect" in parts:
            compare("detect", detect_inputs(args.data, tmp), args.repeats)
        if "info" in parts:
            compare("info", info_inputs(args.data), args.repeats)
        if "tune" in parts:
            compare("tune", tune_inputs(tmp), args.repeats)


if __name__ == "__main__":
    main()
