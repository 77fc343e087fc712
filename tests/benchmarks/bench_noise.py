"""Noise levels of simulated logs against a real arm's, and the observer on either time base and velocity.

Run as a script (not collected by pytest):

    python tests/benchmarks/bench_noise.py [--seconds 21] [--seeds 1] [--stamps-only]

For each sensor model (``clean``, ``realistic``) it simulates collision-free
random point-to-point motion of the AR10 (1 kHz, the default true robot) and
prints, per joint, what was measured on a real Franka Panda log (public
exciting trajectory, 1 kHz, 7 joints, 21 s, collision-free), by the same
measures:

* velocity and torque noise: standard deviation of the signal minus a
  31-sample cubic Savitzky-Golay fit;
* stamps: step standard deviation, shortest and longest step, steps longer
  than 1.5 median steps ("gaps"), missing samples by the nominal period, the
  sampling test of ``arcollide info``;
* arcollide's own observer (:func:`arcollide.detect.pipeline.compute_signals`,
  the bundled detector's observer settings with K = 25/s): residual r RMS
  and max, and the rate residual's RMS and max with T = 10 ms and 50 ms,
  over the whole log after the detector's 0.5 s settle time, with the
  observer stepping on the stamps and on the nominal period
  (``--time-base``), and on the nominal period with the velocity ``auto``
  (``--velocity``: the encoder's backward difference where the drive's
  velocity is the noisier, :mod:`arcollide.logs.velocity`). The detector is given the nominal model (20 % mass and
  inertia error, an unknown 1-2 kg payload) and the true steady-state
  friction, and then the true rigid-body model (payload included), which
  leaves what noise, stamps and friction make of the signals.

The real column is the one measured on the Panda with arcollide's commands
and dynamics; it has 7 joints, the AR10 6, and bigger links (its residual and
rate need not match joint by joint).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from arcollide.detect import compute_signals, load_detector, prepare_log
from arcollide.logs import Reading
from arcollide.logs.velocity import velocity_noise
from arcollide.friction import FrictionSet, JointFriction
from arcollide.logs.timebase import sampling
from arcollide.robot import load_robot
from arcollide.sim import SimSettings, make_true_robot, sensor_model, simulate_collision_log

ROOT = Path(__file__).resolve().parents[2]

GAIN = 25.0
RATE_FILTERS_S = (0.01, 0.05)

REAL = {
    "velocity noise std [mrad/s]": "5-7 on every joint",
    "torque noise std [N m]": "0.03-0.25",
    "stamps": "step std 0.2 ms, steps 0.7-8.8 ms, 504 gaps in 20.5 s, uniform samples",
    "r RMS, K = 25/s [N m]": "0.35 0.73 0.34 0.36 0.16 0.11 0.06",
    "rate T = 10 ms [N m/s]": "RMS 20-37, max 93-200 on joints 1-4",
    "rate T = 50 ms [N m/s]": "max 4-5x lower than with 10 ms",
}


def sg_noise(x: np.ndarray) -> np.ndarray:
    """Std of x minus its 31-sample cubic Savitzky-Golay fit, per column (the measure ``--velocity auto``
    decides by, :func:`arcollide.logs.velocity.velocity_noise`)."""
    return velocity_noise(x)


def true_friction(robot) -> FrictionSet:
    fr = robot.friction
    return FrictionSet({
        n: JointFriction(n, "stribeck", {"Fc": fr.fc[i], "Fs": fr.fs[i], "vs": fr.vs[i],
                                         "delta": fr.delta[i], "sigma2": fr.sigma2[i]})
        for i, n in enumerate(robot.nominal.joint_names)
    })


READINGS = (("stamps", "log"), ("nominal", "log"), ("nominal", "auto"))
"""(time base, velocity) the observer is run on."""


def observer_figures(log, model, friction, config, time_base, velocity="log"):
    """{name: (rms (n,), max (n,))} for r and the rate residuals on one time base and velocity."""
    out = {}
    terms = prepare_log(log, model, friction, Reading(time_base, velocity))
    quiet = terms.t >= terms.t[0] + config.settle_s
    for tc in RATE_FILTERS_S:
        sig = compute_signals(terms, replace(config, gain=GAIN, rate_filter_s=tc))
        if "r" not in out:
            r = sig.residual[quiet]
            out["r"] = (np.sqrt(np.mean(r**2, axis=0)), np.abs(r).max(axis=0))
        rate = sig.rate[quiet]
        out[f"rate{tc}"] = (np.sqrt(np.mean(rate**2, axis=0)), np.abs(rate).max(axis=0))
    return out


def fmt(values, spec="8.3f") -> str:
    return " ".join(format(float(v), spec) for v in values)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=21.0, help="length of each simulated log")
    parser.add_argument("--seeds", type=int, default=1, help="logs per sensor model (figures pooled: max of max, "
                                                             "rms of rms)")
    parser.add_argument("--stamps-only", action="store_true",
                        help="also the realistic model without its velocity noise (what the time base "
                             "does against late stamps alone)")
    args = parser.parse_args()
    nominal = load_robot(ROOT / "configs" / "ar10.toml")
    robot = make_true_robot(nominal)
    friction = true_friction(robot)
    config = load_detector(ROOT / "configs" / "ar10-detector.toml")
    names = nominal.joint_names
    print("real arm (Franka Panda, 7 joints, measured with arcollide):")
    for k, v in REAL.items():
        print(f"  {k:<28} {v}")
    models = [("clean", sensor_model("clean")), ("realistic", sensor_model("realistic"))]
    if args.stamps_only:
        models.append(("realistic stamps, no velocity noise", sensor_model("realistic", velocity_noise=0.0)))
    for model_name, sensors in models:
        settings = SimSettings(sensors=sensors)
        rows: dict[str, list] = {}
        stamp_rows = []
        t0 = time.perf_counter()
        for seed in range(args.seeds):
            sim = simulate_collision_log(robot, duration=args.seconds, n_collisions=0, seed=100 + seed,
                                         settings=settings)
            log = sim.log
            rows.setdefault("vel", []).append(sg_noise(log.dq) * 1e3)
            rows.setdefault("tau", []).append(sg_noise(log.tau))
            steps = np.diff(log.t)
            s = sampling(log.t, log.q)
            stamp_rows.append((steps.std(), steps.min(), steps.max(), int((steps > 1.5 * np.median(steps)).sum()),
                               s["missing_samples"], log.metadata["dropped_samples"], s["kind"],
                               s["followed_share"], s["stamp_offset_std_s"], s["stamp_offset_max_s"]))
            for which, model in (("nominal model", nominal), ("true model", robot.true_model)):
                for base, velocity in READINGS:
                    for key, val in observer_figures(log, model, friction, config, base, velocity).items():
                        rows.setdefault(f"{which}/{key}/{base}/{velocity}", []).append(val)
        elapsed = time.perf_counter() - t0
        print(f"\n== sensors: {model_name}  ({args.seeds} log(s) of {args.seconds:g} s, {elapsed:.0f} s) ==")
        print(f"  {'per joint':<40} " + " ".join(f"{n:>8}" for n in names))
        print(f"  {'velocity noise std [mrad/s]':<40} {fmt(np.sqrt(np.mean(np.square(rows['vel']), axis=0)))}")
        print(f"  {'torque noise std [N m]':<40} {fmt(np.sqrt(np.mean(np.square(rows['tau']), axis=0)))}")

        def pooled(key):
            rms = np.sqrt(np.mean(np.square([v[0] for v in rows[key]]), axis=0))
            peak = np.max([v[1] for v in rows[key]], axis=0)
            return rms, peak

        for which in ("nominal model", "true model"):
            print(f"  observer with the {which}, time base / velocity " + " | ".join(f"{b}/{v}" for b, v in READINGS)
                  + ":")
            for label, key in [("r, K = 25/s [N m]", "r"), ("rate, T = 10 ms [N m/s]", "rate0.01"),
                               ("rate, T = 50 ms [N m/s]", "rate0.05")]:
                spec = "8.3f" if key == "r" else "8.1f"
                for stat in (0, 1):
                    for base, velocity in READINGS:
                        value = pooled(f"{which}/{key}/{base}/{velocity}")[stat]
                        name = f"{label} {('RMS', 'max')[stat]}, {base}/{velocity}"
                        print(f"    {name:<38} {fmt(value, spec)}")
        for i, (sd, lo, hi, gaps, missing, dropped, kind, share, off_sd, off_max) in enumerate(stamp_rows):
            share_txt = "-" if share is None else f"{share:.3f}"
            print(f"  stamps (log {i + 1}): step std {sd * 1e3:.3f} ms, steps {lo * 1e3:.3f}-{hi * 1e3:.3f} ms, "
                  f"{gaps} gaps (> 1.5 median steps) in {args.seconds:g} s; {missing} samples missing by the "
                  f"nominal period ({dropped} dropped by the simulator); stamps {off_sd * 1e3:.3f} ms rms off "
                  f"the nominal grid, latest {off_max * 1e3:.2f} ms; sampling: {kind} "
                  f"(positions follow {share_txt} of the stamp jitter)")


if __name__ == "__main__":
    main()
