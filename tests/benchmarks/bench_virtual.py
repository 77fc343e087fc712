"""Virtual against simulated collisions: same force, shape, point and direction, same detector.

Run as a script: ``python tests/benchmarks/bench_virtual.py [--logs 8] [--duration 60] [--collisions 20]``.

For each log the simulator's closed loop runs twice on one reference
trajectory of the bundled data's true AR10 (``SAMPLE_ROBOT_SEED``): once with
its scheduled collisions (:func:`arcollide.sim.simulate_collision_log`: the
controller reacts, the arm falls behind its target) and once without. The
collision-free run is recorded with the same sensor noise, time stamps and
dropped samples as the collision run; then each simulated collision is
injected into it as a virtual collision of the same force profile
(half-sine impact, raised-cosine push), onset, duration, link, contact point
and direction (:func:`arcollide.sim.virtual.inject`). The bundled detector
(``configs/ar10-detector.toml``) with the nominal model
(``configs/ar10.toml``) and a friction fit of ``data/sweep_joint_*.mcap``
runs on both (``--detector`` another), and the script prints, per kind and
peak-force bin, recall and delay of the simulated and the virtual collisions
side by side, how many were caught by one and not the other, and how often
the detector's gate was closed during the contact.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from arcollide.detect import detect_log, load_detector
from arcollide.detect.metrics import evaluate_log, label_table
from arcollide.friction.analysis import fit_friction_files
from arcollide.logs import JointLog, Labels
from arcollide.robot import load_robot
from arcollide.robot.dynamics import inverse_dynamics
from arcollide.sim import Perturbation, SimSettings, make_true_robot, run_closed_loop, simulate_collision_log
from arcollide.sim.sensors import measured_torque, stamps_and_keep
from arcollide.sim.sets import SAMPLE_ROBOT_SEED
from arcollide.sim.virtual import VirtualCollision, inject

ROOT = Path(__file__).resolve().parents[2]
FORCE_BINS = (5.0, 20.0, 50.0, 150.0)
"""Peak contact force bins in N (the simulator draws 5 to 150 N log-uniformly)."""
SEED_BASE = 500
"""Seeds of the benchmark's logs (away from the bundled set's 2026 and tune's benchmark seeds)."""
TOLERANCE_S = 0.1
COLLISION_KIND = 2
"""The simulator's seed stream of collision logs (``arcollide.sim.datasets``): the recording draws of a
collision log come from SeedSequence([seed, 2, index, 2])."""


