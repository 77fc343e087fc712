"""Benchmark of ``arcollide tune``: search speed and the accuracy bar of issue 7.

Run as a script (not collected by pytest)::

    python tests/benchmarks/bench_tune.py [--data DIR] [--jobs 2] [--candidates 1000] [--part speed,bar]
                                          [--sensors clean|realistic] [--residual-filters 0,0.02,0.1]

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

Virtual (``--part virtual,virtual-sensitivity,virtual-gates,virtual-speed``): ``fit-model`` on the
train ``free_*`` logs alone, ``tune`` on them alone (header-only labels: tune injects virtual collisions,
:mod:`arcollide.tune.virtual`) and the detector scored on the whole test set, simulated collisions; then
``arcollide sensitivity`` of it on the collision-free test logs against the recall measured per peak
joint torque bin; the same search with velocity-error gates allowed, each detector scored on held-out
virtual and simulated collisions side by side; and the wall and CPU time of ``arcollide tune`` there.

Bar: ``fit-model`` on ``train`` (unless ``--robot`` names a model), ``tune``
on ``train`` with that model and the selected detector scored on ``test``
exactly as ``arcollide evaluate`` scores it; prints recall per peak
external torque bin and motion phase, false alarms in the collision-free
minutes, hard-impact delays, the ablation, and PASS/FAIL per bar item.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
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
    from arcollide.logs import Reading
    from arcollide.robot import load_robot
    from arcollide.tune import read_tune_log
    from arcollide.tune.detector import candidate_config
    from arcollide.tune.levels import CriterionLevels

    model, friction = load_robot(ROBOT), load_friction(friction_path)
    logs = [read_tune_log(p, model, friction, Reading(TIME_BASE, VELOCITY)) for p in paths]
    times = []
    for cand in candidates:
        thr = CriterionLevels({c: np.full(model.n, 1e9) for c in cand.criteria})
        cfg = candidate_config(cand, thr, model.joint_names)
        t0 = time.perf_counter()
        for tl in logs:
            detect_events(compute_signals(tl.terms, cfg), cfg)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


RESIDUAL_FILTERS: list[float] | None = None
"""``--residual-filters``: the residual low-passes T_r searched, s (None: tune's default)."""
TIME_BASE = "auto"
"""tune's --time-base in every run here (``--time-base``)."""
VELOCITY = "auto"
"""tune's --velocity in every run here (``--velocity``)."""


def search_space(name: str):
    """``default``: tune's own; ``one-filter``: the rate searched as before the second-order estimate and the
    per-joint choice (first order, T of 10 and 20 ms, one K and T for every joint). ``--residual-filters``
    replaces the residual low-passes of either."""
    from arcollide.tune import SearchSpace

    extra = {} if RESIDUAL_FILTERS is None else {"residual_filters_s": list(RESIDUAL_FILTERS)}
    if name == "one-filter":
        return SearchSpace(rate_filters_s=[0.01, 0.02], rate_estimates=["first_order"], per_joint_rate_filters=False,
                           **extra)
    return SearchSpace(**extra)


def speed(data: Path, jobs: int, n_candidates: int, space: str = "default") -> None:
    from arcollide.tune import TuneOptions, enumerate_candidates, tune_files

    paths = logs_of(data, "train")
    hours = duration_of(paths) / 3600.0
    t0 = time.perf_counter()
    result = tune_files(paths, ROBOT, data / "friction.toml", (), search_space(space),
                        TuneOptions(max_candidates=n_candidates, jobs=jobs, progress=False, time_base=TIME_BASE,
                                    velocity=VELOCITY))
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
                        TuneOptions(max_candidates=n_candidates, jobs=jobs, progress=False, time_base=TIME_BASE,
                                    velocity=VELOCITY))
    s = result.summary
    if save is not None:
        print(f"wrote {write_result(result, save)}")
    print(format_summary(s))
    print_checks(s["selected"]["holdout"], test)


def print_checks(held: dict, test: Sequence[Path]) -> list[bool]:
    """PASS/FAIL of each bar item on the held-out figures (``held``: tune's ``holdout`` entry)."""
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
    return [ok for _, ok in checks]


# -- tuning on virtual collisions (collision-free logs only) -------------------------------------


def free_logs(data: Path, split: str) -> list[Path]:
    return sorted((data / split).glob("free_*.mcap"))


