"""Small file helpers shared by every writer: atomic writes, file hashes, TOML and JSON reading.

What may go into a file (numbers, NaN, inf, None) is :mod:`arcollide._serialize`'s policy.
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


def read_json(path: str | os.PathLike, error: type[Exception], what: str) -> dict:
    """Parse a JSON file holding one object, every way it can fail one ``error`` line (as :func:`read_toml`).

    Parameters
    ----------
    path : path-like
        The file.
    error : exception type
        The calling layer's error type.
    what : str
        What the file should be, for messages ("tune summary", ...).
    """
    import json

    from arcollide._storage import as_path

    path = as_path(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise error(f"{path}: is a directory, expected a {what} (JSON)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{path}: not a JSON {what} ({exc})") from None
    if not isinstance(doc, dict):
        raise error(f"{path}: not a JSON {what} (expected an object)")
    return doc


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


def file_record(path: str | os.PathLike) -> dict[str, str]:
    """``{"path", "sha256"}`` of an input file, as every provenance table lists its inputs."""
    return {"path": str(path), "sha256": sha256_file(path)}


def provenance(created_by: str, **fields) -> dict:
    """The provenance table of a file arcollide writes: toolkit version, the command, then ``fields``.

    No wall-clock time: the same inputs give the same file, byte for byte.

    Parameters
    ----------
    created_by : str
        The command, ``"arcollide tune"`` and so on.
    **fields
        Inputs (lists of :func:`file_record`), settings, notes.
    """
    from arcollide import __version__

    return {"toolkit_version": __version__, "created_by": created_by, **fields}


def check_format(doc: dict, expected: str, version: int, error: type[Exception], where: str) -> None:
    """Refuse a file of another format, or one written by a newer arcollide.

    Parameters
    ----------
    doc : dict
        The parsed file; ``format`` and ``format_version`` may be missing (a
        file written by hand).
    expected : str
        The format name (``arcollide-detector``, ...).
    version : int
        The newest ``format_version`` this arcollide reads: a newer file may
        mean something this version would misread.
    error : exception type
        The caller's error type.
    where : str
        The file, for the message.
    """
    fmt = doc.get("format", expected)
    if fmt != expected:
        raise error(f"{where}: format is {fmt!r}, expected {expected!r}")
    found = doc.get("format_version", version)
    if isinstance(found, bool) or not isinstance(found, int) or found < 1:
        raise error(f"{where}: format_version must be a whole number >= 1, got {found!r}")
    if found > version:
        raise error(f"{where}: format_version {found} is newer than this arcollide reads ({version}); "
                    "upgrade arcollide to use this file")
