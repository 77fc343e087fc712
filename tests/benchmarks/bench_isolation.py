"""Link isolation on Jacobian-consistent contacts: is the true link in the reported set, and is the set one link?

Run as a script (not collected by pytest)::

    python tests/benchmarks/bench_isolation.py --data DIR --detector D [--robot R] [--friction F]
        [--split test] [--virtual-logs 8] [--forces 20,50,100,150] [--seed 0]

Two kinds of contact, both ``tau_ext = J_x(q)^T F`` at a point fixed on a link:

* simulated collisions: the ``collisions_*.mcap`` logs of ``DIR/SPLIT``
  (``arcollide simulate``, or ``bench_tune.py``'s data), whose labels carry
  the link; the arm's controller reacts to them;
* virtual collisions (:mod:`arcollide.sim.virtual`) injected into the
  split's ``free_*.mcap`` logs: every link, hard and soft, at each force of
  ``--forces``, placed one after the other on each log
  (:func:`arcollide.sim.virtual.plan_virtual_collisions`), one copy per log.

The detector (``--detector``, with ``[isolation] noise`` for isolation by
significance; without it the fraction rule and a one-link set) runs on
every log through :func:`arcollide.detect.detect_log`; each detected contact
is scored by the first event matching its label: the true link inside the
event's ``links`` (the bar: at least 95 % of detected contacts), the set a
single link (at least 70 %). Printed per link and overall, with the mean set
size and how often the most distal link of the set (``link``) is the true one.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from arcollide.detect import detect_log, load_detector
from arcollide.detect.metrics import evaluate_log, label_table
from arcollide.friction import load_friction
from arcollide.logs import read_labels, read_log
from arcollide.robot import load_robot
from arcollide.sim.virtual import VirtualGrid, inject, plan_virtual_collisions

ROOT = Path(__file__).resolve().parents[2]
TOLERANCE_S = 0.1


def scored_rows(log, labels, model, friction, config) -> list[dict]:
    """Per label: detected, true link, the first matching event's link set."""
    result = detect_log(log, model, friction, config)
    m = evaluate_log([e["t"] for e in result.events], label_table(labels), float(log.t[0]), float(log.t[-1]),
                     TOLERANCE_S, events=result.events)
    return [{"detected": r["detected"], "link": int(r["link"]), "links": r.get("links_estimate"),
             "estimate": r.get("link_estimate"), "kind": r.get("kind")} for r in m.labels]


def summary(name: str, rows: list[dict], n_links: int) -> None:
    det = [r for r in rows if r["detected"]]
    print(f"{name}: {len(det)} of {len(rows)} contacts detected")
    print(f"  {'link':<8} {'detected':>9} {'in set':>8} {'single':>8} {'set size':>9} {'link = true':>12}")
    groups = defaultdict(list)
    for r in det:
        groups[r["link"]].append(r)
    for key in [*range(n_links), "all"]:
        sel = det if key == "all" else groups.get(key, [])
        if not sel:
            continue
        inset = sum(r["link"] in r["links"] for r in sel)
        single = sum(len(r["links"]) == 1 for r in sel)
        size = np.mean([len(r["links"]) for r in sel])
        exact = sum(r["estimate"] == r["link"] for r in sel)
        print(f"  {str(key):<8} {len(sel):>9} {inset / len(sel):>8.2f} {single / len(sel):>8.2f} {size:>9.2f} "
              f"{exact / len(sel):>12.2f}")
    if det:
        inset = sum(r["link"] in r["links"] for r in det) / len(det)
        single = sum(len(r["links"]) == 1 for r in det) / len(det)
        print(f"  bar: true link in the set {inset:.2f} ({'PASS' if inset >= 0.95 else 'FAIL'} >= 0.95), "
              f"one link {single:.2f} ({'PASS' if single >= 0.70 else 'FAIL'} >= 0.70)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="Directory with the split's logs (and friction.toml).")
    ap.add_argument("--detector", type=Path, required=True)
    ap.add_argument("--robot", type=Path, default=None, help="Robot model (default: DATA/identified.toml if there, "
                                                              "else configs/ar10.toml).")
    ap.add_argument("--friction", type=Path, default=None, help="Friction file (default: DATA/friction.toml).")
    ap.add_argument("--split", default="test")
    ap.add_argument("--virtual-logs", type=int, default=8, help="Collision-free logs given virtual contacts.")
    ap.add_argument("--forces", default="20,50,100,150", help="Peak forces of the virtual contacts, N.")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--level", type=float, default=None, help="Override the detector's [isolation] level.")
    ap.add_argument("--horizon", type=float, default=None, help="Override [isolation] horizon_s, s.")
    ap.add_argument("--filter", type=float, default=None, help="Override [isolation] filter_s, s (the noise levels "
                                                                "are the file's, measured with its filter).")
    args = ap.parse_args()
    robot = args.robot or (args.data / "identified.toml" if (args.data / "identified.toml").is_file()
                           else ROOT / "configs" / "ar10.toml")
    model = load_robot(robot)
    friction = load_friction(args.friction or args.data / "friction.toml")
    config = load_detector(args.detector)
    for key, value in (("isolation_level", args.level), ("isolation_horizon_s", args.horizon),
                       ("isolation_filter_s", args.filter)):
        if value is not None:
            config = config.with_changes(**{key: value})
    print(f"robot {robot}, detector {args.detector} (isolation by "
          f"{'significance' if config.isolation_noise is not None else 'fraction'}, level {config.isolation_level}, "
          f"horizon {config.isolation_horizon_s} s, filter {config.isolation_filter_s} s)")
    t0 = time.perf_counter()
    rows = []
    for path in sorted((args.data / args.split).glob("collisions_*.mcap")):
        rows += scored_rows(read_log(path, robot=model), read_labels(path), model, friction, config)
    summary(f"simulated collisions ({args.split})", rows, model.n)
    forces = tuple(float(f) for f in args.forces.split(","))
    grid = VirtualGrid(forces=forces, trials=1)
    virtual = []
    for i, path in enumerate(sorted((args.data / args.split).glob("free_*.mcap"))[: args.virtual_logs]):
        log = read_log(path, robot=model).reorder(model.joint_names)
        plan = plan_virtual_collisions(log, model, grid, seed=args.seed + i)
        injected, labels = inject(log, model, plan)
        virtual += scored_rows(injected, labels, model, friction, config)
    summary(f"virtual collisions ({len(virtual)} on {min(args.virtual_logs, i + 1)} logs, forces {forces} N)",
            virtual, model.n)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