def free_model(data: Path, jobs: int) -> Path:
    """``fit-model`` on the collision-free train logs alone (what commissioning has), made once into DATA."""
    out = data / "identified_free.toml"
    if not out.is_file():
        exe = Path(sys.executable).parent / "arcollide"
        subprocess.run([str(exe), "fit-model", *map(str, free_logs(data, "train")), "--robot", str(ROBOT),
                        "--friction", str(data / "friction.toml"), "--out", str(out), "--jobs", str(jobs)],
                       check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return out


def virtual_bar(data: Path, jobs: int, n_candidates: int, robot: Path | None, velocity_error: bool = False,
                seed: int = 0):
    """tune on the train free_* logs alone (virtual collisions), scored on the whole test set (simulated)."""
    from arcollide.tune import TuneOptions, format_summary, tune_files, write_result

    train, test = free_logs(data, "train"), logs_of(data, "test")
    robot = robot or free_model(data, jobs)
    print(f"virtual: robot model {robot}; {len(train)} collision-free train logs, header-only labels; "
          f"velocity-error gates {'searched' if velocity_error else 'not searched (default)'}", flush=True)
    t0 = time.perf_counter()
    result = tune_files(train, robot, data / "friction.toml", test, search_space("default"),
                        TuneOptions(max_candidates=n_candidates, jobs=jobs, progress=False, seed=seed, time_base=TIME_BASE,
                                    velocity=VELOCITY,
                                    virtual_velocity_error=velocity_error))
    print(format_summary(result.summary))
    print(f"  (whole run {time.perf_counter() - t0:.1f} s)")
    print_checks(result.summary["selected"]["holdout"], test)
    name = "virtual_detector_ve.toml" if velocity_error else "virtual_detector.toml"
    write_result(result, data / name)
    (data / name).with_suffix(".json").write_text(json.dumps(result.summary, default=str) + "\n")
    print(f"wrote {data / name} and its summary beside it")
    return result, robot


def _recall_by_kind(metrics) -> dict:
    out = {}
    for m in metrics:
        for row in m.labels:
            e = out.setdefault(row.get("kind") or "unknown", [0, 0])
            e[0] += 1
            e[1] += int(bool(row["detected"]))
    return out


def virtual_gates(data: Path, jobs: int, n_candidates: int, robot: Path | None, seed: int = 0) -> None:
    """What a velocity-error gate learns from virtual collisions: the same detector on held-out virtual and
    held-out simulated collisions, for the best velocity-error-gated candidate and the selected one."""
    from arcollide.friction import load_friction
    from arcollide.logs import Reading
    from arcollide.robot import load_robot
    from arcollide.tune import read_tune_log
    from arcollide.tune.detector import candidate_config
    from arcollide.tune.scoring import exact_metrics
    from arcollide.tune.virtual import injected_tune_log, plan_training
    from arcollide.logs import Reading

    result, robot = virtual_bar(data, jobs, n_candidates, robot, velocity_error=True, seed=seed)
    model, friction = load_robot(robot), load_friction(data / "friction.toml")
    names = model.joint_names
    test = logs_of(data, "test")
    free = free_logs(data, "test")
    reading = Reading(TIME_BASE, VELOCITY)  # as the detectors were tuned
    plan = plan_training(free, [True] * len(free), model, None, seed + 1, 0.5, 0.5, 0.1, 0.2, True, "held out",
                         reading)
    virtual_logs = [injected_tune_log(src, log, model, friction) for src, log in zip(plan.sources, plan.logs)]
    simulated = [read_tune_log(p, model, friction, reading) for p in test if not p.name.startswith("free")]
    picks = [("selected", result.scores[0])]
    for kind in ("velocity_error", "target", "none"):
        best = next((s for s in result.scores if s.candidate.gate.kind == kind and s.candidate.kind != "torque"
                     and s.candidate.kind != "residual"), None)
        if best is not None:
            picks.append((f"best {kind} gate", best))
    print(f"held-out collisions: {plan.doc['injected']} virtual in the {len(free)} collision-free test logs, "
          f"{sum(len(l.labels) for l in simulated)} simulated in the collision logs")
    print("  detector                      gate                  training recall  held-out virtual: impact / push"
          "   held-out simulated: impact / push")
    for role, s in picks:
        cfg = candidate_config(s.candidate, s.thresholds, names, 0.2, 0.5)
        v = _recall_by_kind([exact_metrics(l, cfg) for l in virtual_logs])
        m = _recall_by_kind([exact_metrics(l, cfg) for l in simulated])
        g = s.candidate.gate
        gate = f"{g.kind} {g.threshold:g}/{g.hold_s:g}{' soft' if g.soft else ''}"

        def fmt(d, k):
            n, hit = d.get(k, [0, 0])
            return f"{hit}/{n} ({hit / n:.2f})" if n else "-"

        print(f"  {role:<28}  {gate:<20}  {s.detected}/{s.collisions} ({s.recall:.2f})   "
              f"{fmt(v, 'impact'):>14} / {fmt(v, 'push'):<14}   {fmt(m, 'impact'):>14} / {fmt(m, 'push')}")


def _torque_bin(peak: float) -> str:
    from arcollide.tune.data import torque_bin

    return torque_bin(peak)


SENSITIVITY_SET = ("sensitivity", 33, 30)
# the folder is named with the sensor model (``sensitivity_realistic``): the same logs for the same sensors
"""Folder, seed and number of 60 s logs (6 collisions each) of the simulated collisions the sensitivity
prediction is checked against: the 48 of the test set leave 6 to 22 collisions per torque bin, where a
binomial proportion is only known to +/- 0.2-0.4, wider than the 0.1 the check asks."""


def _wilson(hits: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion."""
    if n == 0:
        return float("nan"), float("nan")
    p = hits / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def simulated_recall(data: Path, jobs: int, detector: Path, robot: Path, sensors: str) -> dict:
    """Recall per peak-torque bin of a detector on the simulated collisions of :data:`SENSITIVITY_SET`
    (made once into DATA), exactly as ``evaluate`` scores it."""
    from arcollide.detect import load_detector
    from arcollide.friction import load_friction
    from arcollide.robot import load_robot
    from arcollide.sim import SimSettings, make_true_robot, sensor_model, simulate_collisions
    from arcollide.tune.data import TORQUE_BIN_NAMES, read_tune_log
    from arcollide.tune.scoring import exact_metrics

    folder, seed, n_logs = SENSITIVITY_SET
    out = data / f"{folder}_{sensors}"
    if len(list(out.glob("collisions_*.mcap"))) < n_logs:
        truth = make_true_robot(load_robot(ROBOT), robot_seed=0)
        simulate_collisions(truth, out, n_logs=n_logs, duration=60.0, n_collisions=6, seed=seed, jobs=jobs,
                            settings=SimSettings(sensors=sensor_model(sensors)))
    model, friction, cfg = load_robot(robot), load_friction(data / "friction.toml"), load_detector(detector)
    counts = {name: [0, 0] for name in TORQUE_BIN_NAMES}
    for path in sorted(out.glob("collisions_*.mcap")):
        for row in exact_metrics(read_tune_log(path, model, friction, cfg.reading), cfg).labels:
            if row["peak_tau_ext"] is not None:
                c = counts[_torque_bin(row["peak_tau_ext"])]
                c[0] += int(bool(row["detected"]))
                c[1] += 1
    return {name: {"detected": d, "collisions": n, "recall": d / n if n else None} for name, (d, n) in counts.items()}


SIMULATOR_CONTACTS = ["--hard-durations", "0.01,0.05", "--soft-durations", "0.2,2", "--soft-shapes", "push"]
"""The simulator's contacts (:mod:`arcollide.sim.collisions`: impacts of 10-50 ms, pushes of 0.2-2 s), for a
prediction of the same kind of collisions as the ones it is checked against."""


def _site_weighted(rows: list[dict], sites: dict[int, float]) -> float | None:
    """Detection probability of a bin's trial rows, each trial weighted by how often the simulator picks its
    contact link (links it never touches count 0). Every link gets the same trials, so within a bin a link's
    share of the trials is its share of that torque range: weight times count is the simulator's mix there."""
    weights = np.array([sites.get(r["link"], 0.0) for r in rows])
    if not weights.sum():
        return None
    return float(np.sum(weights * np.array([bool(r["detected"]) for r in rows])) / weights.sum())


def virtual_sensitivity(data: Path, jobs: int, robot: Path | None, trials: int = 20, sensors: str = "clean") -> None:
    """``arcollide sensitivity`` of the virtual-tuned detector on the collision-free test logs, per peak joint
    torque bin, against the recall that detector has on simulated collisions: the test set's, and the
    larger :data:`SENSITIVITY_SET` (with 95 % intervals); with the default contacts and the simulator's."""
    from arcollide.tune.data import TORQUE_BIN_NAMES

    robot = robot or free_model(data, jobs)
    detector = data / "virtual_detector.toml"
    summary = json.loads(detector.with_suffix(".json").read_text())
    free = free_logs(data, "test")
    exe = Path(sys.executable).parent / "arcollide"
    more = f"{SENSITIVITY_SET[2] * 6} more simulated collisions (seed {SENSITIVITY_SET[1]})"
    measured = {"test set": summary["selected"]["holdout"]["recall_by_peak_tau_ext"],
                more: simulated_recall(data, jobs, detector, robot, sensors)}
    runs = [("default contacts (hard 5-50 ms; pushes and clamps 0.3-2 s)", [], ["test set", more]),
            ("the simulator's contacts (impacts 10-50 ms, pushes 0.2-2 s)", SIMULATOR_CONTACTS, [more])]
    from arcollide.robot import load_robot
    from arcollide.sim.collisions import contact_sites

    sites: dict[int, float] = {}
    for site in contact_sites(load_robot(robot)):
        sites[site["link"]] = sites.get(site["link"], 0.0) + site["weight"]
    site_text = ", ".join(f"link {k} {w:.2f}" for k, w in sorted(sites.items()))
    for name, extra, against in runs:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            subprocess.run([str(exe), "sensitivity", *map(str, free), "--robot", str(robot), "--friction",
                            str(data / "friction.toml"), "--detector", str(detector), "--trials", str(trials),
                            "--out", tmp, "--jobs", str(jobs), *extra], check=True, cwd=ROOT,
                           stdout=subprocess.DEVNULL)
            doc = json.loads((Path(tmp) / "sensitivity.json").read_text())
        rows = doc["trial_rows"]
        print(f"sensitivity, {name}: {len(rows)} virtual trials on the {len(free)} collision-free test logs "
              f"({time.perf_counter() - t0:.0f} s), detector {detector.name}; per bin of the peak joint torque "
              "(largest over joints):")
        for label, weighted in [(a, False) for a in against] + ([(more, True)] if extra else []):
            held = measured[label]
            print(f"  against the {label}" + (", the prediction weighted per link as the simulator picks its "
                                              f"contact links ({site_text})" if weighted else "") + ":")
            print("  bin [N m]   predicted (sensitivity)     measured (simulated), 95 % interval      difference")
            for bin_name in TORQUE_BIN_NAMES:
                sel = [r for r in rows if _torque_bin(max(r["peak_tau_ext"])) == bin_name]
                hit = sum(1 for r in sel if r["detected"])
                pred = hit / len(sel) if sel else None
                if weighted:
                    pred = _site_weighted(sel, sites)
                meas = held[bin_name]
                rec = meas["recall"]
                lo, hi = _wilson(meas["detected"], meas["collisions"])
                diff = None if pred is None or rec is None else pred - rec
                ok = "" if diff is None else ("PASS" if abs(diff) <= 0.1 else "FAIL")
                count = f"{'weighted':>9}" if weighted else f"{hit:>4}/{len(sel):<4}"
                print(f"  {bin_name:<8}   {count} = {'-' if pred is None else f'{pred:.3f}':<5}      "
                      f"{meas['detected']:>3}/{meas['collisions']:<3} = {'-' if rec is None else f'{rec:.3f}':<5} "
                      f"[{lo:.2f}, {hi:.2f}]     {'-' if diff is None else f'{diff:+.3f}'}  {ok}")
        fa = doc["false_alarms"]["untouched"]
        print(f"  untouched collision-free test logs: {fa['alarms']} alarms in {fa['duration_s'] / 60:.1f} min")


def _cpu_of(cmd: list[str]) -> tuple[float, float]:
    """Wall and CPU time (user + system of the process and its workers) of one command, s."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as fh:
        subprocess.run(["/usr/bin/time", "-f", "%e %U %S", "-o", fh.name, *cmd], check=True, cwd=ROOT,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wall, user, system = (float(x) for x in fh.read().split()[-3:])
    return wall, user + system


def virtual_speed(data: Path, jobs: int, n_candidates: int, robot: Path | None, repeats: int = 3) -> None:
    """Wall and CPU time of ``arcollide tune`` on the collision-free train logs (virtual collisions), medians."""
    robot = robot or free_model(data, jobs)
    train = free_logs(data, "train")
    minutes = duration_of(train) / 60.0
    exe = Path(sys.executable).parent / "arcollide"
    walls, cpus, loads = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            loads.append(os.getloadavg()[0])
            wall, cpu = _cpu_of([str(exe), "tune", *map(str, train), "--robot", str(robot), "--friction",
                                 str(data / "friction.toml"), "--out", str(Path(tmp) / "d.toml"),
                                 "--max-candidates", str(n_candidates), "--jobs", str(jobs)])
            walls.append(wall)
            cpus.append(cpu)
            loads.append(os.getloadavg()[0])
    print(f"virtual speed: arcollide tune on {minutes:.1f} min of collision-free logs ({len(train)} logs), "
          f"{n_candidates} candidates, --jobs {jobs}, {repeats} runs")
    print(f"  wall {', '.join(f'{w:.1f}' for w in walls)} s: median {np.median(walls):.1f} s (bar: < 120 s)")
    print(f"  CPU (user + system, workers included) {', '.join(f'{c:.1f}' for c in cpus)} s: median "
          f"{np.median(cpus):.1f} s = {np.median(cpus) / 2:.1f} s on each of 2 cores")
    print(f"  1-minute load average before/after each run: {', '.join(f'{l:.1f}' for l in loads)} "
          f"(on {os.cpu_count()} cores)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path("/tmp/arcollide-bench-tune"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--candidates", type=int, default=1000)
    ap.add_argument("--part", default="speed,bar",
                    help="Comma-separated: speed, bar; virtual (tune on the train free_* logs alone, scored on "
                         "test), virtual-gates (velocity-error gates searched too: virtual against simulated "
                         "recall), virtual-sensitivity (after virtual: sensitivity against the measured recall), "
                         "virtual-speed (wall and CPU time, medians of 3).")
    ap.add_argument("--space", choices=("default", "one-filter"), default="default",
                    help="Search space: tune's default, or the rate as searched before the second-order estimate "
                         "and the per-joint choice (first order, 10 and 20 ms, one K and T).")
    ap.add_argument("--sensors", choices=("clean", "realistic"), default="clean",
                    help="Sensor model of the logs made into --data (a set made with the other model is not remade: "
                         "keep one --data per model).")
    ap.add_argument("--residual-filters", default=None,
                    help="Residual low-passes T_r searched, s, comma-separated (default: tune's).")
    ap.add_argument("--seed", type=int, default=0, help="tune's --seed for the virtual parts.")
    ap.add_argument("--time-base", choices=("stamps", "nominal", "auto"), default="auto",
                    help="tune's --time-base (default: tune's, auto); the detectors then run on it.")
    ap.add_argument("--velocity", choices=("log", "positions", "auto"), default="auto",
                    help="tune's --velocity (default: tune's, auto); the detectors then take it.")
    ap.add_argument("--no-generate", action="store_true", help="Use the logs already in --data as they are.")
    ap.add_argument("--save", type=Path, help="Write the bar's tuned detector TOML here (summary JSON beside it).")
    ap.add_argument("--robot", type=Path, default=None,
                    help="Robot model for the bar part (default: fit-model on the train logs, made once into "
                         "--data; configs/ar10.toml for the nominal model).")
    args = ap.parse_args()
    global RESIDUAL_FILTERS, TIME_BASE, VELOCITY
    TIME_BASE, VELOCITY = args.time_base, args.velocity
    if args.residual_filters is not None:
        RESIDUAL_FILTERS = [float(x) for x in args.residual_filters.split(",")]
    if not args.no_generate:
        make_data(args.data, args.jobs, args.sensors)
    parts = args.part.split(",")
    if "bar" in parts:
        bar(args.data, args.jobs, args.candidates, args.robot, args.save, args.space)
    if "speed" in parts:
        speed(args.data, args.jobs, args.candidates, args.space)
    if "virtual" in parts:
        virtual_bar(args.data, args.jobs, args.candidates, args.robot, seed=args.seed)
    if "virtual-sensitivity" in parts:
        virtual_sensitivity(args.data, args.jobs, args.robot, sensors=args.sensors)
    if "virtual-gates" in parts:
        virtual_gates(args.data, args.jobs, args.candidates, args.robot, seed=args.seed)
    if "virtual-speed" in parts:
        virtual_speed(args.data, args.jobs, args.candidates, args.robot)


if __name__ == "__main__":
    main()
