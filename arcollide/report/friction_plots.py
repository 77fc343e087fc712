"""Figures of a friction identification (paper Fig. 3-5 and the gravity check).

Every ``plot_*`` function draws one panel of one joint's
:class:`~arcollide.friction.analysis.JointAnalysis` into a given matplotlib
``Axes`` so that reports can compose them; :func:`joint_figures` and
:func:`save_joint_figures` make the standard per-joint PNGs. Only the Agg
backend is used (no display needed).
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from arcollide._fileio import atomic_path  # noqa: E402
from arcollide.friction.analysis import JointAnalysis  # noqa: E402
from arcollide.friction.models import get_model  # noqa: E402

_POS = "tab:blue"
_NEG = "tab:red"
_FIT = "black"
_CANDIDATE_STYLES = {
    "paper": ("tab:orange", "--"),
    "coulomb_viscous": ("tab:green", ":"),
    "stribeck": ("tab:purple", "-."),
    "sigmoid": ("tab:brown", (0, (5, 2, 1, 2))),
}
_MAX_TRACE_POINTS = 20000


def _decimate(t: np.ndarray, y: np.ndarray, n: int = _MAX_TRACE_POINTS):
    step = max(1, t.size // n)
    return t[::step], y[::step]


def plot_sweep_position(ax: Axes, analysis: JointAnalysis) -> None:
    """Paper Fig. 3: swept joint position over time, used plateaus shaded.

    Several logs are drawn one after the other on a common time axis (each
    shifted to start where the previous ended).
    """
    offset = 0.0
    seen = set()
    for k, trace in enumerate(analysis.traces):
        t0 = float(trace.t[0])
        tt, qq = _decimate(trace.t - t0 + offset, trace.q)
        ax.plot(tt, qq, color="0.2", lw=1.0, label="position" if k == 0 else None)
        for start, end, direction in trace.spans:
            label = None
            key = direction > 0
            if key not in seen:
                label = "plateau +" if direction > 0 else "plateau -"
                seen.add(key)
            ax.axvspan(start - t0 + offset, end - t0 + offset, color=_POS if direction > 0 else _NEG,
                       alpha=0.18, lw=0, label=label)
        if len(analysis.traces) > 1:
            ax.axvline(offset, color="0.6", lw=0.8, ls=":")
            ax.annotate(trace.source, (offset, 1.0), xycoords=("data", "axes fraction"),
                        fontsize=7, va="top", ha="left", color="0.4")
        offset += float(trace.t[-1] - t0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{analysis.joint} position [rad]")
    ax.set_title(f"{analysis.joint}: sweep position ({len(analysis.plateaus)} plateaus)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.grid(True, alpha=0.3)


def plot_friction_curve(
    ax: Axes, analysis: JointAnalysis, xscale: str = "linear", candidates: bool = True
) -> None:
    """Paper Fig. 4/5: measured friction per speed level with spread, and fits.

    Parameters
    ----------
    ax : Axes
        Target axes.
    analysis : JointAnalysis
        A fitted joint.
    xscale : {"linear", "log"}
        ``"linear"``: both directions, the paper's view (friction is odd).
        ``"log"``: positive speeds on a log axis, where the low-speed
        (Stribeck) part is visible.
    candidates : bool
        Also draw the other fitted models, faint.
    """
    v = analysis.speeds
    f = analysis.measured
    s = analysis.spread
    vmax = float(v.max())
    if xscale == "log":
        grid = np.geomspace(float(v.min()) * 0.7, vmax * 1.2, 400)
        ax.errorbar(v, f, yerr=s, fmt="o", color=_POS, ms=5, capsize=3,
                    label="measured (tau+ - tau-)/2 ± spread")
        ax.set_xscale("log")
    else:
        pos = np.linspace(1e-4, vmax * 1.1, 300)
        grid = np.concatenate([-pos[::-1], [0.0], pos])
        ax.errorbar(np.concatenate([-v[::-1], v]), np.concatenate([-f[::-1], f]),
                    yerr=np.concatenate([s[::-1], s]), fmt="o", color=_POS, ms=5, capsize=3,
                    label="measured (tau+ - tau-)/2 ± spread")
        ax.axhline(0.0, color="0.7", lw=0.8)
        ax.axvline(0.0, color="0.7", lw=0.8)
    raw = np.array([lv.raw_friction for lv in analysis.levels])
    moved = np.abs(raw - f) > 1e-12
    if moved.any():
        vr, fr = v[moved], raw[moved]
        if xscale != "log":
            vr, fr = np.concatenate([-vr[::-1], vr]), np.concatenate([-fr[::-1], fr])
        ax.plot(vr, fr, "x", color="0.45", ms=5, label="before position normalization")
    if candidates:
        for name, fit in analysis.fits.items():
            if name == analysis.chosen:
                continue
            color, style = _CANDIDATE_STYLES.get(name, ("0.5", "--"))
            ax.plot(grid, fit.torque(grid), color=color, ls=style, lw=1.2, alpha=0.55,
                    label=f"{name} (RMS {fit.rms:.3g} N m)")
    chosen = analysis.fit
    ax.plot(grid, chosen.torque(grid), color=_FIT, lw=2.0,
            label=f"{analysis.chosen}, chosen (RMS {chosen.rms:.3g} N m)")
    ax.set_xlabel(f"{analysis.joint} velocity [rad/s]" + (" (log scale)" if xscale == "log" else ""))
    ax.set_ylabel("friction torque [N m]")
    formula = get_model(analysis.chosen).formula
    ax.set_title(f"{analysis.joint}: friction identification\n{formula}", fontsize=10)
    ax.legend(fontsize=7, loc="upper left" if xscale == "log" else "lower right")
    ax.grid(True, alpha=0.3, which="both")


def plot_gravity_check(ax: Axes, analysis: JointAnalysis) -> None:
    """Half-sum ``(tau+ + tau-)/2`` per position bin against the model's ``g(q)``."""
    from matplotlib.colors import LogNorm

    levels = analysis.levels
    speeds = np.array([lv.speed for lv in levels])
    q = np.concatenate([lv.q for lv in levels])
    half = np.concatenate([lv.half_sum for lv in levels])
    speed = np.concatenate([np.full(lv.q.size, lv.speed) for lv in levels])
    norm = LogNorm(vmin=speeds.min(), vmax=max(speeds.max(), speeds.min() * 1.01))
    sc = ax.scatter(q, half, c=speed, s=6, cmap="viridis", norm=norm,
                    label="half-sum (tau+ + tau-)/2")
    ax.figure.colorbar(sc, ax=ax, label="speed level [rad/s]")
    g = analysis.gravity
    if g is not None:
        ax.plot(g.q_curve, g.model_curve, color="black", lw=1.5,
                label=f"model g(q) (RMS diff {g.rms:.3g} N m, mean {g.mean_offset:+.3g} N m)")
    else:
        ax.text(0.02, 0.02, "no robot gravity model given", transform=ax.transAxes,
                fontsize=8, color="0.4")
    ax.set_xlabel(f"{analysis.joint} position [rad]")
    ax.set_ylabel("gravity torque [N m]")
    ax.set_title(f"{analysis.joint}: gravity from half-sum vs model")
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)


