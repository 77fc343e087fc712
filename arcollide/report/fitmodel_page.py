"""The fit-model page: a held-apart log's residual with the nominal and the identified model.

Reads the JSON summary ``arcollide fit-model --summary`` writes (its
``robot`` is the nominal model, ``model_file`` the identified one,
``holdout_logs`` the logs it did not fit on) and recomputes the collision-free
momentum-observer residual r of one held-apart log with both models, with
the observer gain fit-model itself used for its before/after figures.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from arcollide._fileio import read_json
from arcollide.errors import ReportError
from arcollide.report import style
from arcollide.report.decimate import DEFAULT_BUCKETS, minmax_decimate


def load_fit_model_summary(path: str | Path) -> dict[str, Any]:
    """The fit-model JSON summary; ReportError naming the file when it is not one."""
    path = Path(path)
    doc = read_json(path, ReportError, "fit-model summary")
    if "residual" not in doc or "joints" not in doc:
        raise ReportError(f"{path}: not a fit-model summary (no 'residual' and 'joints'; "
                          "write it with arcollide fit-model --summary FILE)")
    return doc


def _resolve(base: Path, p: str) -> Path:
    path = Path(p)
    if path.exists() or path.is_absolute():
        return path
    alt = base.parent / path
    return alt if alt.exists() else path


@dataclass
class ModelResidual:
    """Residual r (N m) of one log with two models, decimated for drawing."""

    log_path: Path
    joint_names: tuple[str, ...]
    t_nominal: np.ndarray
    r_nominal: np.ndarray
    t_identified: np.ndarray
    r_identified: np.ndarray
    rms_nominal: np.ndarray
    rms_identified: np.ndarray
    max_nominal: np.ndarray
    max_identified: np.ndarray
    gain: float
    presliding: bool = False


def residual_settings(summary: dict[str, Any], default_gain: float) -> tuple[float, np.ndarray | None]:
    """(observer gain 1/s, presliding distances rad or None) of a fit-model summary, in its joint order."""
    res = summary.get("residual") or {}
    gain = float(res.get("gain_per_s", default_gain))
    table = (res.get("presliding") or {}).get("distance_rad")
    if not table:
        return gain, None
    return gain, np.array([float(table[j]) for j in summary["joints"]])


def summary_reading(summary: dict):
    """The time base and velocity a fit-model summary's logs were taken on (a summary from before
    the keys: the logs' own stamps and velocity)."""
    from arcollide.logs import Reading

    return Reading(summary.get("time_base", "stamps"), summary.get("velocity", "log"))


def model_residual(log_path: Path, nominal, identified, friction, gain: float,
                   presliding: np.ndarray | None = None, n_buckets: int = DEFAULT_BUCKETS,
                   reading=None) -> ModelResidual:
    """Momentum-observer residual of one log with the nominal and the identified model.

    The drawn residual is the whole log's r with fit-model's friction
    setting (``presliding`` distances in rad from its summary, else the
    friction of the measured velocity). RMS and max are over the samples
    fit-model counts (:func:`arcollide.identify.residual_with_mask`), on
    the log taken as fit-model took it (``reading``, a
    :class:`~arcollide.logs.Reading` from the summary: :func:`summary_reading`),
    so they equal the summary's before/after figures.
    """
    from arcollide.identify import LoadedLog, residual_with_mask
    from arcollide.logs import read_labels, read_log

    log = read_log(log_path, robot=nominal, reading=reading)
    labels = read_labels(log_path)
    windows = np.column_stack((labels.start, labels.end)) if labels is not None and len(labels) else None
    item = LoadedLog(log.reorder(nominal.joint_names), windows)
    out = {}
    for key, model in (("nominal", nominal), ("identified", identified)):
        r, counted = residual_with_mask(model, friction, item, gain, presliding)
        r0 = np.where(counted, r, 0.0)
        any_counted = counted.any(axis=0)
        rms = np.where(any_counted, np.sqrt((r0**2).sum(axis=0) / np.maximum(counted.sum(axis=0), 1)), np.nan)
        peak = np.where(any_counted, np.abs(r0).max(axis=0), np.nan)
        tt, rr = minmax_decimate(item.log.t, r, n_buckets)
        out[key] = (tt, rr, rms, peak)
    return ModelResidual(Path(log_path), tuple(nominal.joint_names), out["nominal"][0], out["nominal"][1],
                         out["identified"][0], out["identified"][1], out["nominal"][2], out["identified"][2],
                         out["nominal"][3], out["identified"][3], gain, presliding is not None)


def fit_model_inputs(summary: dict[str, Any], summary_path: Path, report_logs: list[Path]):
    """(nominal path, identified path, held-apart log) named by a fit-model summary.

    The held-apart log is the summary's first ``holdout_logs`` entry; without
    one, a collision-free report log not among its ``fit_logs``.
    """
    nominal = summary.get("robot")
    identified = summary.get("model_file")
    if not nominal or not identified:
        raise ReportError(f"{summary_path}: the fit-model summary names no 'robot' and 'model_file'")
    nominal, identified = _resolve(summary_path, nominal), _resolve(summary_path, identified)
    for p, what in ((nominal, "nominal robot"), (identified, "identified model")):
        if not p.is_file():
            raise ReportError(f"{summary_path}: its {what} {p} does not exist")
    held = [_resolve(summary_path, p) for p in summary.get("holdout_logs") or []]
    held = [p for p in held if p.is_file()]
    if not held:
        fitted = {Path(p).resolve() for p in summary.get("fit_logs") or []}
        held = [p for p in report_logs if Path(p).resolve() not in fitted]
    if not held:
        raise ReportError(f"{summary_path}: no held-apart log to show (summary has no existing "
                          "'holdout_logs' and every report log was fitted on)")
    return nominal, identified, held[0]


