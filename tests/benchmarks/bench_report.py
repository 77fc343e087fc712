"""Benchmark of report rendering on a 1-hour 1 kHz 6-joint log (run as a script, not collected by pytest).

    /work/venv/bin/python tests/benchmarks/bench_report.py [LOG]

A 1-hour log is made by repeating a bundled 16 s collision log (default
data/collisions_03.mcap, labels repeated with it) back to back on one clock,
written as Parquet. Timed, medians of repeats:

* ``analyse``: read the log, run the detector (observer, rate, gate,
  events), evaluate, min/max-decimate every signal (what a report worker does);
* ``draw``: build the log page (6 joints x 3 signals) from the decimated data
  and save it as PNG and as a PDF page;
* ``report``: the whole ``build_report`` of that log (every page, PDF + PNG);
* baseline ``naive``: one axis of that page (joint 1's residual) drawn with
  every one of the 3.6 million samples, against the same axis decimated.

Also checks on the 1-hour signal that decimation kept the global peak of
every joint and signal.
"""

from __future__ import annotations

import io
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
REPEATS = 3


def _hour_log(src: Path, out_dir: Path) -> Path:
    from arcollide.logs import JointLog, Labels, read_labels, read_log, write_labels, write_log
    from arcollide.robot import load_robot

    robot = load_robot(ROOT / "configs" / "ar10.toml")
    log = read_log(src, robot=robot)
    labels = read_labels(src)
    period = float(log.t[-1] - log.t[0]) + float(np.median(np.diff(log.t)))
    k = int(np.ceil(3600.0 / period))
    t = np.concatenate([log.t - log.t[0] + i * period for i in range(k)])
    tile = lambda a: None if a is None else np.tile(a, (k, 1))  # noqa: E731
    big = JointLog(t=t, q=tile(log.q), dq=tile(log.dq), tau=tile(log.tau), joint_names=log.joint_names,
                   dq_ref=tile(log.dq_ref), q_ref=tile(log.q_ref))
    path = out_dir / "hour.parquet"
    write_log(big, path)
    if labels is not None:
        start = np.concatenate([labels.start - log.t[0] + i * period for i in range(k)])
        end = np.concatenate([labels.end - log.t[0] + i * period for i in range(k)])
        write_labels(path, Labels(start, end))
    return path


def _median_time(fn, repeats=REPEATS):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from arcollide.detect import load_detector
    from arcollide.friction import fit_friction, robot_gravity
    from arcollide.logs import read_log
    from arcollide.report import figures, style
    from arcollide.report.decimate import minmax_decimate
    from arcollide.report.logdata import analyse_log
    from arcollide.robot import load_robot

    src = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "data" / "collisions_03.mcap"
    robot = load_robot(ROOT / "configs" / "ar10.toml")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sweeps = sorted((ROOT / "data").glob("sweep_joint_*.mcap"))
        friction = fit_friction([read_log(p, robot=robot) for p in sweeps], gravity=robot_gravity(robot)).friction_set
        det = tmp / "detector.toml"
        det.write_text(
            'format = "arcollide-detector"\n[detector]\nkind = "rate+residual"\ndebounce = 3\n'
            "[observer]\ngain = 50.0\nrate_filter_s = 0.01\n[thresholds]\nrate = 900.0\nresidual = 25.0\n"
            '[gate]\nkind = "velocity_error"\nthreshold = 0.05\nhold_s = 0.2\n')
        config = load_detector(det)
        path = _hour_log(src, tmp)
        n = read_log(path, robot=robot).n_samples
        print(f"log: {path.name}, {n} samples x 6 joints ({n / 1000 / 60:.1f} min at 1 kHz)")

        t_analyse, data = _median_time(lambda: analyse_log(path, robot, friction, config), repeats=1)
        print(f"analyse (read, detect, evaluate, decimate): {t_analyse:.2f} s")

        def draw():
            fig = figures.log_page(data)
            fig.savefig(io.BytesIO(), format="png", dpi=style.DPI_PNG)
            fig.savefig(io.BytesIO(), format="pdf")
            plt.close(fig)

        t_draw, _ = _median_time(draw)
        print(f"draw the log page (18 axes) as PNG + PDF: {t_draw:.2f} s  (median of {REPEATS})")

        from arcollide.friction import write_friction
        from arcollide.report import ReportInputs, build_report

        fpath = tmp / "friction.toml"
        write_friction(fpath, friction)
        rin = ReportInputs(logs=[path], robot=ROOT / "configs" / "ar10.toml", friction=fpath, detector=det)
        t0 = time.perf_counter()
        rep = build_report(rin, tmp / "report", ("pdf", "png"))
        print(f"whole report of the 1-hour log (build_report, PDF + PNG, {len(rep.pages)} pages with zooms "
              f"capped at 8 per kind): {time.perf_counter() - t0:.1f} s")

        # baseline: one axis with every sample vs the same axis decimated
        from arcollide.detect.pipeline import detect_log

        res = detect_log(read_log(path, robot=robot), robot, friction, config)
        t, r = res.terms.t, res.signals.residual[:, 0]
        for k in range(res.signals.residual.shape[1]):
            for sig in (res.signals.residual, res.signals.rate):
                _, y = minmax_decimate(t, sig[:, k])
                assert y.max() == sig[:, k].max() and y.min() == sig[:, k].min()
        print("decimation kept every joint's global max and min of r and r' (1-hour signal)")

        def one_axis(tt, yy):
            fig, ax = plt.subplots(figsize=(5.5, 1.6))
            ax.plot(tt, yy, lw=0.8)
            fig.savefig(io.BytesIO(), format="png", dpi=style.DPI_PNG)
            buf = io.BytesIO()
            fig.savefig(buf, format="pdf")
            plt.close(fig)
            return buf.getbuffer().nbytes

        t_naive, size_naive = _median_time(lambda: one_axis(t, r))
        td, yd = minmax_decimate(t, r)
        t_dec, size_dec = _median_time(lambda: one_axis(td, yd))
        t_decimate, _ = _median_time(lambda: minmax_decimate(t, res.signals.residual))
        print(f"decimate r (6 joints, {t.size} samples each): {t_decimate * 1000:.0f} ms")
        print(f"one axis as PNG + PDF, every sample (baseline 'naive'): {t_naive:.2f} s, PDF {size_naive / 1e6:.1f} MB; "
              f"decimated: {t_dec:.3f} s, PDF {size_dec / 1e3:.0f} kB; ratio naive/decimated time "
              f"{t_naive / t_dec:.1f}x, PDF size {size_naive / size_dec:.0f}x")
        print(f"estimated naive log page (18 such axes): {18 * t_naive:.0f} s, PDF {18 * size_naive / 1e6:.0f} MB; "
              f"decimated page {t_draw:.2f} s")


if __name__ == "__main__":
    main()
