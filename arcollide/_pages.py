"""Ordinary memory pages for the commands that read a log once: why they ask numpy not to request huge pages.

numpy (1.22 and later, on Linux) asks the kernel for transparent huge pages
(``madvise(MADV_HUGEPAGE)``) for every array of 4 MiB and more. Where the
kernel's THP ``defrag`` setting is ``madvise`` (a common default), a page
fault in such an array may first compact memory to find a free 2 MiB page.
That is slow once the page cache has filled memory, which is what a machine
that reads gigabytes of logs looks like. ``detect``, ``evaluate``, ``report``
and ``info`` read each log once and make a few dozen large arrays from it,
each written once (an hour of 6 joints at 1 kHz is 173 MB an array): they pay
that cost and gain little from huge pages. ``tune`` and ``sensitivity`` pass
over the same cached arrays hundreds of times, where fewer TLB misses pay.

Measured with ``tests/benchmarks/bench_pages.py`` (each command a subprocess,
both settings alternately, medians of 3) on a 2-core machine with its memory
full of cached logs: ``detect`` of an hour 14.96 s with huge pages and 8.35 s
without (1.79x), ``info`` of a 10-minute bag 1.79 s against 1.27 s (1.41x),
``tune`` of the bundled logs 11.73 s against 12.65 s (huge pages 7 % faster).

numpy reads its switch, the environment variable ``NUMPY_MADVISE_HUGEPAGE``,
once, when it is imported: :func:`prefer_small_pages` sets it before that
for the commands of :data:`SMALL_PAGE_COMMANDS`, and leaves a value the user
set alone. Worker processes (``--jobs``, ``--scheduler local``) inherit it.

The same commands make and drop many arrays of a few MB to a few hundred
(each sample's value of one quantity): glibc's allocator serves each from a
fresh memory mapping, or trims the heap after it, so the next array of that
size faults its pages in again. :func:`keep_freed_memory` asks it to keep
:data:`FREED_MEMORY_KEPT` at the top of its heap (``mallopt(M_TOP_PAD)``),
from which those arrays are carved and to which they return, and to take
arrays up to :data:`HEAP_ARRAYS_UP_TO` from the heap: setting any of
glibc's thresholds freezes the one it otherwise adapts (from 128 KiB up to
that ceiling), and at 128 KiB every array that did not fit the heap's top
would be mapped and faulted in afresh each time. ``info`` of a 10-minute
bag: 112 000 page faults -> 74 000, wall time 1.07 -> 1.00 s (medians of
11, alternately, 2-core machine); ``detect`` of an hour: 490 000 ->
435 000 faults within one process (a fresh one faults its arrays in once
either way). Where the user tunes glibc's allocator (its ``MALLOC_*_``
variables or ``GLIBC_TUNABLES``), it is left as they set it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

HUGEPAGE_ENV = "NUMPY_MADVISE_HUGEPAGE"
"""numpy's switch: "0" = no madvise for huge pages, "1" = madvise (its default on kernels >= 4.6)."""

SMALL_PAGE_COMMANDS = ("info", "detect", "evaluate", "report")
"""The commands that read each log once into large arrays written once (module docstring)."""


def command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named by command-line arguments (the first that is not an option), or None."""
    return next((a for a in argv if not a.startswith("-")), None)


def prefer_small_pages(command: str | None) -> None:
    """Ask numpy for ordinary pages (``NUMPY_MADVISE_HUGEPAGE=0``) for ``command``, unless the environment says.

    Parameters
    ----------
    command : str or None
        The subcommand about to run; only those of :data:`SMALL_PAGE_COMMANDS`
        change anything.

    Takes effect only when called before numpy is first imported in the
    process (the command-line entry point calls it first thing).
    """
    if command in SMALL_PAGE_COMMANDS:
        os.environ.setdefault(HUGEPAGE_ENV, "0")


FREED_MEMORY_KEPT = 256 << 20
"""Bytes of freed memory the C allocator keeps at the top of its heap for :data:`SMALL_PAGE_COMMANDS`: more
than the arrays of a 10-minute log (29 MB for six joints) and one of an hour (173 MB)."""
HEAP_ARRAYS_UP_TO = 32 << 20
"""Bytes: larger allocations are memory mappings of their own. The ceiling of glibc's adaptive threshold
(4 Mi * sizeof(long)) and the largest it accepts; an hour's arrays are mapped whatever the setting."""
_M_TOP_PAD, _M_MMAP_THRESHOLD = -2, -3
"""glibc's ``mallopt`` parameter numbers (malloc.h)."""
_USER_SETTINGS = ("MALLOC_TOP_PAD_", "MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_MAX_")
"""glibc's environment variables for these settings: where the user sets one, the allocator stays theirs."""


def keep_freed_memory(command: str | None) -> bool:
    """Have glibc's allocator keep :data:`FREED_MEMORY_KEPT` bytes of freed memory for ``command`` (module docstring).

    Parameters
    ----------
    command : str or None
        The subcommand about to run; only those of :data:`SMALL_PAGE_COMMANDS`
        change anything.

    Returns
    -------
    bool
        Whether the allocator took the settings (False for other commands,
        where the user tunes the allocator, and where the C library has no
        ``mallopt``, as on macOS and Windows, or only a stub, as musl).
    """
    if command not in SMALL_PAGE_COMMANDS or not sys.platform.startswith("linux"):
        return False
    if any(name in os.environ for name in _USER_SETTINGS) or "malloc" in os.environ.get("GLIBC_TUNABLES", ""):
        return False
    try:
        import ctypes  # numpy imports it where it is there, so the command pays nothing more for it

        mallopt = ctypes.CDLL(None).mallopt
    except (ImportError, OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    # the threshold first: should the pad be refused, the allocator still serves the usual arrays from its heap
    return bool(mallopt(_M_MMAP_THRESHOLD, HEAP_ARRAYS_UP_TO)) and bool(mallopt(_M_TOP_PAD, FREED_MEMORY_KEPT))
