"""Reports: PDF and PNG pages of residuals, gating, friction and metrics.

Public API
----------
build_report(inputs, out_dir, formats, jobs)   analyse logs, draw, write atomically
ReportInputs, ReportResult                     what goes in, what came out
analyse_log(path, model, friction, config)     what the pages draw of one log (LogData)
minmax_decimate(t, y, n_buckets)               per-bucket min and max: no peak lost
mask_spans(t, mask, min_gap_s)                 shading spans of a boolean mask

Figures live in :mod:`arcollide.report.figures` (log pages, zooms, paper
Fig. 1, 2, 8, 9), :mod:`arcollide.report.friction_pages` (Fig. 3-5) and
:mod:`arcollide.report.fitmodel_page`; they import matplotlib (Agg).
"""

from arcollide.report.build import (
    ReportInputs,
    ReportResult,
    build_report,
    parse_formats,
)
from arcollide.report.decimate import mask_spans, minmax_decimate
from arcollide.report.logdata import LogData, Window, analyse_log

__all__ = [
    "LogData", "ReportInputs", "ReportResult", "Window", "analyse_log", "build_report", "mask_spans",
    "minmax_decimate", "parse_formats",
]
