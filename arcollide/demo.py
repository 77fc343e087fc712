"""The whole job on a data directory: what ``arcollide demo`` runs (README Quick start).

Steps, each a library call of the command with the same name, every
intermediate file written into the output directory:

1. ``fit-friction`` on the sweep logs -> ``friction.toml`` (+ friction JSON);
2. ``fit-model`` on the collision-free time of the training logs (label
   windows left out), a collision-free log held apart -> ``model.toml`` and
   ``fit_model.json`` (the nominal model's format; ``.urdf`` for a URDF);
3. ``tune`` on the training labeled logs with the identified model ->
   ``detector.toml`` and ``tune.json``, and again with the nominal model ->
   ``detector_nominal.toml`` and ``tune_nominal.json`` (fit-model's claim,
   measured: tuning with the identified model beats tuning with the nominal);
4. ``evaluate`` on the held-apart labeled logs -> ``evaluation.json``;
5. ``sensitivity`` of the tuned detector: virtual collisions injected into
   the held-apart collision-free log -> ``sensitivity/sensitivity.json``;
6. ``report`` on the held-apart logs -> ``report.pdf`` and PNGs, with tune's
   ablation, the fit-model page, the sensitivity pages and the
   nominal-model detector as a comparison row.

Split: logs are grouped into sweeps (``sweep*``, or no labels sidecar),
labeled logs with collisions and collision-free labeled logs; the last log
(by name) of each labeled group is held apart when the group has two or
more, the rest are training logs.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arcollide._fileio import atomic_path
from arcollide.errors import DemoError
from arcollide._serialize import to_json


@dataclass
class DemoSplit:
    """Which log does what in the demo."""

    sweeps: list[Path]
    train: list[Path]
    holdout: list[Path]
    fit_model_holdout: list[Path]

    def as_dict(self) -> dict[str, list[str]]:
        """Plain paths."""
        return {k: [str(p) for p in v] for k, v in self.__dict__.items()}


def split_data(data_dir: str | Path) -> DemoSplit:
    """Sweeps, training and held-apart logs of a data directory (rule: module docstring).

    Raises
    ------
    DemoError
        No sweep log, no labeled log, or no collision-free time to hold apart.
    """
    from arcollide.logs import expand_log_paths, read_labels

    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise DemoError(f"{data_dir}: data directory not found (without --data the demo runs on the bundled "
                        "sample set; arcollide simulate sample-data --out DIR writes a copy)")
    paths = expand_log_paths([data_dir])
    sweeps, colliding, free = [], [], []
    for p in paths:
        labels = read_labels(p)
        if labels is None:
            sweeps.append(p)
        elif len(labels):
            colliding.append(p)
        else:
            free.append(p)
    if not sweeps:
        raise DemoError(f"{data_dir}: no sweep log (a log without labels sidecar) for fit-friction")
    if not colliding:
        raise DemoError(f"{data_dir}: no labeled log with collisions for tune")
    train, hold = [], []
    for group in (colliding, free):
        group = sorted(group)
        if len(group) >= 2:
            train += group[:-1]
            hold.append(group[-1])
        else:
            train += group
    if not hold:
        raise DemoError(f"{data_dir}: one labeled log only; the demo needs two to hold one apart")
    fm_hold = [p for p in hold if p in free] or hold[-1:]
    return DemoSplit(sweeps, sorted(train), sorted(hold), fm_hold)


@dataclass
class DemoResult:
    """What the demo produced and measured."""

    out_dir: Path
    split: DemoSplit
    friction_rms: dict[str, float]
    friction_models: dict[str, str]
    payload_kg: float | None
    fit_model_residual: dict[str, Any]
    heldout: dict[str, Any]
    heldout_nominal: dict[str, Any] | None
    report_pdf: Path | None
    report_pages: int
    files: dict[str, Path]
    seconds: dict[str, float] = field(default_factory=dict)
    tune_warnings: list[str] = field(default_factory=list)
    sensitivity_force_95: list[dict] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        """JSON summary (``demo --json`` and ``demo.json``)."""
        return {
            "out": str(self.out_dir),
            "split": self.split.as_dict(),
            "friction_rms_nm": self.friction_rms,
            "friction_models": self.friction_models,
            "payload_kg": self.payload_kg,
            "fit_model_residual": self.fit_model_residual,
            "heldout": self.heldout,
            "heldout_tuned_with_nominal_model": self.heldout_nominal,
            "report": str(self.report_pdf) if self.report_pdf else None,
            "report_pages": self.report_pages,
            "files": {k: str(v) for k, v in self.files.items()},
            "seconds": {k: round(v, 2) for k, v in self.seconds.items()},
            "tune_warnings": self.tune_warnings,
            "sensitivity_force_95": self.sensitivity_force_95,
        }


def _write_json(path: Path, doc: dict) -> Path:

    with atomic_path(path) as tmp:
        tmp.write_text(to_json(doc) + "\n", encoding="utf-8")
    return path


def _evaluate(paths, robot, friction, detector, jobs):
    from arcollide.detect.run import evaluate_outcomes, run_files

    return evaluate_outcomes(run_files(paths, robot, friction, detector, evaluate=True, jobs=jobs))


def run_demo(out_dir: str | Path = "reports/demo", data_dir: str | Path | None = None,
             robot_path: str | Path | None = None, jobs: int = 1, formats=("pdf", "png"),
             max_candidates: int = 1000, compare_nominal: bool = True, max_zooms: int = 8,
             sensitivity_trials: int = 20,
             echo: Callable[[str], None] | None = None) -> DemoResult:
    """Run fit-friction, fit-model, tune, evaluate and report on a data directory.

    Parameters
    ----------
    out_dir : path
        Directory for every intermediate file and the report.
    data_dir : path, optional
        Sweeps and labeled logs; default the bundled sample set
        (:func:`arcollide.bundled.sample_data_dir`).
    robot_path : path, optional
        Nominal robot model; default the bundled AR10
        (:func:`arcollide.bundled.config_path`).
    jobs : int
        Worker processes (0: one per core).
    formats : sequence of str
        Report formats (``pdf``, ``png``).
    max_candidates : int
        Tune's candidate budget.
    compare_nominal : bool
        Also tune with the nominal model, for the comparison row.
    max_zooms : int
        Report zoom pages per log and kind.
    sensitivity_trials : int
        Virtual collisions per link, kind and force of the sensitivity step
        (0: no sensitivity step).
    echo : callable, optional
        Progress lines (one per step).

    Raises
    ------
    ArcollideError
        From any step, naming the file at fault.
    """
    from arcollide._fileio import file_record
    from arcollide.identify import fit_model, write_fitted_model
    from arcollide.friction import fit_friction, robot_gravity, write_friction
    from arcollide.logs import read_log
    from arcollide.report import ReportInputs, build_report
    from arcollide.robot import load_robot
    from arcollide.tune import SearchSpace, TuneOptions, tune_files, write_result

    from arcollide.bundled import config_path, sample_data_dir
    from arcollide.detect.sensitivity import run_sensitivity
    from arcollide.detect.sensitivity import write_result as write_sensitivity

    say = echo or (lambda s: None)
    out = Path(out_dir)
    # a RobotFile (--base/--tip) stays one: every load below applies its chain
    robot_path = robot_path if robot_path is not None else config_path()
    data_dir = data_dir if data_dir is not None else sample_data_dir()
    split = split_data(data_dir)  # before creating --out: a bad data directory leaves nothing behind
    load_robot(robot_path)
    out.mkdir(parents=True, exist_ok=True)
    seconds: dict[str, float] = {}
    files: dict[str, Path] = {}
    t0 = time.perf_counter()

    say(f"fit-friction on {len(split.sweeps)} sweep logs")
    nominal = load_robot(robot_path)
    sweeps = [read_log(p, robot=nominal) for p in split.sweeps]
    analysis = fit_friction(sweeps, gravity=robot_gravity(nominal), jobs=jobs,
                            provenance={"robot": file_record(robot_path)})
    files["friction"] = write_friction(out / "friction.toml", analysis.friction_set)
    files["friction_summary"] = _write_json(out / "friction.json", analysis.summary())
    seconds["fit_friction"] = time.perf_counter() - t0

    t = time.perf_counter()
    say(f"fit-model on the collision-free time of {len(split.train)} training logs, "
        f"{', '.join(p.name for p in split.fit_model_holdout)} held apart")
    fm = fit_model(split.train + split.fit_model_holdout, robot_path, files["friction"],
                   holdout=split.fit_model_holdout, jobs=jobs)
    suffix = Path(robot_path).suffix
    model_path = out / ("model" + (suffix if suffix in (".toml", ".urdf") else ".toml"))
    files["model"] = write_fitted_model(fm, model_path, files["friction"])
    fm_summary = fm.summary()
    fm_summary["model_file"] = str(model_path)
    files["fit_model_summary"] = _write_json(out / "fit_model.json", fm_summary)
    seconds["fit_model"] = time.perf_counter() - t

    def tune_with(robot: Path, tag: str) -> tuple[Path, Path, dict]:
        say(f"tune on {len(split.train)} training logs with the {tag} model, "
            f"{len(split.holdout)} held-out logs scored")
        result = tune_files(split.train, robot, files["friction"], split.holdout, SearchSpace(),
                            TuneOptions(max_candidates=max_candidates, jobs=jobs, progress=False))
        suffix = "" if tag == "identified" else "_nominal"
        det = write_result(result, out / f"detector{suffix}.toml")
        summ = _write_json(out / f"tune{suffix}.json", result.summary)
        return Path(det), summ, result.summary

    t = time.perf_counter()
    files["detector"], files["tune_summary"], tune_summary = tune_with(files["model"], "identified")
    if compare_nominal:
        files["detector_nominal"], files["tune_nominal_summary"], _ = tune_with(robot_path, "nominal")
    seconds["tune"] = time.perf_counter() - t

    t = time.perf_counter()
    say(f"evaluate on the held-out logs {', '.join(p.name for p in split.holdout)}")
    ev = _evaluate(split.holdout, files["model"], files["friction"], files["detector"], jobs)
    files["evaluation"] = _write_json(out / "evaluation.json", ev.as_dict())
    ev_nominal = None
    if compare_nominal:
        ev_nominal = _evaluate(split.holdout, robot_path, files["friction"], files["detector_nominal"], jobs)
        files["evaluation_nominal"] = _write_json(out / "evaluation_nominal.json", ev_nominal.as_dict())
    seconds["evaluate"] = time.perf_counter() - t

    t = time.perf_counter()
    free_holdout = [p for p in split.holdout if p in split.fit_model_holdout]
    sensitivity = None
    if free_holdout and sensitivity_trials > 0:
        say(f"sensitivity: virtual collisions in {', '.join(p.name for p in free_holdout)}")
        sensitivity = run_sensitivity(free_holdout, files["model"], files["friction"], files["detector"],
                                      trials=sensitivity_trials, jobs=jobs)
        files["sensitivity"] = write_sensitivity(sensitivity, out / "sensitivity")
    seconds["sensitivity"] = time.perf_counter() - t

    t = time.perf_counter()
    say("report")
    inputs = ReportInputs(
        logs=split.holdout, robot=files["model"], friction=files["friction"], detector=files["detector"],
        sweeps=split.sweeps, tune_summary=files["tune_summary"], fit_model_summary=files["fit_model_summary"],
        baseline_detector=files.get("detector_nominal"), baseline_robot=robot_path if compare_nominal else None,
        baseline_name="tuned with the nominal model", main_name="tuned with the identified model",
        friction_analysis=analysis, sensitivity=files.get("sensitivity"),
    )
    rep = build_report(inputs, out, formats, jobs=jobs, max_zooms=max_zooms)
    seconds["report"] = time.perf_counter() - t
    seconds["total"] = time.perf_counter() - t0

    result = DemoResult(
        out_dir=out, split=split,
        friction_rms={j: float(a.fit.rms) for j, a in analysis.joints.items()},
        friction_models={j: a.chosen for j, a in analysis.joints.items()},
        payload_kg=float(fm.result.payload.mass),
        fit_model_residual=fm.residual,
        heldout=ev.totals.as_dict(with_labels=False),
        heldout_nominal=ev_nominal.totals.as_dict(with_labels=False) if ev_nominal else None,
        report_pdf=rep.pdf, report_pages=len(rep.pages), files=files, seconds=seconds,
        tune_warnings=list(tune_summary.get("warnings", [])),
        sensitivity_force_95=list(sensitivity.doc["force_95"]) if sensitivity is not None else [],
    )
    _write_json(out / "demo.json", result.as_dict())
    return result


def _fmt(v, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def format_demo(result: DemoResult) -> str:
    """The short summary ``arcollide demo`` prints."""
    lines = ["friction RMS per joint [N m]: " + ", ".join(
        f"{j} {v:.3g} ({result.friction_models[j]})" for j, v in result.friction_rms.items())]
    lines.append(f"payload found by fit-model: {_fmt(result.payload_kg, '.2f')} kg (the bundled set has no log of "
                 "the arm without its payload, so the mass leans on the prior; see fit-model --unloaded)")
    hold = result.fit_model_residual.get("holdout") or {}
    if hold.get("nominal") and hold.get("identified"):
        lines.append("collision-free residual RMS on the held-apart log [N m], nominal -> identified: " + ", ".join(
            f"{a:.2g}->{b:.2g}" for a, b in zip(hold["nominal"]["rms"], hold["identified"]["rms"])))

    def metrics(tag: str, m: dict) -> str:
        d = m["delay_ms"]
        return (f"{tag}: recall {_fmt(m['recall'], '.3f')} ({m['detected']}/{m['collisions']}), "
                f"false alarms {m['false_alarms']} in {m['free_motion_s'] / 60:.1f} min "
                f"({_fmt(m['false_alarms_per_hour'], '.1f')}/h), delay median {_fmt(d['median'], '.0f')} ms, "
                f"p95 {_fmt(d['p95'], '.0f')} ms")

    names = ", ".join(p.name for p in result.split.holdout)
    lines.append(metrics(f"held-out ({names}), tuned with the identified model", result.heldout))
    if result.heldout_nominal:
        lines.append(metrics("held-out, tuned with the nominal model", result.heldout_nominal))
    lines += [f"tune warned: {w}" for w in result.tune_warnings]
    if result.sensitivity_force_95:
        def force(row):
            f = row["force_95"]
            return "not reached" if f is None else f"{f['force_n']:g} N"

        by_link: dict[str, dict[str, str]] = {}
        for row in result.sensitivity_force_95:
            by_link.setdefault(row["name"], {})[row["kind"]] = force(row)
        lines.append("sensitivity (virtual collisions, force detected in 95 % of trials, soft / hard): " + ", ".join(
            f"{name} {k.get('soft', '-')} / {k.get('hard', '-')}" for name, k in by_link.items()))
    s = result.seconds
    lines.append(f"time: {s.get('total', 0):.0f} s (fit-friction {s.get('fit_friction', 0):.0f}, fit-model "
                 f"{s.get('fit_model', 0):.0f}, tune {s.get('tune', 0):.0f}, evaluate {s.get('evaluate', 0):.0f}, "
                 f"sensitivity {s.get('sensitivity', 0):.0f}, report {s.get('report', 0):.0f})")
    lines.append(f"report: {result.report_pdf or result.out_dir} ({result.report_pages} pages); "
                 f"intermediate files in {result.out_dir}")
    return "\n".join(lines)
