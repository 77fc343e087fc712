"""Small file helpers shared by every writer: atomic writes and file hashes.

Paths may be fsspec URLs (see :mod:`arcollide._storage`): a URL output is
written to a local temporary file and uploaded in one piece when complete.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it into place on success.

    A writer that fails half way leaves no partial file behind: the temporary
    file is removed and ``path`` keeps whatever it held before. For a URL
    the temporary file is local and uploaded when the writer is done, so
    the object appears only complete.
    """
    from arcollide._storage import is_url, upload

    if is_url(path):
        remote = str(path)
        name = Path(remote.rsplit("/", 1)[-1])
        with tempfile.TemporaryDirectory(prefix=".arcollide-upload-") as scratch:
            tmp_path = Path(scratch) / f".{name.stem}.part{name.suffix}"
            yield tmp_path
            upload(tmp_path, remote)
        return
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # Keep the real suffix last, so writers that check it accept the temporary file.
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".part{path.suffix}", dir=path.parent)
    except OSError as exc:  # name the file the user asked for, not the temporary one
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp makes the file private (0600); give it the mode a plain open() would.
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_path, 0o666 & ~umask)
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes."""
    from arcollide._storage import as_path

    digest = hashlib.sha256()
    with as_path(path).open("rb") as fh:
        while block := fh.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def read_toml(path: str | os.PathLike, error: type[Exception], what: str) -> dict:
    """Parse a TOML file, turning every way it can fail into one ``error`` line.

    Parameters
    ----------
    path : path-like
        The file.
    error : exception type
        The calling layer's error type (an ArcollideError subclass).
    what : str
        What the file should be, for messages ("friction file", ...).
    """
    import tomllib

    from arcollide._storage import as_path

    path = as_path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, expected a {what} (TOML)") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"Could not read {what} {path}: not a valid TOML file ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read {what} ({exc})") from None


def check_output(path: str | os.PathLike, error: type[Exception], option: str, directory: bool = False,
                 inputs=()) -> Path:
    """Fail early, before any work, when an output path cannot be written.

    Parameters
    ----------
    path : path-like
        The output file (or directory with ``directory=True``).
    error : exception type
        The caller's error type.
    option : str
        The option that named the path (``--out``), for the message.
    inputs : iterable of path-like
        Input files the output must not overwrite.

    Returns
    -------
    Path
        (the URL itself for a URL: only the local checks are made here)
    """
    from arcollide._storage import is_url

    if is_url(path):
        for item in inputs:
            if str(item) == str(path):
                raise error(f"{option} {path}: is also an input; writing it would overwrite that input")
        return path
    path = Path(path)
    if directory and path.exists() and not path.is_dir():
        raise error(f"{option} {path}: exists and is not a directory")
    if not directory and path.is_dir():
        raise error(f"{option} {path}: is a directory, expected a file name")
    resolved = path.resolve()
    for item in inputs:
        if Path(item).resolve() == resolved:
            raise error(f"{option} {path}: is also an input; writing it would overwrite that input")
    ancestor = path if directory else path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise error(f"{option} {path}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise error(f"{option} {path}: cannot write in {ancestor}")
    return path


def write_toml(path: str | os.PathLike, doc: dict) -> Path:
    """Write a TOML document atomically (no partial file on failure); returns ``path``."""
    import tomli_w

    from arcollide._storage import as_path

    path = as_path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            tomli_w.dump(doc, fh)
    return path


def toml_ready(value, drop_infinite: bool = False):
    """A TOML-writable copy of nested data: numpy scalars and arrays to Python, paths
    to strings, NaN entries dropped (TOML has no null), and +/-inf too when
    ``drop_infinite`` (TOML can hold inf, but not every reader wants it)."""
    import numpy as np

    if isinstance(value, dict) or hasattr(value, "items"):
        out = {}
        for k, v in value.items():
            c = toml_ready(v, drop_infinite)
            if c is not None:
                out[str(k)] = c
        return out
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return [c for c in (toml_ready(v, drop_infinite) for v in value) if c is not None]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        if np.isnan(f) or (drop_infinite and not np.isfinite(f)):
            return None
        return f
    if isinstance(value, Path):
        return str(value)
    return value
