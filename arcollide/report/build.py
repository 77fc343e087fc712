"""Assemble a report: analyse the logs, draw every page, write PDF and PNGs atomically.

:func:`build_report` is what ``arcollide report`` calls. Pages are drawn one
at a time and written at once to a staging directory (each figure is closed
after writing, so memory stays flat); only when every page is written are the
files moved into the output directory. A failure leaves the output directory
as it was: no half-written PDF, no mix of old and new PNGs.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.backends.backend_pdf import PdfPages  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from arcollide import __version__  # noqa: E402
from arcollide._fileio import read_json, sha256_file  # noqa: E402
from arcollide._parallel import parallel_map  # noqa: E402
from arcollide._serialize import to_json  # noqa: E402
from arcollide._storage import as_path  # noqa: E402
from arcollide.errors import ReportError  # noqa: E402
from arcollide.report import figures, style  # noqa: E402
from arcollide.report.logdata import MAX_ZOOMS_PER_KIND, LogData, analyse_log  # noqa: E402
from arcollide.report.summary import (  # noqa: E402
    MetricRow,
    ablation_rows,
    detector_lines,
    friction_lines,
    label_lines,
    metrics_table,
    robot_lines,
    selected_rows,
    text_pages,
)

FORMATS = ("pdf", "png")
PDF_NAME = "report.pdf"
MANIFEST_NAME = "report.json"


@dataclass
class ReportInputs:
    """Files a report is made from.

    Attributes
    ----------
    logs : list of Path
        Logs to show (labels sidecars beside them are used when present).
    robot, friction, detector : Path
        Robot model, friction TOML and detector TOML the logs are run with.
    sweeps : list of Path
        Sweep logs for the friction pages (Fig. 3-5); empty: no friction pages.
    tune_summary : Path or None
        ``arcollide tune --json`` output (ablation rows).
    fit_model_summary : Path or None
        ``arcollide fit-model --summary`` output (the fit-model page).
    baseline_detector, baseline_robot : Path or None
        A second detector (e.g. tuned with the nominal model) evaluated on
        the same logs with its own robot model, as a comparison row.
    tolerance : float
        Matching tolerance after a label's end, s.
    baseline_name, main_name : str
        Row names of the two detectors in the metrics table.
    friction_analysis : FrictionAnalysis, optional
        The analysis of ``sweeps`` when the caller has it already (the demo
        ran fit-friction); otherwise the sweeps are analysed again.
    sensitivity : Path or None
        ``arcollide sensitivity --out`` results (the sensitivity pages).
    """

    logs: list[Path]
    robot: Path
    friction: Path
    detector: Path
    sweeps: list[Path] = field(default_factory=list)
    tune_summary: Path | None = None
    fit_model_summary: Path | None = None
    baseline_detector: Path | None = None
    baseline_robot: Path | None = None
    baseline_name: str = "baseline detector"
    main_name: str = "this detector"
    tolerance: float = 0.1
    friction_analysis: Any = None
    sensitivity: Path | None = None


@dataclass
class ReportResult:
    """What a report run wrote and measured."""

    out_dir: Path
    pdf: Path | None
    pngs: list[Path]
    pages: list[str]
    rows: list[MetricRow]
    seconds: float
    logs: list[LogData] = field(repr=False, default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """JSON summary (``report --json`` and ``report.json``)."""
        return {
            "out": str(self.out_dir),
            "pdf": str(self.pdf) if self.pdf else None,
            "png": [str(p) for p in self.pngs],
            "pages": self.pages,
            "metrics": [r.as_dict() for r in self.rows],
            "seconds": round(self.seconds, 3),
        }


def parse_formats(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"pdf,png"`` -> ("pdf", "png"); ReportError on anything else."""
    items = text.split(",") if isinstance(text, str) else list(text)
    out = tuple(dict.fromkeys(s.strip().lower() for s in items if s.strip()))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise ReportError(f"--format: {', '.join(bad) or 'nothing'} given; expected pdf, png or pdf,png")
    return out


