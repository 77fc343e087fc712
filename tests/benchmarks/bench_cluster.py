"""Benchmark of ``--scheduler``: tune and evaluate on a dask LocalCluster of this machine.

Run as a script (not collected by pytest)::

    python tests/benchmarks/bench_cluster.py [--data DIR] [--hours 8] [--log-minutes 10]
        [--eval-logs 50] [--eval-seconds 60] [--candidates 1000] [--part tune,evaluate]

Data (made once into DIR with ``arcollide.sim``, one true arm, truth seed 0,
and reused by every later run with the same sizes):

* ``train/``: ``--hours`` of 1 kHz logs, ``--log-minutes`` each, half with
  collisions (3 per minute, seed 31), half collision-free (seed 32);
* ``eval/``: ``--eval-logs`` logs of ``--eval-seconds`` each, half with
  collisions (seed 41), half collision-free (seed 42);
* friction: ``fit-friction`` on the bundled ``data/`` sweeps (same true arm).

Tune (``--part tune``): ``tune`` over ``train/`` with ``--candidates``
candidates, run four ways in this one run: in this process (``--jobs 1``,
the baseline the overhead is measured against), with ``--jobs 2``
(process pool), and on a LocalCluster of 1 and of 2 workers. Printed: the
wall time of each, the speed-up of 2 workers over 1 (bar: >= 1.7), whether
the cluster's detector files are the same as the ``--jobs 2`` one (bar),
and the scheduler's overhead two ways: (a) the wall time of the cluster
phases beyond the least their tasks could take on the workers (the larger
of summed compute / workers and the longest task, per phase; what is left
is the scheduler, serialization and transfers; bar: under 5 %), and (b) the
1-worker cluster run against the in-process run (which also counts reading
each log again for the exact evaluation, which a cluster must do).

Evaluate (``--part evaluate``): ``evaluate --json`` over ``eval/`` in this
process, on a 2-worker LocalCluster undisturbed, and again with one worker
killed (SIGKILL) half way through; bar: the three JSON documents are
identical. Also the evaluation cost per hour of log. The detector: the tune
part's (``--jobs 2``), or ``--detector FILE``, else one tuned on ``train/``.

Last, the costs per hour of log and what a nightly evaluation of 800 hours
and a monthly retune of 240 hours cost in cores and minutes on N workers,
on paper, from the measured per-hour figures.

Generating the data is the slow part: 18-25 s of one core per simulated
minute (8 h and the 50 evaluation logs: 112 min on two shared cores, 6 GB of
MCAP); the tune runs then take about an hour (51 min for the three of
``--no-inprocess``). The in-process tune keeps every log's model terms in
memory (0.55 GB per hour of log) beside every log's statistics (the client
of the cluster runs, which holds those, peaked at 8.8 GB for the 8 h);
``--no-inprocess`` leaves it out (and overhead (b) with it).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
ROBOT = ROOT / "configs" / "ar10.toml"
FLEET_NIGHTLY_H = 800.0
"""100 cobots x 8 hours a day."""
RETUNE_H = 240.0
"""One cell's month of logs (8 hours x 30 days)."""


