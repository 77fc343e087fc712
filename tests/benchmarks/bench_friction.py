"""Benchmark of friction identification (run as a script, not collected by pytest).

    /work/venv/bin/python tests/benchmarks/bench_friction.py [SWEEP_DIR]

Measures the time to identify friction of six joints and prints it against a
named baseline measured in the same run: the same fits with cvxpy solving
*every* inner least-squares problem (no unconstrained least-squares shortcut,
see arcollide/friction/fit.py). Medians of repeated runs.

With SWEEP_DIR (a directory of simulated ``sweep_<joint>.<fmt>`` logs with
``.truth.toml`` files, as ``arcollide simulate sweeps`` or ``data/`` hold),
the logs are read, timed and fitted, and each joint's fitted curve is compared
with the true steady-state LuGre curve (3 % RMS accuracy bar). Without it,
six synthetic sweeps (arcollide.friction.synthetic) are used.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

from arcollide.friction import analysis as analysis_mod
from arcollide.friction import fit as fit_mod
from arcollide.friction.synthetic import relative_rms_error, sweep_log

REPEATS = 3


def _synthetic_logs():
    truths = [
        {"Fc": 9.0, "Fs": 13.0, "vs": 0.06, "delta": 2.0, "sigma2": 8.0},
        {"Fc": 11.0, "Fs": 20.0, "vs": 0.08, "delta": 1.5, "sigma2": 12.0},
        {"Fc": 7.0, "Fs": 10.0, "vs": 0.07, "delta": 2.0, "sigma2": 6.0},
        {"Fc": 2.5, "Fs": 3.3, "vs": 0.10, "delta": 2.0, "sigma2": 2.5},
        {"Fc": 0.6, "Fs": 0.7, "vs": 0.10, "delta": 2.0, "sigma2": 5.0},
        {"Fc": 1.2, "Fs": 1.6, "vs": 0.08, "delta": 2.0, "sigma2": 1.5},
    ]
    logs = [sweep_log("stribeck", tr, joint=j, n_joints=6, seed=j) for j, tr in enumerate(truths)]
    return logs, {f"joint_{j + 1}": tr for j, tr in enumerate(truths)}, None


def _sweep_dir(directory: Path):
    from arcollide.logs import expand_log_paths, read_log
    from arcollide.robot import load_robot
    from arcollide.sim.output import read_truth

    robot = load_robot(Path(__file__).resolve().parents[2] / "configs" / "ar10.toml")
    paths = [p for p in expand_log_paths([directory]) if p.stem.startswith("sweep_")]
    t0 = time.perf_counter()
    logs = [read_log(p, robot=robot) for p in paths]
    print(f"read {len(paths)} logs in {time.perf_counter() - t0:.2f} s")
    truths = {}
    for p in paths:
        truth = read_truth(p.with_name(p.stem + ".truth.toml"))
        joint = truth["sweep"]["joint"]
        tr = truth["friction"][joint]
        truths[joint] = {"Fc": tr["fc"], "Fs": tr["fs"], "vs": tr["vs"], "delta": tr["delta"],
                         "sigma2": tr["sigma2"]}
    return logs, truths, analysis_mod.robot_gravity(robot)


def _time(fn) -> tuple[float, object]:
    times, out = [], None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    if len(sys.argv) > 1:
        logs, truths, gravity = _sweep_dir(Path(sys.argv[1]))
    else:
        logs, truths, gravity = _synthetic_logs()

    def run():
        return analysis_mod.fit_friction(logs, gravity=gravity)

    t_fast, result = _time(run)
    original = fit_mod._InnerSolver.solve

    def cvxpy_always(self, B, f):
        self.B.value = B
        self.f.value = f
        self.problem.solve(solver=fit_mod.cp.CLARABEL)
        theta = np.asarray(self.theta.value, dtype=float)
        return theta, self.loss(B @ theta - f)

    fit_mod._InnerSolver.solve = cvxpy_always
    try:
        t_base, _ = _time(run)
    finally:
        fit_mod._InnerSolver.solve = original

    n = len(result.joints)
    print(f"joints identified: {n} ({', '.join(result.joints)})")
    print(f"fit-friction, {n} joints: median {t_fast:.2f} s over {REPEATS} runs")
    print(f"baseline 'cvxpy for every inner solve': median {t_base:.2f} s")
    print(f"ratio baseline / fit-friction: {t_base / t_fast:.1f}x")
    print()
    print(f"{'joint':8s} {'chosen':16s} {'err chosen':>10s} {'err paper':>10s} {'levels':>6s} {'rms N m':>8s}")
    worst = 0.0
    for name, a in result.joints.items():
        tr = truths.get(name)
        if tr is None:
            continue
        lo, hi = float(a.speeds.min()), float(a.speeds.max())
        err = relative_rms_error(a.chosen, a.fit.params, "stribeck", tr, lo, hi)
        err_paper = relative_rms_error("paper", a.fits["paper"].params, "stribeck", tr, lo, hi)
        worst = max(worst, err)
        print(f"{name:8s} {a.chosen:16s} {100 * err:9.2f}% {100 * err_paper:9.2f}% "
              f"{len(a.levels):6d} {a.fit.rms:8.4f}")
    print(f"worst relative RMS error of the chosen model: {100 * worst:.2f}% (bar: 3 %)")


if __name__ == "__main__":
    main()