LINE_CHARS = 180
"""Characters per header line of the page (monospace 8.5 pt across a landscape page holds about 200)."""


def _rotor_text(joint: str, entry: dict[str, Any]) -> str:
    """One joint's reflected rotor inertia: value +/- standard error, or where it is only in a group."""
    # summaries of earlier versions hold the motor-side value as "identified" and no status
    value = entry.get("reflected", float("nan"))
    nominal = entry.get("reflected_nominal")
    tail = f" (nominal {nominal:.3g})" if nominal is not None else ""
    status = entry.get("status")
    if status is None:
        return f"{joint} {value:.3g}{tail}"
    if status == "identified":
        return f"{joint} {value:.3g} +/- {entry.get('reflected_std') or float('nan'):.2g}{tail}"
    return f"{joint} not identified on its own ({status}, below)"


def summary_lines(summary: dict[str, Any]) -> list[str]:
    """The header lines of the fit-model page: payload, rotor inertias, what is not identified, warnings."""
    lines = []
    pay = summary.get("payload") or {}
    if "mass" in pay:
        std = pay.get("mass_std")
        known = std is not None and pay.get("mass_status", "identified") == "identified"
        mass = f"{pay['mass']:.3f} +/- {std:.2g} kg" if known else f"{pay['mass']:.3f} kg, not identified on its own"
        lines.append(f"payload {mass}, com {np.round(pay.get('com', [np.nan] * 3), 3).tolist()} m"
                     f"{'' if pay.get('com_identified', True) else ' (com not identified)'}")
    rotor = summary.get("rotor_inertia") or {}
    if rotor:
        text = "reflected rotor inertia [kg m^2]: " + ", ".join(_rotor_text(j, v) for j, v in rotor.items())
        lines += textwrap.wrap(text, LINE_CHARS, subsequent_indent="    ")
    if "identified_parameters" in summary:
        base = summary.get("base_parameters")
        lines.append((f"{base} parameter combinations (base parameters) determined by joint torques, " if base else "")
                     + f"{summary['identified_parameters']} of {summary.get('parameters')} parameters on their own, "
                     f"condition number {summary.get('condition_number', float('nan')):.3g}")
    for item in summary.get("unidentified_key_parameters") or []:
        lines += textwrap.wrap(f"not identified: {item}", LINE_CHARS, subsequent_indent="    ")
    for item in summary.get("warnings") or []:
        lines += textwrap.wrap(f"warning: {item}", LINE_CHARS, subsequent_indent="    ")
    return lines


def fit_model_page(res: ModelResidual, summary: dict[str, Any], comparison: list[str] | None = None) -> Figure:
    """One axis per joint: r with the nominal model (grey) and the identified model (blue)."""
    n = len(res.joint_names)
    text = summary_lines(summary) + (comparison or [])
    fig = style.new_figure(style.PAGE_LANDSCAPE, layout=None)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    # the header block takes what its lines need; the axes get the rest
    line_h = 0.016
    top = 0.955 - line_h * (len(text) + 1)
    style.grid_margins(fig, top=top, bottom=0.06, hspace=0.18)
    for j, joint in enumerate(res.joint_names):
        ax = axes[j]
        ax.plot(res.t_nominal[:, j], res.r_nominal[:, j], color=style.NOMINAL_COLOR, lw=0.8,
                label=f"nominal model: RMS {res.rms_nominal[j]:.3g}, max {res.max_nominal[j]:.3g} N m")
        ax.plot(res.t_identified[:, j], res.r_identified[:, j], color=style.IDENTIFIED_COLOR, lw=0.8,
                label=f"identified model: RMS {res.rms_identified[j]:.3g}, max {res.max_identified[j]:.3g} N m")
        ax.set_ylabel(f"{joint}\nr [N m]", color=style.joint_color(j))
        ax.legend(loc="upper right", fontsize=7, ncol=2)
    axes[-1].set_xlabel("time [s]")
    axes[0].set_xlim(float(res.t_nominal[0, 0]), float(res.t_nominal[-1, 0]))
    fig.suptitle(f"fit-model: residual r of held-apart log {res.log_path.name}, nominal vs identified model "
                 f"(observer gain {res.gain:g} 1/s, {'presliding' if res.presliding else 'velocity'} friction; "
                 "RMS and max over the samples fit-model counts: after 1 s, outside labels"
                 f"{'' if res.presliding else ', joint moving'})", fontsize=11, y=0.99)
    fig.text(0.065, 0.955, "\n".join(text), fontsize=8.5, va="top", ha="left", family="monospace")
    return fig