def _load(inputs: ReportInputs):
    from arcollide.detect import load_detector
    from arcollide.friction import load_friction
    from arcollide.robot import load_robot

    model = load_robot(inputs.robot)
    friction = load_friction(inputs.friction)
    config = load_detector(inputs.detector)
    missing = [j for j in model.joint_names if j not in friction.joints]
    if missing:
        raise ReportError(f"{inputs.friction}: no friction for joints {missing} of the robot {inputs.robot}")
    config.check_joints(model.joint_names, f"the robot {inputs.robot}")
    return model, friction, config


def _analyse_worker(args) -> LogData:
    path, robot, friction_path, detector, tolerance, max_zooms = args
    from arcollide.detect import load_detector
    from arcollide.friction import load_friction
    from arcollide.robot import load_robot

    return analyse_log(path, load_robot(robot), load_friction(friction_path), load_detector(detector),
                       tolerance, max_zooms=max_zooms)


def analyse_logs(paths: Sequence[Path], robot: Path, friction: Path, detector: Path, tolerance: float = 0.1,
                 jobs: int = 1, max_zooms: int = MAX_ZOOMS_PER_KIND) -> list[LogData]:
    """:func:`~arcollide.report.logdata.analyse_log` for every log, in worker processes when ``jobs > 1``."""
    args = [(as_path(p), robot, friction, detector, tolerance, max_zooms) for p in paths]
    return parallel_map(_analyse_worker, args, jobs=jobs, progress="report: logs")


def _evaluate_baseline(inputs: ReportInputs, jobs: int) -> MetricRow | None:
    from arcollide.detect.metrics import total_metrics
    from arcollide.detect.run import run_files

    if inputs.baseline_detector is None:
        return None
    robot = inputs.baseline_robot or inputs.robot
    outcomes = run_files(inputs.logs, robot, inputs.friction, inputs.baseline_detector, evaluate=True,
                         tolerance=inputs.tolerance, jobs=jobs)
    labeled = [o.metrics for o in outcomes if o.metrics is not None]
    if not labeled:
        return None
    return MetricRow.from_metrics(inputs.baseline_name, f"evaluated here, robot {Path(robot).name}, "
                                  f"detector {Path(inputs.baseline_detector).name}", total_metrics(labeled))


def _hash_lines(title: str, paths: Sequence[Path]) -> list[str]:
    lines = [title]
    for p in paths:
        lines.append(f"  {sha256_file(p)}  {p}")
    return lines


def metric_rows(inputs: ReportInputs, logs: Sequence[LogData], config, tune_doc, jobs: int) -> list[MetricRow]:
    """Rows of the metrics table: totals here, per log, baseline, tune's ablation and training."""
    from arcollide.detect.metrics import total_metrics

    labeled = [d for d in logs if d.metrics is not None]
    rows = []
    if labeled:
        rows.append(MetricRow.from_metrics(f"{inputs.main_name} (total)",
                                           f"evaluated here on {len(labeled)} logs",
                                           total_metrics([d.metrics for d in labeled])))
    baseline = _evaluate_baseline(inputs, jobs)
    if baseline is not None:
        rows.append(baseline)
    for d in labeled:
        rows.append(MetricRow.from_metrics(f"  {d.name}", "evaluated here", d.metrics))
    if tune_doc is not None:
        src = f"tune summary {inputs.tune_summary.name}"
        rows += selected_rows(tune_doc, src)
        rows += ablation_rows(tune_doc, src)
    elif config.training:
        rows += selected_rows(config.training, "detector TOML [training]")
        rows += ablation_rows(config.training, "detector TOML [training]")
    return rows


