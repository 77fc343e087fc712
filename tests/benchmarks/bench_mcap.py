"""Benchmark: MCAP JointState reading, arcollide's vectorized decoder vs mcap_ros2.

Baseline: ``mcap_ros2.decoder.DecoderFactory`` with
``mcap.reader.make_reader(...).iter_decoded_messages`` (the generic decoder of
mcap-ros2-support), collecting stamps and the three float64 arrays into numpy
arrays. Candidates: ``arcollide.logs.mcap.decode_topic`` on the same file,
the full ``read_log`` (decode + time handling + target alignment), and the
whole ``arcollide info FILE`` command run as a subprocess, start-up
included (it reads both topics; the baseline decodes /joint_states only).
Arrays are checked to be identical before timing is reported. Medians of
the repeats. The bar: ``arcollide info`` at least 30x faster than the
baseline on the 10-minute bag (600 000 messages on each of the two topics).

Run:  python tests/benchmarks/bench_mcap.py [--seconds 60] [--rate 1000] [--repeats 3]
      python tests/benchmarks/bench_mcap.py --seconds 600    # the 10-minute bag of the bar
      python tests/benchmarks/bench_mcap.py --seconds 3600   # the one-hour bag
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from arcollide.logs import JointLog, read_log, write_log
from arcollide.logs.mcap import decode_topic


def make_log(seconds: float, rate: float, n: int = 6) -> JointLog:
    rng = np.random.default_rng(0)
    N = int(round(seconds * rate))
    t = np.arange(N) / rate
    phase = rng.uniform(0, 2 * np.pi, n)
    q = np.sin(2 * np.pi * 0.2 * t[:, None] + phase) + 1e-4 * rng.standard_normal((N, n))
    dq = 2 * np.pi * 0.2 * np.cos(2 * np.pi * 0.2 * t[:, None] + phase)
    tau = 10 * rng.standard_normal((N, n))
    return JointLog(t=t, q=q, dq=dq, tau=tau, joint_names=[f"joint_{i + 1}" for i in range(n)],
                    dq_ref=dq + 1e-3, q_ref=q + 1e-3)


def reference_decode(path: Path, topic: str):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    log_time, sec, nsec, pos, vel, eff, names = [], [], [], [], [], [], None
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, _channel, message, msg in reader.iter_decoded_messages(topics=[topic]):
            log_time.append(message.log_time)
            sec.append(msg.header.stamp.sec)
            nsec.append(msg.header.stamp.nanosec)
            pos.append(msg.position)
            vel.append(msg.velocity)
            eff.append(msg.effort)
            names = msg.name
    return {
        "names": tuple(names), "log_time": np.array(log_time, dtype=np.int64),
        "stamp_sec": np.array(sec, dtype=np.int64), "stamp_nanosec": np.array(nsec, dtype=np.int64),
        "position": np.array(pos), "velocity": np.array(vel), "effort": np.array(eff),
    }


def fast_decode(path: Path, topic: str):
    d = decode_topic(path, topic)
    return {"names": d.names, "log_time": d.log_time, "stamp_sec": d.stamp_sec,
            "stamp_nanosec": d.stamp_nanosec, **d.values}


def info_command(path: Path) -> None:
    """Run ``arcollide info path`` (the console script of this environment), output discarded."""
    exe = shutil.which("arcollide", path=str(Path(sys.executable).parent)) or shutil.which("arcollide")
    subprocess.run([exe, "info", str(path)], stdout=subprocess.DEVNULL, check=True)


def timed(fn, repeats: int):
    """Median wall time (s), median CPU time (s: this process and its children, user + system), last result.

    On a machine shared with other jobs a process waits for a core, and wall
    time grows with the load; its CPU time does not, so both are printed.
    """
    import resource

    def cpu() -> float:
        own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    walls, cpus, out = [], [], None
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), cpu()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(cpu() - c0)
    return statistics.median(walls), statistics.median(cpus), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="bag length in s (3600 = one hour)")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate in Hz")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--reference-repeats", type=int, default=None,
                    help="repeats of the slow baseline (default: --repeats)")
    ap.add_argument("--keep", type=Path, default=None, help="write the bag here and keep it")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        path = args.keep or Path(tmp) / "bench.mcap"
        log = make_log(args.seconds, args.rate)
        t0 = time.perf_counter()
        write_log(log, path)
        t_write = time.perf_counter() - t0
        n = log.n_samples
        print(f"bag: {args.seconds:g} s at {args.rate:g} Hz, 6 joints: {n} state + {n} target messages, "
              f"{path.stat().st_size / 2**20:.1f} MiB (written in {t_write:.1f} s)")

        ref_rep = args.reference_repeats or args.repeats
        t_ref, c_ref, ref = timed(lambda: reference_decode(path, "/joint_states"), ref_rep)
        t_fast, c_fast, fast = timed(lambda: fast_decode(path, "/joint_states"), args.repeats)
        t_log, c_log, full = timed(lambda: read_log(path), args.repeats)
        t_info, c_info, _ = timed(lambda: info_command(path), args.repeats)

        assert ref["names"] == fast["names"], (ref["names"], fast["names"])
        for key in ("log_time", "stamp_sec", "stamp_nanosec", "position", "velocity", "effort"):
            assert ref[key].shape == fast[key].shape, key
            assert np.array_equal(ref[key], fast[key]), f"{key} differs from the reference decoder"
        assert np.array_equal(full.q, ref["position"]) and np.array_equal(full.tau, ref["effort"])
        print("arrays identical to the reference decoder: yes")
        print(f"medians: reference of {ref_rep} runs, the others of {args.repeats}; wall time, CPU time in brackets")
        print(f"reference mcap_ros2 DecoderFactory: {t_ref:8.3f} s ({c_ref:7.3f})  {n / t_ref:12,.0f} msg/s")
        print(f"arcollide decode_topic:             {t_fast:8.3f} s ({c_fast:7.3f})  {n / t_fast:12,.0f} msg/s")
        print(f"arcollide read_log (state+target):  {t_log:8.3f} s ({c_log:7.3f})  {n / t_log:12,.0f} msg/s of state")
        print(f"arcollide info FILE (subprocess):   {t_info:8.3f} s ({c_info:7.3f})  the whole command, start-up "
              f"included")
        print(f"ratio reference / decode_topic: {t_ref / t_fast:.1f}x wall, {c_ref / c_fast:.1f}x CPU")
        print(f"ratio reference / read_log:     {t_ref / t_log:.1f}x wall, {c_ref / c_log:.1f}x CPU")
        print(f"ratio reference / arcollide info: {t_ref / t_info:.1f}x wall, {c_ref / c_info:.1f}x CPU "
              f"(bar on the 10-minute bag: at least 30x)")

if __name__ == "__main__":
    main()
