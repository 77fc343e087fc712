"""Benchmark of ``arcollide tune``: search speed and the accuracy bar of issue 7.

Run as a script (not collected by pytest)::

    python tests/benchmarks/bench_tune.py [--data DIR] [--jobs 2] [--candidates 1000] [--part speed,bar]
                                          [--sensors clean|realistic]

Data (made once into DIR with ``arcollide.sim``, one true arm, truth seed 0,
with the ``--sensors`` model: ``clean``, or ``realistic``, a real arm's
velocity noise, late stamps and dropped samples, :mod:`arcollide.sim.sensors`):

* ``train``: 12 x 60 s logs with 6 collisions each (seed 11) and 30 x 120 s
  collision-free logs (seed 11; 72 min in all, 71 min of quiet time). The
  26 min this set had before missed rare quiet-time peaks (the elbow
  creeping to rest after a stop): the detector tuned on them alarmed 4 times
  in the 40 held-out minutes, and 9 of 84 held-out logs of four seeds held a
  peak over its elbow threshold. An hour of ordinary motion is what
  commissioning records anyway;
* ``test``: 8 x 60 s logs with 6 collisions each and 16 x 120 s collision-free
  logs (32 min; seed 22);
* friction: ``fit-friction`` on the bundled ``data/`` sweeps (same true arm).

Speed: ``tune`` with ``--candidates`` candidates over the ``train`` logs
(72 min at 1 kHz, 6 joints), ``--jobs`` workers; printed with the
search time per hour of log and against the named baseline *naive*: every
candidate run through ``arcollide.detect`` (observer, rate, gate, events) on
the whole log, measured on 3 candidates in the same run (median per
candidate) and scaled to the candidate count.

Bar: ``fit-model`` on ``train`` (unless ``--robot`` names a model), ``tune``
on ``train`` with that model and the selected detector scored on ``test``
exactly as ``arcollide evaluate`` scores it; prints recall per peak
external torque bin and motion phase, false alarms in the collision-free
minutes, hard-impact delays, the ablation, and PASS/FAIL per bar item.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
ROBOT = ROOT / "configs" / "ar10.toml"


def make_data(data: Path, jobs: int, sensors: str = "clean") -> None:
    from arcollide.robot import load_robot
    from arcollide.sim import SimSettings, make_true_robot, sensor_model, simulate_collisions

    robot = make_true_robot(load_robot(ROBOT), robot_seed=0)
    settings = SimSettings(sensors=sensor_model(sensors))
    plan = [("train", 11, 12, 30), ("test", 22, 8, 16)]
    for split, seed, n_coll, n_free in plan:
        out = data / split
        if len(list(out.glob("collisions_*.mcap"))) < n_coll:
            simulate_collisions(robot, out, n_logs=n_coll, duration=60.0, n_collisions=6, seed=seed, jobs=jobs,
                                settings=settings)
        if len(list(out.glob("free_*.mcap"))) < n_free:
            simulate_collisions(robot, out, n_logs=n_free, duration=120.0, seed=seed, free=True, jobs=jobs,
                                settings=settings)
    friction = data / "friction.toml"
    if not friction.is_file():
        sweeps = sorted(str(p) for p in (ROOT / "data").glob("sweep_joint_*.mcap"))
        exe = Path(sys.executable).parent / "arcollide"
        subprocess.run([str(exe), "fit-friction", *sweeps, "--robot", str(ROBOT),
                        "--out", str(friction)], check=True, cwd=ROOT, stdout=subprocess.DEVNULL)


def logs_of(data: Path, split: str) -> list[Path]:
    return sorted((data / split).glob("*.mcap"))


def duration_of(paths) -> float:
    from arcollide.logs import read_log

    return sum(read_log(p).duration for p in paths)


def naive_per_candidate(paths, friction_path, candidates) -> float:
    """Median seconds per candidate when every candidate runs arcollide.detect on every log."""
    from arcollide.detect.pipeline import compute_signals, detect_events
    from arcollide.friction import load_friction
    from arcollide.robot import load_robot
    from arcollide.tune import read_tune_log
    from arcollide.tune.detector import candidate_config
    from arcollide.tune.levels import CriterionLevels

    model, friction = load_robot(ROBOT), load_friction(friction_path)
    logs = [read_tune_log(p, model, friction) for p in paths]
    times = []
    for cand in candidates:
        thr = CriterionLevels({c: np.full(model.n, 1e9) for c in cand.criteria})
        cfg = candidate_config(cand, thr, model.joint_names)
        t0 = time.perf_counter()
        for tl in logs:
            detect_events(compute_signals(tl.terms, cfg), cfg)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def search_space(name: str):
    """``default``: tune's own; ``one-filter``: the rate searched as before the second-order estimate and the
    per-joint choice (first order, T of 10 and 20 ms, one K and T for every joint)."""
    from arcollide.tune import SearchSpace

    if name == "one-filter":
        return SearchSpace(rate_filters_s=[0.01, 0.02], rate_estimates=["first_order"], per_joint_rate_filters=False)
    return SearchSpace()


def speed(data: Path, jobs: int, n_candidates: int, space: str = "default") -> None:
    from arcollide.tune import TuneOptions, enumerate_candidates, tune_files

    paths = logs_of(data, "train")
    hours = duration_of(paths) / 3600.0
    t0 = time.perf_counter()
    result = tune_files(paths, ROBOT, data / "friction.toml", (), search_space(space),
                        TuneOptions(max_candidates=n_candidates, jobs=jobs, progress=False))
    total = time.perf_counter() - t0
    ts = result.summary["search"]["time_s"]
    n = result.summary["search"]["candidates"]
    search = ts["statistics"] + ts["scoring"]
    print(f"speed: {n} candidates ({space} search space) over {hours * 60:.1f} min of 1 kHz 6-joint logs "
          f"({len(paths)} logs), jobs={jobs}")
    print(f"  search (model terms once per log + every candidate's quiet maxima and window detection): {search:.1f} s"
          f"  = {search / hours:.1f} s per hour of log (bar: < 60 s)")
    print(f"  presliding distances estimated once before the search: {ts.get('presliding', 0.0):.1f} s")
    print(f"  exact check, leave-one-log-out and ablation: {ts['exact_evaluation']:.1f} s; whole run {total:.1f} s")
    # the presliding distances tune estimated, as the search used them
    cands = enumerate_candidates(search_space(space), n_candidates,
                                 presliding=result.summary["search"]["presliding"]["distance_rad"].items())
    sample = [cands[i] for i in np.linspace(0, len(cands) - 1, 3).astype(int)]
    naive = naive_per_candidate(paths, data / "friction.toml", sample) * n
    print(f"  baseline naive (arcollide.detect per candidate, whole logs, 3 measured, x{n}): {naive:.1f} s;"
          f" tune's search is {naive / search:.1f}x faster")


def identified_model(data: Path, jobs: int) -> Path:
    """``fit-model`` on the train logs (every fourth held apart), made once into DATA."""
    out = data / "identified.toml"
    if not out.is_file():
        exe = Path(sys.executable).parent / "arcollide"
        subprocess.run([str(exe), "fit-model", *map(str, logs_of(data, "train")), "--robot", str(ROBOT),
                        "--friction", str(data / "friction.toml"), "--out", str(out), "--jobs", str(jobs)],
                       check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return out


def bar(data: Path, jobs: int, n_candidates: int, robot: Path | None = None, save: Path | None = None,
        space: str = "default") -> None:
    from arcollide.tune import TuneOptions, format_summary, tune_files, write_result

    train, test = logs_of(data, "train"), logs_of(data, "test")
    if robot is None:
        robot = identified_model(data, jobs)
        print(f"bar: robot model {robot} (fit-model on the train logs)", flush=True)
    else:
        print(f"bar: robot model {robot}", flush=True)
    result = tune_files(train, robot, data / "friction.toml", test, search_space(space),
                        TuneOptions(max_candidates=n_candidates, jobs=jobs, progress=False))
    s = result.summary
    if save is not None:
        print(f"wrote {write_result(result, save)}")
    print(format_summary(s))
    held = s["selected"]["holdout"]
    bins = held["recall_by_peak_tau_ext"]
    free_min = sum(1 for p in test if p.name.startswith("free")) * 2.0
    print("bar (held-out set, other seeds):")
    big = [bins[b] for b in ("20-50", ">50")]
    n_big, d_big = sum(b["collisions"] for b in big), sum(b["detected"] for b in big)
    mid = bins["10-20"]
    hard = held["hard_impact_delay_ms"]
    hard_text = "-" if hard is None else f"{hard['median']:.1f} / {hard['p95']:.1f} ms (n={hard['n']})"
    checks = [
        (f"every collision >= 20 N m detected: {d_big}/{n_big}", n_big > 0 and d_big == n_big),
        (f">= 90 % of 10-20 N m detected: {mid['detected']}/{mid['collisions']}",
         mid["collisions"] > 0 and mid["detected"] >= 0.9 * mid["collisions"]),
        (f"no false alarm in {held['free_motion_s'] / 60:.1f} min of collision-free motion "
         f"({free_min:.0f} min in collision-free logs): {held['false_alarms']} false alarms",
         held["false_alarms"] == 0 and held["free_motion_s"] >= 1800.0),
        (f"hard impacts (>= 20 N m) median delay <= 15 ms, p95 <= 40 ms: {hard_text}",
         hard is not None and hard["median"] <= 15.0 and hard["p95"] <= 40.0),
    ]
    for text, ok in checks:
        print(f"  {'PASS' if ok else 'FAIL'}  {text}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("/tmp/arcollide-bench-tune"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--candidates", type=int, default=1000)
    ap.add_argument("--part", default="speed,bar")
    ap.add_argument("--space", choices=("default", "one-filter"), default="default",
                    help="Search space: tune's default, or the rate as searched before the second-order estimate "
                         "and the per-joint choice (first order, 10 and 20 ms, one K and T).")
    ap.add_argument("--sensors", choices=("clean", "realistic"), default="clean",
                    help="Sensor model of the logs made into --data (a set made with the other model is not remade: "
                         "keep one --data per model).")
    ap.add_argument("--no-generate", action="store_true", help="Use the logs already in --data as they are.")
    ap.add_argument("--save", type=Path, help="Write the bar's tuned detector TOML here (summary JSON beside it).")
    ap.add_argument("--robot", type=Path, default=None,
                    help="Robot model for the bar part (default: fit-model on the train logs, made once into "
                         "--data; configs/ar10.toml for the nominal model).")
    args = ap.parse_args()
    if not args.no_generate:
        make_data(args.data, args.jobs, args.sensors)
    parts = args.part.split(",")
    if "bar" in parts:
        bar(args.data, args.jobs, args.candidates, args.robot, args.save, args.space)
    if "speed" in parts:
        speed(args.data, args.jobs, args.candidates, args.space)


if __name__ == "__main__":
    main()
