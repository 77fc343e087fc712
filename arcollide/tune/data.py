"""Training logs for tuning: model terms, label windows and what is known of each collision.

A :class:`TuneLog` holds a log's :class:`~arcollide.detect.pipeline.LogTerms`
(model terms computed once), its label windows and, per label, the peak
external joint torque (N m) and the motion phase at onset when the labels
sidecar (columns ``peak_tau_ext`` / ``phase``) or a simulator truth file
``<stem>.truth.toml`` beside the log records them.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from arcollide._storage import as_path
from arcollide.detect.metrics import LabelTable, label_table
from arcollide.detect.pipeline import LogTerms, prepare_log
from arcollide.errors import DetectError, TuneError

TORQUE_BINS = (10.0, 20.0, 50.0)
"""Edges of the peak external torque bins, N m: <10, 10-20, 20-50, >50."""
TORQUE_BIN_NAMES = ("<10", "10-20", "20-50", ">50")


def torque_bin(peak: float | None) -> str | None:
    """Bin name of a peak external joint torque in N m (None when unknown)."""
    if peak is None or not np.isfinite(peak):
        return None
    return TORQUE_BIN_NAMES[int(np.searchsorted(TORQUE_BINS, peak, side="right"))]


@dataclass
class TuneLog:
    """One labeled log, ready for tuning.

    Attributes
    ----------
    terms : LogTerms
    labels : LabelTable
    peak_tau_ext : ndarray, shape (L,)
        Peak external joint torque per label, N m (NaN when unknown).
    phase : list of str or None
        Motion phase at onset per label.
    kind : list of str or None
        ``impact`` / ``push`` per label when known.
    """

    terms: LogTerms
    labels: LabelTable
    peak_tau_ext: np.ndarray
    phase: list
    kind: list
    path: Path | None = None
    cache: dict = field(default_factory=dict, repr=False)

    @property
    def name(self) -> str:
        return self.path.name if self.path is not None else self.terms.where

    @property
    def duration_s(self) -> float:
        return float(self.terms.t[-1] - self.terms.t[0])


def _truth_rows(log_path: Path | None) -> list[dict] | None:
    if log_path is None:
        return None
    truth = log_path.with_name(log_path.stem + ".truth.toml")
    if not truth.is_file():
        return None
    try:
        with truth.open("rb") as fh:
            doc = tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError):
        return None  # the truth file is optional extra information
    rows = doc.get("collisions", [])
    return rows if isinstance(rows, list) else None


def collision_info(table: LabelTable, log_path: Path | None) -> tuple[np.ndarray, list, list]:
    """Peak external torque (N m), phase and kind per label.

    Label columns win (``peak_tau_ext``, ``phase``, ``kind``); missing ones
    come from the truth file beside the log, matched by start time.
    """
    n = len(table)
    peak = np.full(n, np.nan)
    phase: list = [None] * n
    kind: list = [None] * n
    for i, extra in enumerate(table.extra):
        v = extra.get("peak_tau_ext")
        if v is not None:
            try:
                peak[i] = float(v)
            except (TypeError, ValueError):
                pass
        phase[i] = extra.get("phase")
        kind[i] = extra.get("kind")
    rows = _truth_rows(log_path)
    if rows:
        starts = np.array([float(r.get("start", np.nan)) for r in rows])
        for i in range(n):
            j = int(np.nanargmin(np.abs(starts - table.start[i]))) if np.isfinite(starts).any() else -1
            if j < 0 or abs(starts[j] - table.start[i]) > 1e-3:
                continue
            r = rows[j]
            if not np.isfinite(peak[i]) and "peak_tau_ext_max" in r:
                peak[i] = float(r["peak_tau_ext_max"])
            if phase[i] is None and "phase" in r:
                phase[i] = str(r["phase"])
            if kind[i] is None and "kind" in r:
                kind[i] = str(r["kind"])
    return peak, phase, kind


def check_labels(table: LabelTable, t: np.ndarray, where: str) -> None:
    """TuneError for a label window longer than its log or outside it."""
    duration = float(t[-1] - t[0])
    for i, (s, e) in enumerate(zip(table.start, table.end)):
        if e - s > duration:
            raise TuneError(f"{table.source}: label {i + 1} ({s:.6g} s to {e:.6g} s) is {e - s:.6g} s long, "
                            f"longer than its log {where} ({duration:.6g} s)")
    try:
        table.check_within(float(t[0]), float(t[-1]), where)
    except DetectError as exc:  # the tune layer's error, same one line
        raise TuneError(str(exc)) from None


def make_tune_log(log, labels, model, friction, path: Path | None = None, drive_log=None) -> TuneLog:
    """A :class:`TuneLog` from an in-memory JointLog and its labels (Labels or LabelTable).

    ``drive_log``: the log as recorded when ``log`` carries virtual collisions
    (drive saturation is judged on its torque, :func:`arcollide.detect.pipeline.prepare_log`).
    """
    where = str(path) if path is not None else (str(log.source) if log.source is not None else "<in-memory log>")
    table = label_table(labels, source=f"labels of {where}")
    check_labels(table, log.t, where)
    terms = prepare_log(log, model, friction, drive_log=drive_log)
    peak, phase, kind = collision_info(table, path if path is not None else log.source)
    return TuneLog(terms, table, peak, phase, kind, as_path(path) if path is not None else log.source)


def read_tune_log(path: Path, model, friction, reading=None) -> TuneLog | None:
    """Read one log file and its sidecar; None when it has no labels sidecar.

    The log is put on ``reading`` (a :class:`~arcollide.logs.Reading`: time
    base and velocity) as it is read, before its labels are checked, so that
    everything after steps on the times the tuned detector will run on.
    """
    from arcollide.logs import read_labels, read_log

    labels = read_labels(path)
    if labels is None:
        return None
    return make_tune_log(read_log(path, robot=model, reading=reading), labels, model, friction,
                         as_path(path))


def label_window_mask(t: np.ndarray, labels: LabelTable, tolerance: float) -> np.ndarray:
    """(N,) bool: the samples inside a label window ``[start, end + tolerance]``, where an event is
    never a false alarm (``evaluate``'s matching rule)."""
    mask = np.zeros(t.size, dtype=bool)
    for a, b in zip(np.searchsorted(t, labels.start, side="left"),
                    np.searchsorted(t, labels.end + tolerance, side="right")):
        mask[a:b] = True
    return mask
