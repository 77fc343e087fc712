"""Friction pages: the paper's Fig. 3-5 and all joints' friction, from a sweep analysis.

The panels are :mod:`arcollide.report.friction_plots` functions; this module only
chooses the joints the paper shows (Fig. 3: joint 2 position, Fig. 4: joint 2
friction, Fig. 5: joint 5 friction) and lays the panels out as report pages.
"""

from __future__ import annotations

from matplotlib.figure import Figure

from arcollide.report.friction_plots import (
    plot_friction_curve,
    plot_gravity_check,
    plot_sweep_position,
)
from arcollide.report import style


def _joint_by_number(names, number: int) -> str | None:
    for name in names:
        digits = "".join(ch for ch in name if ch.isdigit())
        if digits and int(digits) == number:
            return name
    names = list(names)
    return names[number - 1] if len(names) >= number else None


def fig03(analysis, joint_number: int = 2) -> tuple[str, Figure] | None:
    """Fig. 3: the swept joint's position over time, plateaus shaded (paper: joint 2)."""
    joint = _joint_by_number(analysis.joints, joint_number)
    if joint is None:
        return None
    fig = style.new_figure(style.PAGE_WIDE)
    ax = fig.subplots()
    plot_sweep_position(ax, analysis.joints[joint])
    fig.suptitle(f"Fig. 3: {joint} position during its friction sweep", fontsize=12)
    return f"fig03_sweep_{joint}", fig


def fig_friction(analysis, figure_number: int, joint_number: int) -> tuple[str, Figure] | None:
    """Fig. 4 (joint 2) / Fig. 5 (joint 5): friction against velocity, linear and log speed axis."""
    joint = _joint_by_number(analysis.joints, joint_number)
    if joint is None:
        return None
    fig = style.new_figure(style.PAGE_WIDE)
    left, right = fig.subplots(1, 2)
    plot_friction_curve(left, analysis.joints[joint], "linear")
    plot_friction_curve(right, analysis.joints[joint], "log")
    fig.suptitle(f"Fig. {figure_number}: {joint} friction identification", fontsize=12)
    return f"fig{figure_number:02d}_friction_{joint}", fig


def _joint_grid(analysis, draw, title: str) -> Figure:
    """One axis per swept joint, three to a row, drawn by ``draw(ax, joint_analysis)``."""
    joints = list(analysis.joints)
    cols = 3
    rows = max(1, (len(joints) + cols - 1) // cols)
    fig = style.new_figure(style.PAGE_LANDSCAPE)
    axes = fig.subplots(rows, cols, squeeze=False)
    for k, joint in enumerate(joints):
        draw(axes[k // cols, k % cols], analysis.joints[joint])
    for k in range(len(joints), rows * cols):
        axes[k // cols, k % cols].axis("off")
    fig.suptitle(title, fontsize=12)
    return fig


def friction_overview(analysis) -> tuple[str, Figure]:
    """Every identified joint's friction curve (linear speed axis) on one page."""
    fig = _joint_grid(analysis, lambda ax, a: plot_friction_curve(ax, a, "linear", candidates=False),
                      "Friction of every swept joint: measured symmetric difference and the chosen model")
    return "friction_all_joints", fig


def gravity_overview(analysis) -> tuple[str, Figure]:
    """Half-sum gravity check of every swept joint on one page."""
    fig = _joint_grid(analysis, plot_gravity_check,
                      "Gravity check: half-sum (tau+ + tau-)/2 of the sweeps against the model's g(q)")
    return "friction_gravity_check", fig


def friction_pages(analysis) -> list[tuple[str, Figure]]:
    """Fig. 3, 4, 5, then all joints' friction and the gravity check."""
    pages = [fig03(analysis), fig_friction(analysis, 4, 2), fig_friction(analysis, 5, 5)]
    out = [p for p in pages if p is not None]
    out.append(friction_overview(analysis))
    out.append(gravity_overview(analysis))
    return out