def make_data(data: Path, hours: float, log_minutes: float, eval_logs: int, eval_seconds: float, jobs: int) -> None:
    from arcollide.robot import load_robot
    from arcollide.sim import make_true_robot, simulate_collisions

    robot = make_true_robot(load_robot(ROBOT), robot_seed=0)
    n_train = max(2, round(hours * 60 / log_minutes))
    duration = log_minutes * 60.0
    plan = [
        (data / "train", (n_train + 1) // 2, n_train // 2, duration, max(1, int(3 * log_minutes)), 31),
        (data / "eval", (eval_logs + 1) // 2, eval_logs // 2, eval_seconds,
         max(1, min(3, int((eval_seconds - 4.5) // 3))), 41),
    ]
    for out, n_coll, n_free, dur, n_per_log, seed in plan:
        if len(list(out.glob("collisions_*.mcap"))) < n_coll:
            print(f"simulating {n_coll} x {dur:.0f} s collision logs into {out} ...", flush=True)
            simulate_collisions(robot, out, n_logs=n_coll, duration=dur, n_collisions=n_per_log, seed=seed,
                                force_range=(20.0, 150.0), jobs=jobs)
        if len(list(out.glob("free_*.mcap"))) < n_free:
            print(f"simulating {n_free} x {dur:.0f} s collision-free logs into {out} ...", flush=True)
            simulate_collisions(robot, out, n_logs=n_free, duration=dur, seed=seed + 1, free=True, jobs=jobs)
    friction = data / "friction.toml"
    if not friction.is_file():
        sweeps = sorted(str(p) for p in (ROOT / "data").glob("sweep_joint_*.mcap"))
        exe = Path(sys.executable).parent / "arcollide"
        subprocess.run([str(exe), "fit-friction", *sweeps, "--robot", str(ROBOT), "--out", str(friction)],
                       check=True, cwd=ROOT, stdout=subprocess.DEVNULL)


def logs_in(directory: Path) -> list[Path]:
    return sorted(directory.glob("*.mcap"))


def hours_of(paths) -> float:
    from arcollide.logs import read_log

    return sum(read_log(p).duration for p in paths) / 3600.0


class TaskClock:
    """The cluster's parallel phases (wall clock) and the compute time of the tasks in each.

    The scheduler's overhead of a phase is its wall time beyond the least
    any scheduler could take for its tasks on its workers: the larger of
    their summed compute time / workers and the longest task (a phase of
    fewer tasks than workers leaves workers idle whatever schedules it).
    """

    def __init__(self, cluster) -> None:
        from distributed import get_task_stream

        self.cluster = cluster
        self.stream = get_task_stream(client=cluster.client)
        self.stream.__enter__()
        self.phases: list[tuple[float, float]] = []
        for name in ("map", "grouped_map"):
            self._wrap(name)

    def _wrap(self, name: str) -> None:
        inner = getattr(self.cluster, name)

        def timed(*args, **kwargs):
            t0 = time.time()
            try:
                return inner(*args, **kwargs)
            finally:
                self.phases.append((t0, time.time()))

        setattr(self.cluster, name, timed)

    def summary(self, workers: int) -> dict:
        """Phase wall, task compute, the least possible wall and the overhead share, s."""
        self.stream.__exit__(None, None, None)
        computes = []
        for task in self.stream.data:
            for ss in task.get("startstops", ()):
                if ss["action"] == "compute":
                    computes.append((ss["start"], ss["stop"] - ss["start"]))
        wall = compute = least = 0.0
        for t0, t1 in self.phases:
            inside = [d for s, d in computes if t0 <= s <= t1]
            wall += t1 - t0
            compute += sum(inside)
            least += max(sum(inside) / workers, max(inside, default=0.0))
        return {"phase_wall_s": wall, "compute_s": compute, "least_wall_s": least,
                "overhead": (wall - least) / wall if wall > 0 else 0.0,
                "busy": compute / (wall * workers) if wall > 0 else 0.0}


def tune_once(paths, friction: Path, out: Path, candidates: int, jobs: int = 1, scheduler: str | None = None,
              clock: list | None = None, phases: dict | None = None) -> float:
    """Wall seconds of one tune run writing ``out`` (its own phase times into ``phases``)."""
    from arcollide._parallel import active_cluster, using_scheduler
    from arcollide.tune import TuneOptions, tune_files, write_result

    opts = TuneOptions(max_candidates=candidates, jobs=jobs, progress=False)
    t0 = time.perf_counter()
    with using_scheduler(scheduler, jobs):
        tc = TaskClock(active_cluster()) if scheduler is not None else None
        result = tune_files(paths, ROBOT, friction, options=opts)
        if tc is not None and clock is not None:
            clock.append(tc.summary(active_cluster().workers))
    wall = time.perf_counter() - t0
    write_result(result, out)
    if phases is not None:
        phases.update(result.summary["search"]["time_s"])
    return wall


def part_tune(data: Path, candidates: int, hours: float, inprocess: bool = True) -> dict:
    from arcollide._cluster import Cluster

    paths = logs_in(data / "train")
    friction = data / "friction.toml"
    res = {}
    print(f"tune: {len(paths)} logs, {hours:.2f} h, {candidates} candidates", flush=True)
    def show(name: str, wall: float, ph: dict) -> None:
        print(f"  {name:<30} {wall:8.1f} s  (" + ", ".join(f"{k} {v:.1f}" for k, v in ph.items()) + ")",
              flush=True)

    res["phases"] = {}
    for name, jobs in (("inprocess", 1), ("jobs2", 2))[0 if inprocess else 1:]:
        ph: dict = {}
        res[f"{name}_s"] = tune_once(paths, friction, data / f"det_{name}.toml", candidates, jobs=jobs, phases=ph)
        res["phases"][name] = ph
        show("in this process (--jobs 1):" if jobs == 1 else "--jobs 2 (process pool):", res[f"{name}_s"], ph)
    clocks = {}
    for workers in (1, 2):
        with Cluster("local", workers=workers) as cluster:
            clock: list = []
            ph = {}
            res[f"cluster{workers}_s"] = tune_once(paths, friction, data / f"det_cluster{workers}.toml", candidates,
                                                   scheduler=cluster.scheduler_address, clock=clock, phases=ph)
            clocks[workers] = clock[0]
            res["phases"][f"cluster{workers}"] = ph
        show(f"LocalCluster, {workers} worker(s):", res[f"cluster{workers}_s"], ph)
    same = {w: (data / f"det_cluster{w}.toml").read_bytes() == (data / "det_jobs2.toml").read_bytes() for w in (1, 2)}
    res["same_detector"] = all(same.values())
    res["speedup_2_over_1"] = res["cluster1_s"] / res["cluster2_s"]
    clock = clocks[2]
    res["overhead_tasks"] = clock["overhead"]
    res["cluster2_phases"] = clock
    # the workers' share only (the 1-worker run's statistics and exact evaluation phases): presliding and
    # scoring run on the client whatever the number of workers, and on_paper adds them on their own
    ph1 = res["phases"]["cluster1"]
    res["tune_core_s_per_hour"] = (ph1["statistics"] + ph1["exact_evaluation"]) / hours
    res["train_hours"] = hours
    print(f"  detector files of the cluster runs == --jobs 2: {same}  [bar: True] "
          f"{'PASS' if res['same_detector'] else 'FAIL'}")
    print(f"  speed-up 2 workers over 1: {res['speedup_2_over_1']:.2f}x  [bar: >= 1.7] "
          f"{'PASS' if res['speedup_2_over_1'] >= 1.7 else 'FAIL'}")
    print(f"  scheduler overhead (a), 2 workers: cluster phases' wall beyond the least their tasks need: "
          f"{100 * res['overhead_tasks']:.1f} %  [bar: < 5 %] {'PASS' if res['overhead_tasks'] < 0.05 else 'FAIL'}")
    print(f"      ({clock['compute_s']:.1f} s of task compute in {clock['phase_wall_s']:.1f} s of cluster phases, "
          f"least possible {clock['least_wall_s']:.1f} s; workers busy {100 * clock['busy']:.0f} % of the phases; "
          f"the rest of the {res['cluster2_s']:.1f} s run is on the client)")
    if inprocess:
        res["overhead_vs_inprocess"] = res["cluster1_s"] / res["inprocess_s"] - 1.0
        print(f"  overhead (b) 1-worker cluster vs in this process: {100 * res['overhead_vs_inprocess']:+.1f} % "
              "(includes reading logs again for the exact evaluation)")
    return res


def evaluate_json(paths, friction: Path, detector: Path, scheduler: str | None = None,
                  during=None) -> tuple[dict, float]:
    from arcollide._parallel import using_scheduler
    from arcollide._serialize import to_json
    from arcollide.detect.run import evaluate_outcomes, run_files

    t0 = time.perf_counter()
    with using_scheduler(scheduler, 1):
        if during is not None:
            during()
        outcomes = run_files(paths, ROBOT, friction, detector, evaluate=True)
    wall = time.perf_counter() - t0
    doc = evaluate_outcomes(outcomes).as_dict()
    return json.loads(to_json(doc)), wall


def part_evaluate(data: Path, detector: Path | None = None) -> dict:
    from arcollide._cluster import Cluster

    paths = logs_in(data / "eval")
    friction = data / "friction.toml"
    if detector is None:
        detector = next((data / n for n in ("det_jobs2.toml", "det_cluster2.toml") if (data / n).is_file()), None)
    if detector is None:
        detector = data / "det_eval.toml"
        tune_once(logs_in(data / "train"), friction, detector, 200, jobs=2)
    hours = hours_of(paths)
    print(f"evaluate: {len(paths)} logs, {hours:.2f} h", flush=True)
    ref, t_here = evaluate_json(paths, friction, detector)
    print(f"  in this process:              {t_here:8.1f} s", flush=True)
    res = {"evaluate_short_logs_core_s_per_hour": t_here / hours}
    train = logs_in(data / "train")
    _, t_train = evaluate_json(train, friction, detector)
    res["evaluate_core_s_per_hour"] = t_train / hours_of(train)
    print(f"  per hour of log: {res['evaluate_core_s_per_hour']:.1f} s over train/ "
          f"({res['evaluate_short_logs_core_s_per_hour']:.1f} s over these short logs)", flush=True)
    with Cluster("local", workers=2) as cluster:
        address = cluster.scheduler_address
        evaluate_json(paths[:2], friction, detector, address)  # warm-up: imports on the workers
        calm, t_calm = evaluate_json(paths, friction, detector, address)
        print(f"  LocalCluster, 2 workers:      {t_calm:8.1f} s", flush=True)
        pids = list(cluster.client.run(os.getpid).values())
        killed = []

        def kill_half_way():
            def kill():
                time.sleep(t_calm / 2)
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
            threading.Thread(target=kill, daemon=True).start()

        hit, t_hit = evaluate_json(paths, friction, detector, address, during=kill_half_way)
        print(f"  the same, worker {pids[0]} killed after {t_calm / 2:.1f} s: {t_hit:8.1f} s", flush=True)
    res["identical"] = bool(killed) and hit == calm == ref
    print(f"  JSON identical (in process, cluster, cluster with a killed worker): {hit == calm == ref} "
          f"(killed: {bool(killed)})  [bar: True] {'PASS' if res['identical'] else 'FAIL'}")
    res["speedup_eval_2"] = t_here / t_calm
    return res


def on_paper(res: dict, candidates: int) -> None:
    print("on paper, from the measured per-hour figures (one core each; N workers, perfect split):")
    ev = res.get("evaluate_core_s_per_hour")
    tu = res.get("tune_core_s_per_hour")
    if ev is not None:
        core_h = FLEET_NIGHTLY_H * ev / 3600
        print(f"  evaluate: {ev:.1f} core-s per hour of log -> nightly {FLEET_NIGHTLY_H:.0f} h: {core_h:.2f} core-hours; "
              + ", ".join(f"{60 * core_h / n:.0f} min on {n}" for n in (2, 8, 32, 100)))
    if tu is not None:
        core_h = RETUNE_H * tu / 3600
        print(f"  tune ({candidates} candidates, a 1-worker cluster's worker phases): {tu:.1f} core-s per hour of log -> "
              f"retune of {RETUNE_H:.0f} h: {core_h:.1f} core-hours; "
              + ", ".join(f"{60 * core_h / n:.0f} min on {n}" for n in (2, 8, 32, 100)))
        ph = res["phases"]["cluster1"]
        hours = res["train_hours"]
        floor = RETUNE_H * ph["scoring"] / hours + ph["presliding"]
        print(f"  plus on the client alone: presliding {ph['presliding']:.0f} s (fixed) and scoring "
              f"{ph['scoring'] / hours:.1f} s per hour of log: {floor / 60:.0f} min for {RETUNE_H:.0f} h "
              "on any number of workers")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("/tmp/arcollide-bench-cluster"))
    ap.add_argument("--hours", type=float, default=8.0)
    ap.add_argument("--log-minutes", type=float, default=10.0)
    ap.add_argument("--eval-logs", type=int, default=50)
    ap.add_argument("--eval-seconds", type=float, default=60.0)
    ap.add_argument("--candidates", type=int, default=1000)
    ap.add_argument("--jobs", type=int, default=2, help="processes for making the data")
    ap.add_argument("--part", default="tune,evaluate")
    ap.add_argument("--no-inprocess", action="store_true", help="skip the in-process tune (memory)")
    ap.add_argument("--detector", type=Path, default=None,
                    help="detector for --part evaluate (default: the tune part's, else one tuned on train/)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    make_data(args.data, args.hours, args.log_minutes, args.eval_logs, args.eval_seconds, args.jobs)
    print(f"data ready in {time.perf_counter() - t0:.0f} s: {args.data}", flush=True)
    parts = set(args.part.split(","))
    res: dict = {}
    if "tune" in parts:
        res.update(part_tune(args.data, args.candidates, hours_of(logs_in(args.data / "train")),
                             inprocess=not args.no_inprocess))
    if "evaluate" in parts:
        res.update(part_evaluate(args.data, args.detector))
    on_paper(res, args.candidates)
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
