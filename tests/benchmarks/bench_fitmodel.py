"""fit-model on simulated collision-free logs: time, and accuracy against the truth files.

Times the whole identification (reading, equations, solve) with the default
regressor step (200 Hz integration of a 1 kHz log) against the same fit with
the regressor evaluated on every sample (baseline), then prints the issue-8
figures: residual RMS and max before/after on the held-apart log, payload
mass and reflected rotor inertia against the truth file, and what the logs
determine about each rotor inertia, the payload mass and the link masses
(alone or in a group, with its standard error) against the truth.

Run: python tests/benchmarks/bench_fitmodel.py LOG_DIR --friction FRICTION.toml [--unloaded DIR]
     (make logs with `arcollide simulate collisions --free --n-logs 2 --duration 300 --out LOG_DIR`,
     and logs of the same arm without its payload with `... --payload-mass 0 --seed 33 --out DIR`)
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from arcollide import identify as fitmodel  # noqa: E402


def run(paths, robot, friction, step, unloaded=()):
    t0 = time.perf_counter()
    report = fitmodel.fit_model(paths, robot, friction, holdout=[paths[-1]], regressor_step=step,
                                unloaded=unloaded)
    return time.perf_counter() - t0, report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", type=Path)
    parser.add_argument("--friction", type=Path, required=True)
    parser.add_argument("--robot", type=Path, default=ROOT / "configs" / "ar10.toml")
    parser.add_argument("--unloaded", type=Path, default=None,
                        help="Directory of logs of the same arm without its payload (--payload-mass 0).")
    args = parser.parse_args()
    unloaded = sorted(args.unloaded.glob("*.mcap")) if args.unloaded else []
    paths = sorted(args.logs.glob("*.mcap"))
    if len(paths) < 2:
        raise SystemExit("need at least two logs (one is held apart)")
    base_t, _ = run(paths, args.robot, args.friction, 1, unloaded)
    fast_t, report = run(paths, args.robot, args.friction, 5, unloaded)
    summary = report.summary()
    print(f"logs: {len(paths)} with the payload, {len(unloaded)} without; "
          f"moving time used: {summary['moving_time_s']:.0f} s")
    print(f"baseline (regressor at every sample): {base_t:7.1f} s")
    print(f"fit-model (regressor every 5th sample): {fast_t:7.1f} s   ratio {base_t / fast_t:.1f}x")
    held = summary["residual"]["holdout"]
    print("held-apart residual r, RMS / max [N m], nominal -> identified (ratio):")
    for i, name in enumerate(summary["joints"]):
        b, a = held["nominal"], held["identified"]
        print(f"  {name}: {b['rms'][i]:6.2f} / {b['max'][i]:6.2f} -> {a['rms'][i]:6.2f} / {a['max'][i]:6.2f}"
              f"   ({b['rms'][i] / a['rms'][i]:4.1f}x / {b['max'][i] / a['max'][i]:4.1f}x)")
    truth = tomllib.loads(paths[0].with_suffix(".truth.toml").read_text())
    mass = summary["payload"]["mass"]
    print(f"payload: {mass:.3f} kg, truth {truth['payload']['mass']:.3f} kg "
          f"({100 * (mass / truth['payload']['mass'] - 1):+.0f} %)")
    true_refl = np.array(truth["rotor"]["reflected_inertia"])
    fitted = np.array([v["reflected"] for v in summary["rotor_inertia"].values()])
    print("reflected rotor inertia error [%]:", np.round(100 * (fitted / true_refl - 1), 1).tolist())
    theta = true_theta(truth, report.nominal)
    print("what the logs determine (value +/- standard error, truth, error in standard errors):")
    for kp in report.result.key_parameters:
        if kp.status == "no effect":
            continue
        vec = kp.group.vector(theta.size) if kp.group is not None else np.eye(theta.size)[kp.index]
        value, se = (kp.group_value, kp.group_standard_error) if kp.group is not None else (kp.value, kp.standard_error)
        what = kp.group_text if kp.group is not None else kp.label
        print(f"  {kp.status:<11} {what} = {value:.4g} +/- {se:.2g} {kp.unit}, truth {vec @ theta:.4g} "
              f"({(value - vec @ theta) / se:+.1f})")


def true_theta(truth: dict, nominal) -> np.ndarray:
    """The true parameter vector from a truth file: links without the payload, the payload, the rotors."""
    from arcollide.robot import Inertial
    from arcollide.robot.parameters import body_parameters

    parts = []
    for joint in nominal.joints:
        link = truth["links"][joint.name]
        parts.append(body_parameters(Inertial.from_vector(link["mass"], link["com"], link["inertia"])))
    pay = truth["payload"]
    parts.append(body_parameters(Inertial.from_vector(pay["mass"], pay["com"], pay["inertia"])))
    parts.append(np.array(truth["rotor"]["reflected_inertia"]))
    return np.concatenate(parts)


if __name__ == "__main__":
    main()