def _pages(inputs: ReportInputs, logs: list[LogData], model, friction, config, rows: list[MetricRow],
           tune_doc, jobs: int, sensitivity_doc=None) -> Iterator[tuple[str, Figure]]:
    """Every page of the report, in order, as (name, figure); names become PNG file names."""
    names = model.joint_names
    created = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [f"arcollide {__version__}, report created {created}", ""]
    lines += _hash_lines(f"logs ({len(inputs.logs)}), sha256:", inputs.logs)
    others = [p for p in (inputs.robot, inputs.friction, inputs.detector, inputs.tune_summary,
                          inputs.fit_model_summary, inputs.baseline_detector, inputs.baseline_robot,
                          inputs.sensitivity) if p]
    lines += _hash_lines("robot, friction, detector and summaries, sha256:", others)
    if inputs.sweeps:
        lines += _hash_lines(f"sweep logs ({len(inputs.sweeps)}), sha256:", inputs.sweeps)
    lines += ["", "robot"] + robot_lines(model)
    lines += ["", f"friction ({inputs.friction})"] + friction_lines(friction, names)
    lines += ["", f"detector ({inputs.detector})"] + ["  " + s for s in detector_lines(config, names)]
    for k, fig in enumerate(text_pages("arcollide report: inputs and settings", lines)):
        yield ("summary_inputs" if k == 0 else f"summary_inputs_{k + 1}"), fig
    mlines = metrics_table(rows) if rows else ["no labelled log among the report's logs: no metrics"]
    mlines += ["", "recall = detected / labelled collisions; FA/hour = false alarms per hour of collision-free time;",
               "delay = first matching detection minus label start (median and 95th percentile over detected collisions)."]
    if tune_doc is None and not any(r.name.startswith("ablation") for r in rows):
        mlines.append("no tune summary given (--tune-summary) and no ablation in the detector TOML: no ablation rows")
    mlines += [f"tune warned: {w}" for w in (tune_doc or {}).get("warnings", [])]
    labels = label_lines(logs)
    if len(labels) > 2:
        mlines += ["", "labelled collisions"] + labels
    for k, fig in enumerate(text_pages("metrics", mlines)):
        yield ("summary_metrics" if k == 0 else f"summary_metrics_{k + 1}"), fig

    if logs:
        yield "fig01_residual_joint3", figures.fig_single_joint(logs, "residual", "Fig. 1")
        yield "fig02_rate_joint3", figures.fig_single_joint(logs, "rate", "Fig. 2")
    if inputs.sweeps:
        from arcollide.report.friction_pages import friction_pages

        analysis = inputs.friction_analysis or sweep_analysis(inputs.sweeps, model, jobs)
        for name, fig in friction_pages(analysis):
            yield name, fig
    if logs:
        yield "fig08_joints2-5_collisions", figures.fig08(logs)
        gate_thr = None
        if config.gate.kind == "velocity_error":
            gate_thr = config.per_joint("[gate] threshold", config.gate.threshold, names)
            if len(set(gate_thr.tolist())) == 1:
                gate_thr = gate_thr[:1]
        if any(d.phase_windows for d in logs):
            yield "fig09_velocity_error", figures.fig09(logs, gate_thr)
    if inputs.fit_model_summary is not None:
        yield fit_model_page_for(inputs, friction, rows)
    if sensitivity_doc is not None:
        from arcollide.report.sensitivity_page import sensitivity_pages

        yield from sensitivity_pages(sensitivity_doc)
    for d in logs:
        yield f"log_{d.name}", figures.log_page(d)
        for kind in ("collision", "false_alarm"):
            shown, total = d.zoom_counts.get(kind, (0, 0))
            ws = [w for w in d.windows if w.kind == kind]
            for i, w in enumerate(ws):
                note = (f"zoom {i + 1} of {shown} shown; the log has {total} "
                        f"{'collisions' if kind == 'collision' else 'false alarms'}, only the first {shown} get a page"
                        if total > shown else "")
                yield f"zoom_{d.name}_{kind}{i + 1:02d}", figures.zoom_page(d, w, note)


