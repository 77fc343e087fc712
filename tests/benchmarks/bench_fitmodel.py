"""fit-model on simulated collision-free logs: time, and accuracy against the truth files.

Times the whole identification (reading, equations, solve) with the default
regressor step (200 Hz integration of a 1 kHz log) against the same fit with
the regressor evaluated on every sample (baseline), then prints the issue-8
figures: residual RMS and max before/after on the held-apart log, payload
mass and reflected rotor inertia against the truth file, and what the logs
determine about each rotor inertia, the payload mass and the link masses
(alone or in a group, with its standard error) against the truth, and how
far the identified and the nominal model's rigid-body terms (momentum
``p = M q'`` and ``C^T q' - g``) are from the true model's along the
held-apart log's motion.

Run: python tests/benchmarks/bench_fitmodel.py LOG_DIR --friction FRICTION.toml [--unloaded DIR]
         [--time-base stamps|nominal|auto] [--velocity log|positions|auto] [--no-baseline]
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


def run(paths, robot, friction, step, unloaded=(), reading=None):
    t0 = time.perf_counter()
    report = fitmodel.fit_model(paths, robot, friction, holdout=[paths[-1]], regressor_step=step,
                                unloaded=unloaded, reading=reading)
    return time.perf_counter() - t0, report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", type=Path)
    parser.add_argument("--friction", type=Path, required=True)
    parser.add_argument("--robot", type=Path, default=ROOT / "configs" / "ar10.toml")
    parser.add_argument("--unloaded", type=Path, default=None,
                        help="Directory of logs of the same arm without its payload (--payload-mass 0).")
    parser.add_argument("--time-base", choices=("stamps", "nominal", "auto"), default="auto",
                        help="fit-model's --time-base (default: the command's, auto).")
    parser.add_argument("--velocity", choices=("log", "positions", "auto"), default="auto",
                        help="fit-model's --velocity (default: the command's, auto).")
    parser.add_argument("--no-baseline", action="store_true", help="Skip the timing against the every-sample fit.")
    parser.add_argument("--glob", default="*.mcap", help="Logs of LOG_DIR to take (default *.mcap).")
    args = parser.parse_args()
    from arcollide.logs import Reading

    reading = Reading(args.time_base, args.velocity)
    unloaded = sorted(args.unloaded.glob("*.mcap")) if args.unloaded else []
    paths = sorted(args.logs.glob(args.glob))
    if len(paths) < 2:
        raise SystemExit("need at least two logs (one is held apart)")
    base_t = None if args.no_baseline else run(paths, args.robot, args.friction, 1, unloaded, reading)[0]
    fast_t, report = run(paths, args.robot, args.friction, 5, unloaded, reading)
    summary = report.summary()
    print(f"logs: {len(paths)} with the payload, {len(unloaded)} without; "
          f"moving time used: {summary['moving_time_s']:.0f} s; time base {args.time_base}, "
          f"velocity {args.velocity}")
    if base_t is not None:
        print(f"baseline (regressor at every sample): {base_t:7.1f} s")
        print(f"fit-model (regressor every 5th sample): {fast_t:7.1f} s   ratio {base_t / fast_t:.1f}x")
    else:
        print(f"fit-model (regressor every 5th sample): {fast_t:7.1f} s")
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
    print_rigid_body_error(report, theta, paths[-1], reading)
    print("what the logs determine (value +/- standard error, truth, error in standard errors):")
    for kp in report.result.key_parameters:
        if kp.status == "no effect":
            continue
        vec = kp.group.vector(theta.size) if kp.group is not None else np.eye(theta.size)[kp.index]
        value, se = (kp.group_value, kp.group_standard_error) if kp.group is not None else (kp.value, kp.standard_error)
        what = kp.group_text if kp.group is not None else kp.label
        print(f"  {kp.status:<11} {what} = {value:.4g} +/- {se:.2g} {kp.unit}, truth {vec @ theta:.4g} "
              f"({(value - vec @ theta) / se:+.1f})")


def print_rigid_body_error(report, theta_true: np.ndarray, held: Path, reading, every: int = 10) -> None:
    """RMS per joint of the identified and nominal models' momentum and bias terms minus the truth's,
    along the held-apart log's recorded motion (every ``every``-th sample)."""
    from arcollide.identify.regressor import regressors
    from arcollide.logs import read_log

    log = read_log(held, robot=report.nominal, reading=reading)
    y_p, y_b = regressors(report.nominal, log.q[::every], log.dq[::every])
    print(f"rigid-body terms minus the true model's along {held.name} ({log.t[-1] - log.t[0]:.0f} s), RMS per joint, "
          "identified (nominal, ratio):")
    for name, y, unit in (("momentum p", y_p, "N m s"), ("C^T dq - g", y_b, "N m")):
        err = {k: np.sqrt(np.mean((y @ (th - theta_true)) ** 2, axis=0))
               for k, th in (("identified", report.result.theta), ("nominal", report.result.theta_nominal))}
        # a joint whose axis gravity and the others' motion do not load has no bias term at all (0 both)
        cells = [f"{a:.3g} ({b:.3g}, {b / a:.0f}x)" if a > 0 else f"{a:.3g} ({b:.3g})"
                 for a, b in zip(err["identified"], err["nominal"])]
        print(f"  {name} [{unit}]: " + ", ".join(cells))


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
