"""One look for every report figure: colours per joint and per signal, sizes, units.

Colours are fixed per joint index (tab10 order) and per signal kind, so the
same joint or the same kind of mark has the same colour on every page.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402

JOINT_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
                "tab:pink", "tab:gray", "tab:olive", "tab:cyan")

LABEL_COLOR = "gold"          # labelled collision windows
MISSED_COLOR = "darkorange"   # labelled collision windows the detector missed
GATE_COLOR = "0.55"           # gate (suppression) windows
SATURATION_COLOR = "tab:purple"  # drive at its torque limit: every criterion suppressed
THRESHOLD_COLOR = "crimson"   # threshold lines
HIT_COLOR = "forestgreen"     # detections that match a label
FALSE_ALARM_COLOR = "red"     # detections that match no label
NOMINAL_COLOR = "0.45"        # nominal model (fit-model page)
IDENTIFIED_COLOR = "tab:blue" # identified model (fit-model page)

PAGE_LANDSCAPE = (16.5, 10.5)   # inches: large enough for 6 x 3 axes with readable ticks
PAGE_WIDE = (14.0, 6.5)
DPI_PNG = 100

SIGNAL_LABELS = {
    "residual": ("residual r", "N m"),
    "rate": ("rate r'", "N m/s"),
    "torque": ("torque error", "N m"),
    "velocity_error": ("velocity error e", "rad/s"),
}

RC = {
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 0.9,
    "figure.dpi": DPI_PNG,
    "path.simplify": True,
    "agg.path.chunksize": 20000,
}


def joint_color(index: int) -> str:
    """Colour of joint ``index`` (0-based), the same on every page."""
    return JOINT_COLORS[index % len(JOINT_COLORS)]


def signal_axis_label(signal: str) -> str:
    """``"rate r' [N m/s]"`` style label of a signal kind."""
    name, unit = SIGNAL_LABELS[signal]
    return f"{name} [{unit}]"


def new_figure(size=PAGE_LANDSCAPE, layout: str | None = "constrained", **kwargs):
    """A figure in the report style.

    ``layout="constrained"`` suits pages with a few axes; grid pages (a row
    per joint) pass ``None`` and call :func:`grid_margins`, because the
    constrained solver measures every tick label of every axis and takes
    seconds on an 18-axis page.
    """
    with plt.rc_context(RC):
        return plt.figure(figsize=size, layout=layout, **kwargs)


def grid_margins(fig, top: float = 0.93, bottom: float = 0.075, left: float = 0.065, right: float = 0.99,
                 wspace: float = 0.16, hspace: float = 0.14) -> None:
    """Fixed margins of a grid page (room for the title, the bottom legend and joint labels)."""
    fig.subplots_adjust(top=top, bottom=bottom, left=left, right=right, wspace=wspace, hspace=hspace)


def shade_spans(ax: Axes, spans, color: str, alpha: float, label: str | None = None, zorder: float = 0.5,
                min_width: float = 0.0) -> None:
    """Shade time spans (s) over the full height of ``ax`` with one collection (fast for thousands).

    ``min_width`` (s) keeps short spans visible on a long axis (about one
    pixel column).
    """
    if not spans:
        return
    ranges = [(a, max(b - a, min_width)) for a, b in spans]
    ax.broken_barh(ranges, (0, 1), transform=ax.get_xaxis_transform(), facecolors=color, alpha=alpha,
                   linewidth=0, zorder=zorder, label=label)