def fit_model_page_for(inputs: ReportInputs, friction, rows: Sequence[MetricRow]) -> tuple[str, Figure]:
    """The fit-model page of a report (held-apart log, nominal vs identified)."""
    from arcollide.identify import RESIDUAL_GAIN
    from arcollide.report.fitmodel_page import (
        fit_model_inputs,
        fit_model_page,
        load_fit_model_summary,
        model_residual,
        residual_settings,
        summary_reading,
    )
    from arcollide.robot import load_robot

    summary = load_fit_model_summary(inputs.fit_model_summary)
    nominal_path, identified_path, held = fit_model_inputs(summary, Path(inputs.fit_model_summary), inputs.logs)
    res = model_residual(held, load_robot(nominal_path), load_robot(identified_path), friction,
                         *residual_settings(summary, RESIDUAL_GAIN), reading=summary_reading(summary))
    comparison = []
    main = next((r for r in rows if r.source.startswith("evaluated here on")), None)
    base = next((r for r in rows if r.name == inputs.baseline_name), None)
    if main is not None and base is not None:
        def fmt(r):
            d = "-" if r.delay_median_ms is None else f"{r.delay_median_ms:.0f}/{_p(r.delay_p95_ms)} ms"
            return (f"recall {_p(r.recall, '.3f')}, {r.false_alarms} false alarms "
                    f"({_p(r.false_alarms_per_hour, '.1f')}/h), delay median/p95 {d}")
        comparison = [f"{inputs.main_name}: {fmt(main)}", f"{inputs.baseline_name}: {fmt(base)}"]
    return f"fitmodel_residual_{res.log_path.stem}", fit_model_page(res, summary, comparison)


def _p(v, spec: str = ".0f") -> str:
    return "-" if v is None else format(v, spec)


def sweep_analysis(paths: Sequence[Path], model, jobs: int = 1):
    """Friction analysis of sweep logs (as ``fit-friction``), for the friction pages."""
    from arcollide.friction import fit_friction, robot_gravity
    from arcollide.logs import read_log

    logs = [read_log(p, robot=model) for p in paths]
    return fit_friction(logs, gravity=robot_gravity(model), jobs=jobs)


def _previous_files(out_dir: Path) -> list[Path]:
    manifest = out_dir / MANIFEST_NAME
    try:
        doc = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return []
    files = ([doc["pdf"]] if doc.get("pdf") else []) + list(doc.get("png") or [])
    return [out_dir / Path(f).name for f in files]


