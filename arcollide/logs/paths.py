"""Turn what a user types (files, directories, globs) into a list of log files."""

from __future__ import annotations

import glob
from collections.abc import Iterable
from pathlib import Path

from arcollide._storage import as_path, glob_urls, is_url
from arcollide.errors import LogError

LOG_SUFFIXES = (".mcap", ".csv", ".parquet")
LABELS_SUFFIX = ".labels.csv"


def is_labels_file(path: Path) -> bool:
    """Whether ``path`` is a labels sidecar (``*.labels.csv``), never a log."""
    return path.name.lower().endswith(LABELS_SUFFIX)


def is_rosbag2_dir(path: Path) -> bool:
    """A rosbag2 bag directory: a ``metadata.yaml`` beside one or more ``.mcap`` files."""
    return path.is_dir() and (path / "metadata.yaml").is_file() and any(path.glob("*.mcap"))


def _bag_files(path: Path) -> list[Path]:
    return sorted(p for p in path.glob("*.mcap") if p.is_file() and not p.name.startswith("."))


def _is_log(path: Path, suffixes: tuple[str, ...]) -> bool:
    return (path.is_file() and path.suffix.lower() in suffixes and not is_labels_file(path)
            and not path.name.startswith("."))


def _from_dir(path: Path, suffixes: tuple[str, ...]) -> list[Path]:
    if is_rosbag2_dir(path):
        return _bag_files(path)
    found = [p for p in path.iterdir() if _is_log(p, suffixes)]
    for sub in path.iterdir():
        if is_rosbag2_dir(sub):
            found += _bag_files(sub)
    return found


def expand_log_paths(patterns: Iterable[str | Path],
                     suffixes: tuple[str, ...] = LOG_SUFFIXES) -> list[Path]:
    """Log files named by files, directories and glob patterns.

    * a file is taken as is if its suffix is one of ``suffixes``;
    * a directory contributes its log files (one level, not recursive) and the
      ``.mcap`` files of rosbag2 bag directories directly inside it; a rosbag2
      directory itself (``metadata.yaml`` + ``.mcap``) stands for its ``.mcap``;
    * a pattern with ``*``, ``?`` or ``[`` is expanded (``**`` recurses) and
      each match treated as above;
    * a URL (``s3://bucket/logs/``, ``gs://b/day1/*.mcap``, ``file://``,
      ``memory://``) is treated the same way through fsspec.

    Labels sidecars (``*.labels.csv``) and hidden files are never logs.

    Parameters
    ----------
    patterns : iterable of str or Path
    suffixes : tuple of str
        Accepted log file suffixes (lower case, with the dot).

    Returns
    -------
    list of Path
        Sorted, without duplicates.

    Raises
    ------
    LogError
        ``No such file: X`` for a missing path; a pattern or directory that
        yields no log; a file with another suffix; nothing given at all.
    """
    suffixes = tuple(s.lower() for s in suffixes)
    wanted = " ".join(suffixes)
    out: dict[Path, Path] = {}
    given = False
    for pattern in patterns:
        given = True
        text = str(pattern)
        if any(ch in text for ch in "*?[") and not as_path(text).exists():
            matches = (glob_urls(text) if is_url(text)
                       else [Path(m) for m in sorted(glob.glob(text, recursive=True))])
            found: list[Path] = []
            for m in matches:
                if m.is_dir():
                    found += _from_dir(m, suffixes)
                elif _is_log(m, suffixes):
                    found.append(m)
            if not found:
                raise LogError(f"No log file ({wanted}) matches {text}")
        else:
            path = as_path(text)
            if not path.exists():
                raise LogError(f"No such file: {path}")
            if path.is_dir():
                found = _from_dir(path, suffixes)
                if not found:
                    raise LogError(f"No log files ({wanted}) in directory {path}")
            elif is_labels_file(path):
                raise LogError(f"{path}: is a labels sidecar, not a log")
            elif path.suffix.lower() not in suffixes:
                raise LogError(f"{path}: not a log file (expected {wanted})")
            else:
                found = [path]
        for p in found:
            out.setdefault(p.resolve(), p)
    if not given:
        raise LogError("No log files given")
    return sorted(out.values(), key=lambda p: str(p))
