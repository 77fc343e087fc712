"""Split one computation over the rows of large arrays between this process and forked children.

Why: the model terms of a log (:func:`arcollide.robot.dynamics.observer_terms`)
are a large step of ``detect``: 3.6 million independent samples for an hour at
1 kHz, about 3 s on one core with the numpy kernel, under 1 s with the compiled
one. When ``--jobs`` gives a log more cores
than there are logs, the samples are split between this process and forked
children.

Why fork and shared memory: a forked child sees the inputs without copying
them (copy-on-write pages) and writes its rows into anonymous shared memory
(:func:`shared_empty`) that this process already holds, so nothing is
pickled and nothing is copied back. Threads were measured first and left
out: numpy releases the GIL only inside each call, and the per-call work of
a block of samples is too short (1.2-1.3x on two cores for 40 % more CPU
time); two processes give 1.6-1.8x. The compiled observer kernel, which holds
no GIL for its whole call, is shared between threads instead
(:func:`arcollide.robot.dynamics.observer_terms`); this module serves the numpy
kernel.

Only where it is safe (:func:`can_fork`): on Linux, in a process with no
other Python thread (a lock held by another thread stays locked in the child
for ever; a dask worker always has threads, so it computes alone). Elsewhere,
and for few rows, the same function runs over all rows in this process. The
result is the same either way, bit for bit: every row is computed by the same
code, and callers split at their own block boundaries (``align``).

A child that fails (killed, out of memory, an exception) leaves its rows to
this process, which computes them again: an error is then raised where it
would have been without the split, with its own message.
"""

from __future__ import annotations

import mmap
import os
import signal
import sys
import threading
from collections.abc import Callable

import numpy as np


def shared_empty(shape: tuple[int, ...], dtype=np.float64) -> np.ndarray:
    """An uninitialised array in anonymous shared memory: what a forked child writes is seen here.

    Parameters
    ----------
    shape : tuple of int
    dtype : numpy dtype

    Returns
    -------
    ndarray
        C-contiguous; the memory is released with the last view of it.
    """
    dtype = np.dtype(dtype)
    size = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if size == 0:
        return np.empty(shape, dtype=dtype)
    buffer = mmap.mmap(-1, size, flags=mmap.MAP_SHARED | mmap.MAP_ANONYMOUS)
    return np.frombuffer(buffer, dtype=dtype).reshape(shape)


def can_fork() -> bool:
    """Whether this process may fork children for :func:`split_rows` (Linux, no other Python thread)."""
    return sys.platform.startswith("linux") and hasattr(os, "fork") and threading.active_count() == 1


def row_ranges(n_rows: int, parts: int, align: int = 1) -> list[tuple[int, int]]:
    """``parts`` contiguous (start, stop) ranges covering ``range(n_rows)``, starts on multiples of ``align``.

    Fewer ranges come back when there are fewer aligned blocks than parts;
    none is empty.
    """
    align = max(1, int(align))
    blocks = -(-n_rows // align)
    parts = max(1, min(int(parts), blocks))
    bounds = [min(n_rows, (blocks * k // parts) * align) for k in range(parts + 1)]
    return [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]


def split_rows(fill: Callable[[int, int], None], n_rows: int, parts: int, align: int = 1) -> int:
    """Call ``fill(start, stop)`` over contiguous ranges of rows, the first here and the others in forked children.

    ``fill`` writes its rows' results into arrays of :func:`shared_empty`
    made before the call; it must not depend on which process runs it.

    Parameters
    ----------
    fill : callable
        ``fill(start, stop)`` for rows ``start:stop``; its return value is ignored.
    n_rows : int
        Rows in all.
    parts : int
        Processes to use, this one included; 1 (or :func:`can_fork` False)
        runs ``fill(0, n_rows)`` here.
    align : int
        Ranges start on multiples of this (the caller's block length).

    Returns
    -------
    int
        The number of processes that ran (1 when nothing was forked).

    Raises
    ------
    Exception
        Whatever ``fill`` raises for rows computed here (those of a failed
        child included).
    """
    ranges = row_ranges(n_rows, parts if can_fork() else 1, align)
    if len(ranges) <= 1:
        if n_rows > 0:
            fill(0, n_rows)
        return 1
    children: list[tuple[int, tuple[int, int]]] = []
    try:
        for rows in ranges[1:]:
            pid = os.fork()
            if pid == 0:  # the child: its rows, then out without running this process's exit code
                code = 1
                try:
                    fill(*rows)
                    code = 0
                finally:
                    os._exit(code)
            children.append((pid, rows))
        fill(*ranges[0])
    except BaseException:
        for pid, _ in children:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        raise
    failed = []
    for pid, rows in children:
        _, status = os.waitpid(pid, 0)
        if not (os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0):
            failed.append(rows)
    for rows in failed:
        fill(*rows)
    return len(ranges)