def build_report(inputs: ReportInputs, out_dir: str | Path, formats: Sequence[str] = FORMATS, jobs: int = 1,
                 max_zooms: int = MAX_ZOOMS_PER_KIND, dpi: int = style.DPI_PNG) -> ReportResult:
    """Analyse the logs and write the report (PDF and/or one PNG per page) into ``out_dir``.

    Parameters
    ----------
    inputs : ReportInputs
    out_dir : path
        Output directory: ``report.pdf``, ``<page>.png`` files and
        ``report.json`` (pages, files, metrics).
    formats : sequence of str
        ``pdf`` and/or ``png``.
    jobs : int
        Worker processes for the per-log analysis (0: one per core).
    max_zooms : int
        Zoom pages per log for collisions, and again for false alarms.
    dpi : int
        PNG resolution.

    Raises
    ------
    ArcollideError
        Bad inputs (one line naming the file). Nothing in ``out_dir`` changes then.
    """
    t_start = time.perf_counter()
    formats = parse_formats(formats)
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ReportError(f"--out {out_dir}: exists and is not a directory")
    if not inputs.logs and not inputs.sweeps and inputs.sensitivity is None:
        raise ReportError("no logs given: the report needs logs, --sweeps and/or --sensitivity")
    for path, what in ((inputs.robot, "robot model"), (inputs.friction, "friction file"),
                       (inputs.detector, "detector file"), (inputs.tune_summary, "tune summary"),
                       (inputs.fit_model_summary, "fit-model summary"),
                       (inputs.baseline_detector, "baseline detector"), (inputs.baseline_robot, "baseline robot")):
        if path is not None and not as_path(path).is_file():
            raise ReportError(f"{path}: {what} not found")
    model, friction, config = _load(inputs)
    tune_doc = read_json(inputs.tune_summary, ReportError, "tune summary") if inputs.tune_summary else None
    sensitivity_doc = None
    if inputs.sensitivity is not None:
        from arcollide.detect.sensitivity import load_result, result_path

        inputs = replace(inputs, sensitivity=result_path(inputs.sensitivity))
        sensitivity_doc = load_result(inputs.sensitivity, ReportError)
    if inputs.fit_model_summary is not None:
        from arcollide.report.fitmodel_page import (
            fit_model_inputs,
            load_fit_model_summary,
        )

        # fail before any log is analysed: the summary and the files it names
        fit_model_inputs(load_fit_model_summary(inputs.fit_model_summary), Path(inputs.fit_model_summary),
                         inputs.logs)
    logs = analyse_logs(inputs.logs, inputs.robot, inputs.friction, inputs.detector, inputs.tolerance, jobs,
                        max_zooms) if inputs.logs else []
    rows = metric_rows(inputs, logs, config, tune_doc, jobs)
    out_dir.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".report-", dir=out_dir))
    pages: list[str] = []
    pngs: list[Path] = []
    try:
        pdf = PdfPages(stage / PDF_NAME, metadata={"Title": f"arcollide report {out_dir.name}",
                                                   "Creator": f"arcollide {__version__}"}) if "pdf" in formats else None
        try:
            with plt.rc_context(style.RC):
                for name, fig in _pages(inputs, logs, model, friction, config, rows, tune_doc, jobs, sensitivity_doc):
                    if name in pages:
                        raise ReportError(f"internal: two report pages named {name}")
                    pages.append(name)
                    try:
                        if pdf is not None:
                            pdf.savefig(fig)
                        if "png" in formats:
                            fig.savefig(stage / f"{name}.png", dpi=dpi, format="png")
                            pngs.append(out_dir / f"{name}.png")
                    finally:
                        plt.close(fig)
        finally:
            if pdf is not None:
                pdf.close()
        result = ReportResult(out_dir, out_dir / PDF_NAME if pdf is not None else None, pngs, pages, rows,
                              time.perf_counter() - t_start, logs)
        (stage / MANIFEST_NAME).write_text(to_json(result.as_dict()) + "\n")
        stale = [p for p in _previous_files(out_dir) if p not in pngs and p != result.pdf]
        # every page is written: now move them in (the PDF last, so a reader
        # that sees the new PDF sees the new PNGs too), then drop old pages
        for p in pngs:
            os.replace(stage / p.name, p)
        if pdf is not None:
            os.replace(stage / PDF_NAME, out_dir / PDF_NAME)
        os.replace(stage / MANIFEST_NAME, out_dir / MANIFEST_NAME)
        for p in stale:
            if p.is_file():
                p.unlink()
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    result.seconds = time.perf_counter() - t_start
    return result


def upload_report(result: ReportResult, url) -> ReportResult:
    """Put a report built in a local directory under a URL (``s3://bucket/reports/day1``).

    Each file is uploaded whole (an object appears only complete): the PNG
    pages first, then the PDF, then ``report.json`` naming the URLs, so a
    reader that sees the new manifest sees the new pages. Pages of an
    earlier report at the URL that this one no longer has are left there.

    Returns
    -------
    ReportResult
        The same result, its paths the uploaded URLs.
    """
    import dataclasses

    from arcollide._storage import as_path, upload

    base = as_path(url)
    for p in result.pngs:
        upload(p, base / p.name)
    if result.pdf is not None:
        upload(result.pdf, base / result.pdf.name)
    out = dataclasses.replace(result, out_dir=base, pdf=base / result.pdf.name if result.pdf is not None else None,
                              pngs=[base / p.name for p in result.pngs])
    with tempfile.TemporaryDirectory(prefix=".report-") as scratch:
        manifest = Path(scratch) / MANIFEST_NAME
        manifest.write_text(to_json(out.as_dict()) + "\n")
        upload(manifest, base / MANIFEST_NAME)
    return out
