"""Simulator speed: control steps per second, and the time for a 10-minute log.

Run as a script: ``python tests/benchmarks/bench_sim.py [--minutes 10]``.
Baseline (named, measured in the same run): one ``forward_dynamics`` call of
:mod:`arcollide.robot.dynamics` per control step, the obvious way to drive the
plant, against the simulator's whole control step (kernel terms, LuGre
sub-steps, controller, sensors). Medians of repeated timings.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from arcollide.robot import load_robot
from arcollide.robot import dynamics as rd
from arcollide.sim import make_true_robot, simulate_collision_log
from arcollide.sim.plant import RigidBodyKernel

ROOT = Path(__file__).resolve().parents[2]


def _median_time(fn, repeat=5, number=200):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--minutes", type=float, default=10.0, help="length of the timed log")
    args = parser.parse_args()
    nominal = load_robot(ROOT / "configs" / "ar10.toml")
    robot = make_true_robot(nominal)
    true = robot.true_model
    rng = np.random.default_rng(0)
    q = rng.uniform(-1, 1, (1, 6))
    dq = rng.uniform(-1, 1, (1, 6))
    tau = rng.uniform(-10, 10, (1, 6))
    kernel = RigidBodyKernel(true)
    base = _median_time(lambda: rd.forward_dynamics(true, q, dq, tau))
    kern = _median_time(lambda: kernel.terms(q, dq))
    print(f"baseline robot.dynamics.forward_dynamics (N=1): {base * 1e6:8.1f} us/call")
    print(f"sim kernel M + bias (N=1):                      {kern * 1e6:8.1f} us/call "
          f"(ratio baseline/kernel {base / kern:.1f}x)")

    short = []
    for seed in range(3):
        t0 = time.perf_counter()
        simulate_collision_log(robot, duration=10.0, n_collisions=2, seed=seed)
        short.append((time.perf_counter() - t0) / 10000)
    step = statistics.median(short)
    print(f"whole control step incl. 4 LuGre sub-steps:      {step * 1e6:8.1f} us/step "
          f"(ratio to the baseline's bare forward dynamics {step / base:.2f})")
    seconds = args.minutes * 60
    t0 = time.perf_counter()
    simulate_collision_log(robot, duration=seconds, n_collisions=int(seconds // 20), seed=0)
    wall = time.perf_counter() - t0
    print(f"{args.minutes:.0f}-minute collision log ({int(seconds * 1000)} control steps): {wall:.1f} s "
          f"(baseline forward dynamics alone would take {base * seconds * 1000:.0f} s)")


if __name__ == "__main__":
    main()
