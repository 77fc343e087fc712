"""Benchmark: observer + rate + gate + thresholds + events on a 1-hour 1 kHz 6-joint log.

Run as a script (not collected by pytest):

    python tests/benchmarks/bench_detect.py [--minutes 60] [--full [--data DIR]]

Given the model terms (p, g, C^T dq, friction: computed once per log and
cached by tuning), it times the detector steps that run per candidate:
observer and filtered rate residual, velocity-error gate, time-varying
thresholds, alarm mask, debounce/refractory events and their description.

Baseline, measured in the same run: the straightforward per-sample loop
(one Python iteration per sample, numpy over the joints) of the same
observer and rate discretization. It is timed on a 20 000-sample slice and
scaled linearly to the full length (it is O(N) with a constant cost per
sample); the scaled figure is labelled as such. Reported times are medians
of repeated runs.

``--full`` also times the whole ``detect`` of one log as
``arcollide.detect.run.run_one`` does it (read, model terms, friction,
signals, events) on a Parquet file and on an MCAP bag of that length (the
bag as arcollide's writer makes it: /joint_states and /joint_commands), for
two detectors: a rate+residual detector with a velocity-error gate and
Coulomb-viscous friction, and the bundled configs/ar10-detector.toml
(presliding friction, rising thresholds). The named baseline is reading the
same file alone (``read_log`` with the robot model), timed alternately with
the whole detect in the same run, so the ratio whole / read carries over to
another machine: the bar, the whole detect of an hour under 5 s, needs a
ratio under 5 s divided by the read time there. Writing the hour's MCAP
with mcap-ros2-support takes minutes; ``--data DIR`` keeps both files for
later runs. The whole detect runs once on one core and once with two jobs
(``run_one(..., workers=2)`` as ``detect --jobs 2`` runs a single log: its
model terms shared with a thread, or with a forked process without the
compiled kernel, arcollide/_rowsplit.py), in a process of its own: after the
synthetic part above, the same process ran every stage about 50 % slower
(9.5 s against 6.2 s whole, measured). Where the compiled kernels are built
(arcollide/_compiled.py), the whole detect on one core is also timed with
them switched off, alternately in the same run: the numpy formulations they
replace, as an install without a C compiler runs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from arcollide._pages import keep_freed_memory, prefer_small_pages

prefer_small_pages("detect")  # as `arcollide detect` does, before numpy is imported (arcollide/_pages.py)
keep_freed_memory("detect")  # and its allocator setting (the same module)

import numpy as np

from arcollide.detect import filters, gates
from arcollide.detect.events import Criterion, alarm_mask, describe_events, find_events
from arcollide.detect.pipeline import threshold_spec


def make_inputs(n_samples: int, n_joints: int = 6, seed: int = 0):
    rng = np.random.default_rng(seed)
    h = 1e-3 * np.clip(1.0 + 0.05 * rng.standard_normal(n_samples - 1), 0.5, None)
    h[rng.random(n_samples - 1) < 0.001] *= 2.0  # dropped samples
    t = np.concatenate(([0.0], np.cumsum(h)))
    phase = 2 * np.pi * 0.1 * t[:, None] * (1 + np.arange(n_joints) / 10)
    dq_ref = np.sin(phase)
    dq = dq_ref + 0.002 * rng.standard_normal((n_samples, n_joints))
    p = 2.0 * dq
    u = 3.0 * np.cos(phase) + 0.5 * rng.standard_normal((n_samples, n_joints))
    return t, p, u, dq, dq_ref


def detector_steps(t, p, u, dq, dq_ref, acc):
    gains = np.full(p.shape[1], 50.0)
    r, rate = filters.observer_and_rate(t, p, u, gains, 0.01)
    sup = gates.velocity_error_gate(t, dq_ref, dq, 0.05, 0.2)
    thr_rate = threshold_spec(t, np.full(p.shape[1], 400.0), np.full(p.shape[1], 20.0), acc)
    crit = [Criterion("rate", rate, thr_rate, sup), Criterion("residual", r, np.full(p.shape[1], 30.0))]
    alarm = alarm_mask(crit)
    spans = find_events(t, alarm, 3, 0.3)
    events = describe_events(t, spans, crit, tuple(f"j{i}" for i in range(p.shape[1])), [None] * len(spans))
    return events


def reference_loop(t, p, u, gains, tc):
    """Per-sample loop of the same discretization (numpy over joints only)."""
    n_s, n = p.shape
    r = np.zeros(n)
    y = np.zeros(n)
    raw_prev = np.zeros(n)
    out_r = np.zeros((n_s, n))
    out_rate = np.zeros((n_s, n))
    for i in range(n_s - 1):
        h = t[i + 1] - t[i]
        kh = gains * h
        a = np.exp(-kh)
        w1 = 1.0 - (1.0 - a) / kh
        w0 = (1.0 - a) - w1
        dpdt = (p[i + 1] - p[i]) / h
        r = a * r + w0 * (dpdt - u[i]) + w1 * (dpdt - u[i + 1])
        raw = gains * (dpdt - 0.5 * (u[i] + u[i + 1]) - r)
        x = h / tc
        b = np.exp(-x)
        v1 = 1.0 - (1.0 - b) / x
        v0 = (1.0 - b) - v1
        y = b * y + v0 * raw_prev + v1 * raw
        raw_prev = raw
        out_r[i + 1] = r
        out_rate[i + 1] = y
    return out_r, out_rate


def median_time(fn, repeats: int) -> float:
    """Median wall time in s; the median CPU time of the process is kept in CPU_TIMES."""
    times, cpu = [], []
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    CPU_TIMES.append(statistics.median(cpu))
    return statistics.median(times)


CPU_TIMES: list[float] = []


def _timed(fn) -> tuple[float, float]:
    """Wall and process CPU time in s of one call of ``fn``."""
    c0, t0 = time.process_time(), time.perf_counter()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


@contextlib.contextmanager
def numpy_formulations():
    """The run as an install without the compiled kernels makes it (arcollide/_compiled.py)."""
    from arcollide import _compiled

    saved = _compiled.rigid, _compiled.recurrences
    _compiled.rigid = _compiled.recurrences = lambda: None
    try:
        yield
    finally:
        _compiled.rigid, _compiled.recurrences = saved


def full_detect(minutes: float, repeats: int, data: Path | None) -> None:
    from arcollide.detect import DetectorConfig, GateSettings, load_detector
    from arcollide.detect.pipeline import compute_signals, detect_events, observer_input_for, prepare_log
    from arcollide.detect.run import run_one
    from arcollide.friction import FrictionSet, JointFriction
    from arcollide.logs import JointLog, read_log, write_log
    from arcollide.robot import load_robot

    root = Path(__file__).resolve().parents[2]
    model = load_robot(root / "configs" / "ar10.toml")
    fs = FrictionSet({j: JointFriction(j, "coulomb_viscous", {"Fc": 2.0, "sigma2": 1.0}) for j in model.joint_names})
    detectors = {
        "rate+residual, velocity-error gate": DetectorConfig(
            kind="rate+residual", gain=50.0, thresholds={"rate": 400.0, "residual": 30.0},
            gate=GateSettings(kind="velocity_error", threshold=0.05, hold_s=0.2), debounce=3),
        "bundled configs/ar10-detector.toml": load_detector(root / "configs" / "ar10-detector.toml"),
    }
    with tempfile.TemporaryDirectory() as tmp:
        folder = data or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        paths = {fmt: folder / f"bench_detect_{minutes:g}min.{fmt}" for fmt in ("parquet", "mcap")}
        if not all(p.is_file() for p in paths.values()):
            n = int(minutes * 60_000)
            t, _, _, dq, dq_ref = make_inputs(n)
            q = np.cumsum(dq * np.diff(t, prepend=0.0)[:, None], axis=0) * 0.2
            tau = np.random.default_rng(1).standard_normal(q.shape)
            log = JointLog(t=t, q=q, dq=dq * 0.2, tau=tau, joint_names=model.joint_names, dq_ref=dq_ref * 0.2)
            for fmt, path in paths.items():
                if not path.is_file():
                    t0 = time.perf_counter()
                    write_log(log, path)
                    print(f"wrote {path.name} ({path.stat().st_size / 2**20:.0f} MiB) in "
                          f"{time.perf_counter() - t0:.0f} s")
            del log, t, q, dq, dq_ref, tau
        from arcollide import _compiled

        kernels = _compiled.available()
        compiled = all(kernels.values())
        print(f"\nwhole detect of one {minutes:g}-minute log (run_one: read, model terms, friction, "
              f"signals, events) against reading it alone; medians of {repeats}, wall (process CPU); "
              f"compiled kernels: {kernels}")
        for fmt, path in paths.items():
            run_one(path, model, fs, next(iter(detectors.values())))  # warm the file cache
            for name, cfg in detectors.items():
                reads, wholes, twos, plain = [], [], [], []
                for _ in range(repeats):  # alternately, so load changes hit both alike
                    reads.append(_timed(lambda: read_log(path, robot=model)))
                    wholes.append(_timed(lambda: run_one(path, model, fs, cfg)))
                    twos.append(_timed(lambda: run_one(path, model, fs, cfg, workers=2)))
                    if compiled:
                        with numpy_formulations():
                            plain.append(_timed(lambda: run_one(path, model, fs, cfg)))
                read_s, read_cpu = (statistics.median(x) for x in zip(*reads))
                whole_s, whole_cpu = (statistics.median(x) for x in zip(*wholes))
                two_s = statistics.median(x for x, _ in twos)
                t0 = time.perf_counter()
                log = read_log(path, robot=model)
                t1 = time.perf_counter()
                terms = prepare_log(log, model, fs)
                t2 = time.perf_counter()
                observer_input_for(terms, cfg)  # friction (a block of rows at a time) and u
                t3 = time.perf_counter()
                signals = compute_signals(terms, cfg)
                t4 = time.perf_counter()
                events = detect_events(signals, cfg)
                t5 = time.perf_counter()
                stage = (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4)
                del log, terms, signals
                print(f"{fmt:>7}, {name}: read {read_s:.2f} s ({read_cpu:.2f}), whole detect "
                      f"{whole_s:.2f} s ({whole_cpu:.2f}) = {whole_s / read_s:.2f} x the read; "
                      f"{len(events)} events")
                print(f"         one more run by stage: read {stage[0]:.2f}, model terms {stage[1]:.2f}, "
                      f"friction and observer input {stage[2]:.2f}, observer + rate + gate + thresholds {stage[3]:.2f}, "
                      f"events {stage[4]:.2f} s")
                print(f"         two jobs (the log's model terms shared with a second thread or process): whole "
                      f"detect {two_s:.2f} s = {two_s / read_s:.2f} x the read")
                if plain:
                    plain_s = statistics.median(x for x, _ in plain)
                    print(f"         numpy formulations (no compiled kernel), one core: whole detect {plain_s:.2f} s "
                          f"= {plain_s / read_s:.2f} x the read; the kernels make it {plain_s / whole_s:.2f}x faster")
                print(f"         bar, whole detect under 5 s: here that is a ratio under "
                      f"{5.0 / read_s:.2f} x (one core: {'met' if whole_s < 5.0 else 'not met'}, "
                      f"{whole_s:.2f} s; two jobs: {'met' if two_s < 5.0 else 'not met'}, {two_s:.2f} s)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=60.0, help="log length (default 60)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--full", action="store_true", help="also time detect end to end (reading included)")
    parser.add_argument("--full-only", action="store_true", help=argparse.SUPPRESS)  # the child run of --full
    parser.add_argument("--data", type=Path, default=None,
                        help="with --full: folder for the Parquet and MCAP logs, kept and reused")
    args = parser.parse_args(argv)
    if args.full_only:
        full_detect(args.minutes, args.repeats, args.data)
        return 0
    n = int(args.minutes * 60_000)
    t, p, u, dq, dq_ref = make_inputs(n)
    acc = gates.target_acceleration(t, dq_ref)
    print(f"log: {n} samples x {p.shape[1]} joints ({args.minutes:g} min at 1 kHz, jitter + dropped samples)")

    load = os.getloadavg()
    detector_steps(t, p, u, dq, dq_ref, acc)  # warm-up: first-touch page faults of big arrays
    gains = np.full(p.shape[1], 50.0)
    t_obs = median_time(lambda: filters.observer_and_rate(t, p, u, gains, 0.01), args.repeats)
    t_all = median_time(lambda: detector_steps(t, p, u, dq, dq_ref, acc), args.repeats)
    buffers = (np.empty_like(p), np.empty_like(p))
    t_reuse = median_time(lambda: filters.observer_and_rate(t, p, u, gains, 0.01, out=buffers), args.repeats)

    m = min(20_000, n)
    sl = slice(0, m)
    t_ref_slice = median_time(lambda: reference_loop(t[sl], p[sl], u[sl], gains, 0.01), 3)
    t_ref = t_ref_slice * (n - 1) / (m - 1)
    r_fast, rate_fast = filters.observer_and_rate(t[sl], p[sl], u[sl], gains, 0.01)
    r_ref, rate_ref = reference_loop(t[sl], p[sl], u[sl], gains, 0.01)
    err = max(np.abs(r_fast - r_ref).max() / np.abs(r_ref).max(),
              np.abs(rate_fast - rate_ref).max() / np.abs(rate_ref).max())

    cpu_obs, cpu_all, cpu_reuse = CPU_TIMES[0], CPU_TIMES[1], CPU_TIMES[2]
    print(f"load average before the run: {load[0]:.1f} (1 min) on {os.cpu_count()} cores "
          "(other processes inflate wall time; CPU time of this process shown too)")
    print(f"observer + filtered rate residual:               {t_obs:7.3f} s wall, {cpu_obs:.3f} s CPU "
          f"(median of {args.repeats})")
    print(f"observer + rate + gate + thresholds + events:    {t_all:7.3f} s wall, {cpu_all:.3f} s CPU "
          f"(median of {args.repeats})")
    print(f"observer + rate into reused buffers (tuning):    {t_reuse:7.3f} s wall, {cpu_reuse:.3f} s CPU")
    print(f"baseline per-sample loop, observer + rate:       {t_ref:7.1f} s "
          f"(timed on {m} samples: {t_ref_slice:.3f} s, scaled x{(n - 1) / (m - 1):.0f})")
    print(f"speed-up vs per-sample loop: observer + rate x{t_ref / t_obs:.0f}, "
          f"whole detector step x{t_ref / t_all:.0f}")
    print(f"agreement with the loop on the slice: max relative difference {err:.1e}")
    if args.full:
        del t, p, u, dq, dq_ref, acc, buffers
        # a process of its own, as `arcollide detect` runs (module docstring)
        import subprocess

        cmd = [sys.executable, __file__, "--full-only", "--minutes", str(args.minutes), "--repeats", str(args.repeats)]
        if args.data is not None:
            cmd += ["--data", str(args.data)]
        return subprocess.run(cmd, check=False).returncode
    return 0


if __name__ == "__main__":
    sys.exit(main())