def _record(robot, run, ref, settings: SimSettings, seed: int, index: int) -> JointLog:
    """A run recorded as the simulator records a collision log of this seed and index (same noise, stamps, drops)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, COLLISION_KIND, index, 2]))
    tau = measured_torque(run.tau_cmd, settings.sensors, robot.true_model, rng)
    stamps, keep = stamps_and_keep(run.t.size, settings.controller.dt, settings.sensors, rng)
    take = np.zeros(run.t.size, dtype=bool)
    take[:: settings.decimation()] = True
    take &= keep
    return JointLog(t=stamps[take], q=run.q_meas[take], dq=run.dq_meas[take], tau=tau[take],
                    joint_names=robot.nominal.joint_names, dq_ref=ref.dq[take], q_ref=ref.q[take])


def _virtual(row: dict, n: int) -> VirtualCollision:
    impact = row["kind"] == "impact"
    return VirtualCollision("hard" if impact else "soft", "half_sine" if impact else "push", float(row["start"]),
                            float(row["end"]) - float(row["start"]), int(row["link"]), np.array(row["point"]),
                            np.array(row["direction"]), float(row["peak_force"]), np.zeros(n), str(row["phase"]))


def _score(log: JointLog, labels: Labels, model, friction, config) -> list[dict]:
    result = detect_log(log, model, friction, config)
    table = label_table(labels)
    m = evaluate_log([e["t"] for e in result.events], table, float(log.t[0]), float(log.t[-1]), TOLERANCE_S,
                     events=result.events)
    suppressed = np.asarray(result.signals.suppressed)
    if suppressed.ndim == 2:
        suppressed = suppressed.any(axis=1)
    for row in m.labels:
        inside = (log.t >= row["start"]) & (log.t <= row["end"])
        row["gate_closed"] = bool(suppressed[inside].any())
    m.labels.append({"false_alarms": m.false_alarms, "free_s": m.free_motion_s})
    return m.labels


def _stats(rows: list[dict]) -> str:
    if not rows:
        return f"{'-':>7} {'-':>4}  {'-':>11}  {'-':>5}"
    det = [r for r in rows if r["detected"]]
    d = np.array([r["delay_ms"] for r in det])
    delay = f"{np.median(d):5.0f}/{np.percentile(d, 95):5.0f}" if d.size else f"{'-':>5}/{'-':>5}"
    gate = np.mean([r["gate_closed"] for r in rows])
    return f"{len(det):>3}/{len(rows):<3} {len(det) / len(rows):4.2f}  {delay:>11}  {gate:5.2f}"


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--logs", type=int, default=8, help="simulated logs (each run twice)")
    parser.add_argument("--duration", type=float, default=60.0, help="length of each log, s")
    parser.add_argument("--collisions", type=int, default=20, help="collisions per log")
    parser.add_argument("--detector", type=Path, default=ROOT / "configs" / "ar10-detector.toml",
                        help="detector TOML (default: the bundled one)")
    args = parser.parse_args()
    t_start = time.perf_counter()
    nominal = load_robot(ROOT / "configs" / "ar10.toml")
    config = load_detector(args.detector)
    friction = fit_friction_files(sorted((ROOT / "data").glob("sweep_joint_*.mcap")),
                                  ROOT / "configs" / "ar10.toml").friction_set
    robot = make_true_robot(nominal, Perturbation(), robot_seed=SAMPLE_ROBOT_SEED)
    settings = SimSettings()
    pairs = []
    false_alarms = {"simulated": [0, 0.0], "virtual": [0, 0.0]}
    for i in range(args.logs):
        seed = SEED_BASE + i
        sim = simulate_collision_log(robot, duration=args.duration, n_collisions=args.collisions, seed=seed,
                                     index=i, settings=settings)
        recorded = _record(robot, sim.run, sim.reference, settings, seed, i)
        if not np.array_equal(recorded.tau, sim.log.tau) or not np.array_equal(recorded.t, sim.log.t):
            sys.exit("internal: the re-recorded collision run differs from the simulator's log")
        ref = sim.reference
        free_run = run_closed_loop(robot.true_model, ref, inverse_dynamics(nominal, ref.q, ref.dq, ref.ddq),
                                   robot.friction, settings.sensors, controller=settings.controller)
        free = _record(robot, free_run, ref, settings, seed, i)
        virtual_log, virtual_labels = inject(free, nominal, [_virtual(r, nominal.n) for r in sim.truth["collisions"]])
        sim_labels = Labels(np.array([r["start"] for r in sim.labels]), np.array([r["end"] for r in sim.labels]))
        got_sim = _score(sim.log, sim_labels, nominal, friction, config)
        got_virtual = _score(virtual_log, virtual_labels, nominal, friction, config)
        for name, got in (("simulated", got_sim), ("virtual", got_virtual)):
            tail = got.pop()
            false_alarms[name][0] += tail["false_alarms"]
            false_alarms[name][1] += tail["free_s"]
        for truth, s, v in zip(sim.truth["collisions"], got_sim, got_virtual):
            pairs.append({"kind": truth["kind"], "force": truth["peak_force"], "tau": truth["peak_tau_ext_max"],
                          "phase": truth["phase"], "sim": s, "virtual": v})
        print(f"log {i + 1}/{args.logs} done ({time.perf_counter() - t_start:.0f} s)", file=sys.stderr)

    print(f"{len(pairs)} collisions on {args.logs} logs of {args.duration:g} s (seeds {SEED_BASE}..."
          f"{SEED_BASE + args.logs - 1}); detector {args.detector}, robot configs/ar10.toml, "
          "friction fit of data/sweep_joint_*.mcap")
    print("columns per source: detected/collisions, recall, delay median/p95 [ms], share of contacts during which "
          "the detector's gate was closed")
    head = f"{'kind':<7} {'force [N]':<10} | {'simulated':^31} | {'virtual':^31} | sim only  virtual only"
    print(head)
    print("-" * len(head))
    for kind in ("impact", "push"):
        edges = list(zip(FORCE_BINS[:-1], FORCE_BINS[1:])) + [(FORCE_BINS[0], FORCE_BINS[-1])]
        for lo, hi in edges:
            top = 1e-9 if hi == FORCE_BINS[-1] else 0.0  # the last bin includes its upper edge
            rows = [p for p in pairs if p["kind"] == kind and lo <= p["force"] < hi + top]
            label = f"{lo:g}-{hi:g}" if (lo, hi) != (FORCE_BINS[0], FORCE_BINS[-1]) else "all"
            only_sim = sum(p["sim"]["detected"] and not p["virtual"]["detected"] for p in rows)
            only_virtual = sum(p["virtual"]["detected"] and not p["sim"]["detected"] for p in rows)
            print(f"{kind:<7} {label:<10} | {_stats([p['sim'] for p in rows])} | "
                  f"{_stats([p['virtual'] for p in rows])} | {only_sim:>8}  {only_virtual:>12}")
    both = [p for p in pairs if p["sim"]["detected"] and p["virtual"]["detected"]]
    if both:
        diff = np.array([p["virtual"]["delay_ms"] - p["sim"]["delay_ms"] for p in both])
        print(f"delay virtual minus simulated, collisions both caught ({len(both)}): median {np.median(diff):.1f} ms, "
              f"5-95 % {np.percentile(diff, 5):.1f} .. {np.percentile(diff, 95):.1f} ms")
    for name, (count, free_s) in false_alarms.items():
        print(f"false alarms, {name}: {count} in {free_s / 60.0:.1f} min outside the collision windows")
    print(f"total {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