def joint_figures(analysis: JointAnalysis) -> dict[str, Figure]:
    """The standard figures of one joint.

    Returns
    -------
    dict
        ``"sweep"`` (Fig. 3), ``"friction"`` (Fig. 4/5: linear and log speed
        panels) and ``"gravity"`` figures.
    """
    figs: dict[str, Figure] = {}
    fig, ax = plt.subplots(figsize=(8, 3.5), layout="constrained")
    plot_sweep_position(ax, analysis)
    figs["sweep"] = fig
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8), layout="constrained")
    plot_friction_curve(axes[0], analysis, "linear")
    plot_friction_curve(axes[1], analysis, "log")
    figs["friction"] = fig
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    plot_gravity_check(ax, analysis)
    figs["gravity"] = fig
    return figs


def save_joint_figures(analysis: JointAnalysis, directory: str | os.PathLike, dpi: int = 110) -> list[Path]:
    """Write ``<joint>_sweep.png``, ``<joint>_friction.png``, ``<joint>_gravity.png``.

    Each file is written atomically. Returns the paths written.
    """
    directory = Path(directory)
    paths = []
    figures = joint_figures(analysis)
    try:
        for kind, fig in figures.items():
            path = directory / f"{analysis.joint}_{kind}.png"
            with atomic_path(path) as tmp:
                fig.savefig(tmp, dpi=dpi, format="png")
            paths.append(path)
    finally:  # a failed save must not leave figures open in a long-lived worker
        for fig in figures.values():
            plt.close(fig)
    return paths


def save_figures(analysis, directory: str | os.PathLike, jobs: int = 1) -> list[Path]:
    """:func:`save_joint_figures` for every joint of a :class:`FrictionAnalysis`, in ``jobs`` processes.

    Returns the paths written, joint by joint.
    """
    from arcollide._parallel import parallel_map

    out: list[Path] = []
    for paths in parallel_map(_save_one, [(a, directory) for a in analysis.joints.values()], jobs=jobs,
                              progress="plots"):
        out += paths
    return out


def _save_one(args):
    analysis, directory = args
    return save_joint_figures(analysis, directory)
