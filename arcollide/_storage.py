"""Files behind fsspec URLs (``s3://``, ``gs://``, ``file://``, ``memory://``, ...) beside local paths.

Readers and writers take a path and call the few :class:`pathlib.Path`
methods they need (``open``, ``is_file``, ``stat``, ``name``, ``with_name``,
...). :func:`as_path` turns what a user typed into a :class:`pathlib.Path`
for a local path and into a :class:`RemotePath` for a URL, which answers the
same methods through fsspec, so a reader streams a remote log through a
seekable file object (the MCAP reader reads the summary, then chunk by
chunk) instead of copying it whole.

fsspec comes with the ``arcollide[cluster]`` extra (drivers such as s3fs or
gcsfs as the storage needs); it is imported only when a URL is used.
"""

from __future__ import annotations

import os
import re
from pathlib import Path, PurePosixPath
from types import SimpleNamespace

from arcollide.errors import ArcollideError

_URL = re.compile(r"^[A-Za-z][A-Za-z0-9+.\-]*://")


def is_url(path) -> bool:
    """Whether ``path`` is a URL with a protocol (``s3://b/k``), not a local path.

    A :class:`pathlib.Path` never is one (``Path`` folds ``//``).
    """
    if isinstance(path, RemotePath):
        return True
    return isinstance(path, str) and _URL.match(path) is not None


def as_path(path) -> "Path | RemotePath":
    """A :class:`RemotePath` for a URL, a :class:`pathlib.Path` for anything else."""
    if isinstance(path, RemotePath):
        return path
    if is_url(path):
        return RemotePath(path)
    return Path(path)


def _fsspec():
    try:
        import fsspec
    except ImportError:
        raise ArcollideError("URLs need fsspec: pip install 'arcollide[cluster]'") from None
    return fsspec


class RemotePath:
    """A file or directory behind an fsspec URL, with the parts of the pathlib API arcollide uses.

    Only the URL is kept (and pickled): the filesystem object is made on
    first use in each process, so a path sent to a worker opens the file
    there.

    Parameters
    ----------
    url : str
        ``protocol://rest``; the protocol names the fsspec filesystem.
    """

    def __init__(self, url: str) -> None:
        self.url = str(url).rstrip("/") if not str(url).endswith("://") else str(url)
        self.protocol, _, self._rest = self.url.partition("://")
        self._fs_cache = None

    # -- identity -------------------------------------------------------------
    def __str__(self) -> str:
        return self.url

    def __repr__(self) -> str:
        return f"RemotePath({self.url!r})"

    def __eq__(self, other) -> bool:
        return isinstance(other, RemotePath) and other.url == self.url

    def __hash__(self) -> int:
        return hash(("RemotePath", self.url))

    def __lt__(self, other) -> bool:
        return str(self) < str(other)

    def __getstate__(self):
        return {"url": self.url}

    def __setstate__(self, state) -> None:
        self.__init__(state["url"])

    # -- names ----------------------------------------------------------------
    @property
    def _pure(self) -> PurePosixPath:
        return PurePosixPath(self._rest)

    @property
    def name(self) -> str:
        return self._pure.name

    @property
    def stem(self) -> str:
        return self._pure.stem

    @property
    def suffix(self) -> str:
        return self._pure.suffix

    @property
    def parent(self) -> "RemotePath":
        return RemotePath(f"{self.protocol}://{self._pure.parent}")

    def with_name(self, name: str) -> "RemotePath":
        return RemotePath(f"{self.protocol}://{self._pure.with_name(name)}")

    def with_suffix(self, suffix: str) -> "RemotePath":
        return RemotePath(f"{self.protocol}://{self._pure.with_suffix(suffix)}")

    def __truediv__(self, other) -> "RemotePath":
        return RemotePath(f"{self.protocol}://{self._pure / str(other)}")

    def resolve(self) -> "RemotePath":
        """The URL in the filesystem's own spelling (``memory://a`` and ``memory:///a`` are one file)."""
        return self._child(self.fs_path)

    def absolute(self) -> "RemotePath":
        return self

    # -- the filesystem -------------------------------------------------------
    @property
    def fs(self):
        """The fsspec filesystem of the URL's protocol (made on first use)."""
        if self._fs_cache is None:
            fsspec = _fsspec()
            try:
                self._fs_cache, self._fs_path = fsspec.core.url_to_fs(self.url)
            except (ImportError, ValueError) as exc:  # unknown protocol, missing driver
                raise ArcollideError(f"{self.url}: cannot open this URL ({exc})") from None
        return self._fs_cache

    @property
    def fs_path(self) -> str:
        """The path inside the filesystem (no protocol)."""
        self.fs  # noqa: B018 - sets _fs_path
        return self._fs_path

    def _child(self, fs_path: str) -> "RemotePath":
        return RemotePath(self.fs.unstrip_protocol(fs_path))

    def exists(self) -> bool:
        return self.fs.exists(self.fs_path)

    def is_file(self) -> bool:
        return self.fs.isfile(self.fs_path)

    def is_dir(self) -> bool:
        return self.fs.isdir(self.fs_path)

    def stat(self):
        """An object with ``st_size`` (bytes), as :meth:`pathlib.Path.stat` gives."""
        try:
            info = self.fs.info(self.fs_path)
        except FileNotFoundError:
            raise FileNotFoundError(2, "No such file or directory", self.url) from None
        return SimpleNamespace(st_size=int(info.get("size") or 0))

    def open(self, mode: str = "rb", **kwargs):
        """A seekable file object (binary) or a text wrapper (``encoding``, ``newline``)."""
        try:
            return self.fs.open(self.fs_path, mode, **kwargs)
        except FileNotFoundError:
            raise FileNotFoundError(2, "No such file or directory", self.url) from None
        except IsADirectoryError:
            raise IsADirectoryError(21, "Is a directory", self.url) from None

    def read_bytes(self) -> bytes:
        with self.open("rb") as fh:
            return fh.read()

    def read_text(self, encoding: str = "utf-8") -> str:
        return self.read_bytes().decode(encoding)

    def iterdir(self):
        for entry in sorted(self.fs.ls(self.fs_path, detail=False)):
            child = self._child(entry)
            if child != self:
                yield child

    def glob(self, pattern: str):
        base = self.fs_path.rstrip("/")
        for entry in sorted(self.fs.glob(f"{base}/{pattern}")):
            yield self._child(entry)


def glob_urls(pattern: str) -> list[RemotePath]:
    """The URLs a glob URL (``s3://b/logs/*.mcap``, ``**`` recurses) names, sorted."""
    base = RemotePath(pattern)
    return [base._child(p) for p in sorted(base.fs.glob(base.fs_path))]


def upload(local: str | os.PathLike, url) -> None:
    """Put a finished local file at ``url`` in one piece (the object appears only complete)."""
    remote = as_path(url)
    try:
        remote.fs.makedirs(remote.parent.fs_path, exist_ok=True)
    except (OSError, NotImplementedError):
        pass  # object stores have no directories to make
    remote.fs.put_file(str(local), remote.fs_path)


class source_of:
    """``with source_of(path) as src``: a local path as is, a URL as an open binary file.

    For readers (pyarrow, pandas) that take either a file name or a file
    object: local files keep their fast native path, remote ones stream and
    are closed after.
    """

    def __init__(self, path) -> None:
        self.path = as_path(path)
        self._fh = None

    def __enter__(self):
        if isinstance(self.path, Path):
            return self.path
        self._fh = self.path.open("rb")
        return self._fh

    def __exit__(self, *exc) -> None:
        if self._fh is not None:
            self._fh.close()
