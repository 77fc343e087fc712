"""Writing simulated logs: the log, its labels sidecar and its truth file.

For a log ``DIR/<stem>.<fmt>`` (fmt ``mcap``, ``csv`` or ``parquet``):

* ``DIR/<stem>.labels.csv``: one row per collision (``start,end,kind,link,
  peak_force,peak_tau_ext,site,phase``; seconds on the log's clock, link
  0-based, N, N m); header only for a collision-free log; no sidecar for sweeps
  (they are unlabeled identification data);
* ``DIR/<stem>.truth.toml``: everything the simulator knows and a user's
  tools must estimate (see data/README.md for the fields).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import tomli_w

from arcollide._fileio import atomic_path
from arcollide._serialize import toml_ready
from arcollide.errors import SimError
from arcollide.sim.datasets import FORMATS, SimulatedLog


def write_truth(truth: dict, path: str | Path) -> Path:
    """Write a truth dict as TOML (atomic)."""
    path = Path(path)
    text = "# Ground truth of a simulated log (arcollide simulate); units in data/README.md.\n"
    text += tomli_w.dumps(toml_ready(truth, digits=12))  # 12 digits: readable, and far below any tolerance
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def read_truth(path: str | Path) -> dict:
    """Read a truth file written by :func:`write_truth`."""
    from arcollide._fileio import read_toml

    return read_toml(path, SimError, "truth file")


def write_label_rows(rows: list[dict], log_path: str | Path) -> Path:
    """Write the labels sidecar ``<stem>.labels.csv`` of ``log_path`` (atomic).

    Columns ``start,end,kind,link,peak_force,peak_tau_ext,site,phase``: s, s,
    impact or push, 0-based link index, N, N m (largest over joints), where on
    the arm, motion phase at onset (:data:`arcollide.logs.phases.PHASES`).
    """
    import pandas as pd

    from arcollide.logs.labels import Labels, write_labels

    extras = pd.DataFrame({
        "kind": pd.array([r["kind"] for r in rows], dtype="string"),
        "link": pd.array([int(r["link"]) for r in rows], dtype="Int64"),
        "peak_force": np.array([float(r["peak_force"]) for r in rows], dtype=float),
        "peak_tau_ext": np.array([float(r["peak_tau_ext"]) for r in rows], dtype=float),
        "site": pd.array([r["site"] for r in rows], dtype="string"),
        "phase": pd.array([r["phase"] for r in rows], dtype="string"),
    })
    labels = Labels(
        start=np.array([r["start"] for r in rows], dtype=float),
        end=np.array([r["end"] for r in rows], dtype=float),
        extras=extras,
    )
    return write_labels(log_path, labels)


def write_simulated(sim: SimulatedLog, directory: str | Path, stem: str, fmt: str = "mcap",
                    labeled: bool = True) -> Path:
    """Write one simulated log with its sidecars; returns the log path.

    Parameters
    ----------
    sim : SimulatedLog
    directory : path
        Output directory (created).
    stem : str
        File name without suffix.
    fmt : str
        ``mcap``, ``csv`` or ``parquet``.
    labeled : bool
        Write the labels sidecar (collision and collision-free logs).
    """
    from arcollide.logs.readwrite import write_log

    if fmt not in FORMATS:
        raise SimError(f"unknown output format '{fmt}' (choose {', '.join(FORMATS)})")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{stem}.{fmt}"
    write_log(sim.log, path)
    if labeled:
        write_label_rows(sim.labels, path)
    write_truth(sim.truth, directory / f"{stem}.truth.toml")
    return path
