"""Observer model terms (p, g, C^T q') for many samples: batched vs a pinocchio loop.

Baseline: a Python loop calling pinocchio per sample (crba for p = M q',
computeGeneralizedGravity, computeCoriolisMatrix for C^T q'), timed on a slice
and scaled to the full count. Candidate: arcollide.robot.dynamics.observer_terms
on all samples at once, as arcollide runs it (the compiled kernel where it was
built), and the numpy kernel it falls back to, alternately in the same run.
Prints medians of repeated runs and their ratios.

Run: python tests/benchmarks/bench_dynamics.py [--samples 1000000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from arcollide.robot import load_robot  # noqa: E402
from arcollide.robot import dynamics  # noqa: E402
from arcollide.robot.dynamics import observer_terms  # noqa: E402
from tests.pinocchio_reference import pinocchio_from_model  # noqa: E402


def pinocchio_loop(pm, q, dq):
    data = pm.createData()
    reflected = np.diag(pm.reflected)  # the drives' reflected inertia (tests/pinocchio_reference.py)
    out = np.empty((3,) + q.shape)
    for k, (qi, dqi) in enumerate(zip(q, dq)):
        mass = pin.crba(pm, data, qi)
        mass = np.triu(mass) + np.triu(mass, 1).T + reflected
        out[0, k] = mass @ dqi
        out[1, k] = pin.computeGeneralizedGravity(pm, data, qi)
        out[2, k] = pin.computeCoriolisMatrix(pm, data, qi, dqi).T @ dqi
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--loop-samples", type=int, default=20_000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    model = load_robot(ROOT / "configs" / "ar10.toml")
    pm = pinocchio_from_model(model)
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (args.samples, model.n))
    dq = rng.uniform(-2, 2, (args.samples, model.n))

    kernel = dynamics.compiled_kernel()
    loop_times, batch_times, numpy_times = [], [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        ref = pinocchio_loop(pm, q[: args.loop_samples], dq[: args.loop_samples])
        loop_times.append((time.perf_counter() - t0) * args.samples / args.loop_samples)
        t0 = time.perf_counter()
        terms = observer_terms(model, q, dq)
        batch_times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        by_numpy = dynamics._evaluate(model, dynamics._observer, (q, dq), "vecs")
        numpy_times.append(time.perf_counter() - t0)
    del by_numpy
    k = args.loop_samples
    for name, ours, theirs in zip(("p", "g", "C^T q'"), (terms.p, terms.g, terms.coriolis_t), ref):
        err = np.max(np.abs(ours[:k] - theirs)) / max(1.0, np.max(np.abs(theirs)))
        print(f"max relative difference in {name} vs pinocchio: {err:.2e}")
    loop, batch = statistics.median(loop_times), statistics.median(batch_times)
    by_numpy = statistics.median(numpy_times)
    print(f"samples: {args.samples}, repeats: {args.repeats} (medians)")
    print(f"baseline pinocchio per-sample loop: {loop:8.2f} s  (timed on {k} samples, scaled)")
    print(f"arcollide observer_terms, batched: {batch:8.2f} s  "
          f"({'the compiled kernel' if kernel is not None else 'the numpy kernel: the compiled one is not built'})")
    print(f"arcollide's numpy kernel:          {by_numpy:8.2f} s")
    print(f"speed-up ratio: {loop / batch:.1f}x against pinocchio's loop, {by_numpy / batch:.1f}x against the "
          f"numpy kernel")


if __name__ == "__main__":
    main()
