"""Collision labels: the ``<log stem>.labels.csv`` sidecar (docs/formats.md, Labels sidecar).

Header ``start,end`` then optional ``kind``, ``link``, ``peak_force``,
``note``; any further columns are kept as they are. ``start`` and ``end`` are
seconds on the log's own clock. No sidecar: the log is unlabeled (``None``).
A sidecar with only the header: labeled and collision-free (zero windows).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from arcollide._fileio import atomic_path
from arcollide._storage import as_path, source_of
from arcollide.errors import LogError
from arcollide.logs.paths import LABELS_SUFFIX, is_labels_file

KNOWN_COLUMNS = ("kind", "link", "peak_force", "note")
_DTYPES = {"kind": "string", "note": "string", "link": "Int64", "peak_force": "float64"}

# pandas is imported where a table is built, not with the logs package: it takes
# a quarter of a second, which every command paid before reading any label.
if TYPE_CHECKING:
    import pandas as pd


def _empty_extras() -> pd.DataFrame:
    import pandas as pd

    return pd.DataFrame(index=pd.RangeIndex(0))


@dataclass(frozen=True, eq=False)
class Labels:
    """Collision windows of one log.

    Attributes
    ----------
    start, end : ndarray, shape (K,)
        Window bounds in s on the log's clock, ``end >= start``.
    extras : pandas.DataFrame
        K rows: every other column of the sidecar (``kind``, ``link``
        (0-based link index, nullable int), ``peak_force`` [N], ``note``, and
        any unknown ones), in file order.
    source : Path, optional
        The sidecar file, named in errors.
    """

    start: np.ndarray
    end: np.ndarray
    extras: pd.DataFrame = field(default_factory=_empty_extras)
    source: Path | None = None

    def __post_init__(self) -> None:
        import pandas as pd

        start = np.asarray(self.start, dtype=np.float64).reshape(-1)
        end = np.asarray(self.end, dtype=np.float64).reshape(-1)
        where = str(self.source) if self.source is not None else "<labels>"
        if start.shape != end.shape:
            raise LogError(f"{where}: {start.size} starts but {end.size} ends")
        extras = self.extras if self.extras is not None else _empty_extras()
        if len(extras) != start.size:
            if len(extras.columns) == 0:
                extras = pd.DataFrame(index=pd.RangeIndex(start.size))
            else:
                raise LogError(f"{where}: {len(extras)} rows of extra columns for {start.size} windows")
        for i in range(start.size):
            if not (np.isfinite(start[i]) and np.isfinite(end[i])):
                raise LogError(f"{where}: window {i + 1} has a non-numeric start or end")
            if end[i] < start[i]:
                raise LogError(f"{where}: window {i + 1} ends before it starts "
                               f"(start {start[i]} s, end {end[i]} s)")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)
        object.__setattr__(self, "extras", extras.reset_index(drop=True))
        if self.source is not None:
            object.__setattr__(self, "source", as_path(self.source))

    def __len__(self) -> int:
        return int(self.start.size)

    @property
    def collision_free(self) -> bool:
        """True when the log is labeled and has no collision windows."""
        return len(self) == 0

    def column(self, name: str) -> list | None:
        """Values of an extra column (``None`` where empty), or ``None`` if absent."""
        if name not in self.extras.columns:
            return None
        import pandas as pd

        return [None if pd.isna(v) else v for v in self.extras[name].tolist()]

    def to_frame(self) -> pd.DataFrame:
        """``start``, ``end`` and the extra columns as one DataFrame."""
        import pandas as pd

        frame = pd.DataFrame({"start": self.start, "end": self.end})
        for col in self.extras.columns:
            frame[col] = self.extras[col].to_numpy()
        return frame


def _seconds(text) -> float:
    import pandas as pd

    try:
        return float(str(text).strip()) if text is not None and not pd.isna(text) else np.nan
    except ValueError:
        return np.nan


def labels_path_for(log_path: str | Path) -> Path:
    """The sidecar path of a log: ``<dir>/<stem>.labels.csv``."""
    log_path = as_path(log_path)
    if is_labels_file(log_path):
        return log_path
    return log_path.with_name(log_path.stem + LABELS_SUFFIX)


def _candidates(log_path: Path) -> list[Path]:
    out = [labels_path_for(log_path)]
    parent = log_path.parent
    if (parent / "metadata.yaml").is_file():
        # A bag directory: the sidecar may sit beside the directory.
        out.append(parent.with_name(parent.name + LABELS_SUFFIX))
    return out


def read_labels(log_path: str | Path) -> Labels | None:
    """Labels of a log from its sidecar, or ``None`` when it has none.

    Parameters
    ----------
    log_path : str or Path
        The log (``run1.mcap`` -> ``run1.labels.csv`` beside it; for a bag
        inside a rosbag2 directory also ``<dir>.labels.csv`` beside the
        directory), or the sidecar itself.

    Raises
    ------
    LogError
        Unreadable sidecar, no ``start``/``end`` columns, non-numeric bounds,
        or a window that ends before it starts.
    """
    log_path = as_path(log_path)
    path = next((p for p in _candidates(log_path) if p.is_file()), None)
    if path is None:
        return None
    import pandas as pd

    try:
        with source_of(path) as src:
            head = pd.read_csv(src, nrows=0)
        dtypes = {c: _DTYPES[c] for c in head.columns if c in _DTYPES}
        # Bounds are parsed by Python's float(), which rounds correctly, so a
        # written-and-read sidecar gives back the same float64 on any pandas.
        dtypes.update({c: "string" for c in head.columns if str(c).strip() in ("start", "end")})
        # the sidecar's floats must read back exactly: pandas 2's default CSV float parser is not
        # correctly rounding (2.1 moves a peak force by an ulp) and needs "round_trip"; pandas 3
        # rounds correctly by default and deprecates the argument
        exact = {"float_precision": "round_trip"} if int(pd.__version__.split(".")[0]) < 3 else {}
        with source_of(path) as src:
            frame = pd.read_csv(src, dtype=dtypes, skipinitialspace=True, **exact)
    except pd.errors.EmptyDataError:
        raise LogError(f"{path}: empty labels file (needs at least the header start,end)") from None
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise LogError(f"{path}: cannot read labels ({msg})") from None
    frame.columns = [str(c).strip() for c in frame.columns]
    missing = [c for c in ("start", "end") if c not in frame.columns]
    if missing:
        raise LogError(f"{path}: labels need columns start,end; missing {missing} "
                       f"(found {list(frame.columns)})")
    bounds = {}
    for col in ("start", "end"):
        values = np.array([_seconds(v) for v in frame[col].tolist()], dtype=np.float64)
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            raise LogError(f"{path}: row {i + 2}: {col} is {frame[col].iloc[i]!r}, not a number of seconds")
        bounds[col] = values
    extras = frame[[c for c in frame.columns if c not in ("start", "end")]]
    return Labels(bounds["start"], bounds["end"], extras, source=path)


def write_labels(path_or_log_path: str | Path, labels: Labels) -> Path:
    """Write labels as a sidecar (atomically).

    Parameters
    ----------
    path_or_log_path : str or Path
        The sidecar (``*.labels.csv``) or the log it belongs to.
    labels : Labels

    Returns
    -------
    Path
        The sidecar written. Bounds are written with the shortest text that
        reads back to the same float64, so a round trip is exact.
    """
    path = labels_path_for(path_or_log_path)
    frame = labels.to_frame()
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False)
    return path


def validate_labels(labels: Labels, log, tolerance: float = 1e-9) -> None:
    """Check that every window lies within the log's time span.

    Parameters
    ----------
    labels : Labels
    log : JointLog
    tolerance : float
        Slack in s allowed at either end of the log.

    Raises
    ------
    LogError
        Naming the sidecar, the window and the log's span.
    """
    where = str(labels.source) if labels.source is not None else "<labels>"
    t0, t1 = float(log.t[0]), float(log.t[-1])
    for i, (a, b) in enumerate(zip(labels.start, labels.end)):
        if b < a:
            raise LogError(f"{where}: window {i + 1} ends before it starts ({a} s > {b} s)")
        if a < t0 - tolerance or b > t1 + tolerance:
            raise LogError(
                f"{where}: window {i + 1} [{a:.6f}, {b:.6f}] s lies outside the log "
                f"{log.name} [{t0:.6f}, {t1:.6f}] s"
            )
