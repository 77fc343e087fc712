"""Run one function over many inputs, in worker processes or on a dask cluster when asked.

Every parallel step of every command goes through :func:`parallel_map` (and
:func:`grouped_map`). Inside :func:`using_scheduler` they run on a
dask.distributed cluster instead of a process pool: the same functions, the
same inputs, the same results (see :mod:`arcollide._cluster`).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterable, Sequence
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

_cluster = None
"""The :class:`arcollide._cluster.Cluster` of the innermost :func:`using_scheduler`, or None."""


@contextlib.contextmanager
def using_scheduler(address: str | None, jobs: int = 1, processes: bool = True):
    """Run every :func:`parallel_map` inside the block on a dask cluster.

    Parameters
    ----------
    address : str or None
        ``local`` starts a LocalCluster of ``jobs`` workers on this machine
        (0: one per core); an address such as ``tcp://host:8786`` joins a
        running scheduler; None changes nothing (process pool or this process).
    jobs : int
        Workers of a ``local`` cluster.
    processes : bool
        ``local`` only: False makes the workers threads of this process.

    Yields
    ------
    Cluster or None
    """
    global _cluster
    if address is None:
        yield None
        return
    from arcollide._cluster import Cluster

    previous = _cluster
    with Cluster(address, resolve_jobs(jobs), processes=processes) as cluster:
        _cluster = cluster
        try:
            yield cluster
        finally:
            _cluster = previous


def active_cluster():
    """The cluster :func:`parallel_map` runs on now, or None."""
    return _cluster


def runs_elsewhere(jobs: int) -> bool:
    """Whether work with ``jobs`` runs outside this process (worker processes or a cluster)."""
    return _cluster is not None or resolve_jobs(jobs) > 1


def resolve_jobs(jobs: int | None) -> int:
    """Number of worker processes: ``None`` or 0 means one per CPU core."""
    if jobs is None or jobs <= 0:
        return max(1, os.cpu_count() or 1)
    return int(jobs)


def parallel_map(
    fn: Callable[[T], R],
    items: Sequence[T] | Iterable[T],
    jobs: int = 1,
    progress: str | None = None,
    local: bool = False,
) -> list[R]:
    """``[fn(x) for x in items]``, in ``jobs`` processes, results in input order.

    Parameters
    ----------
    fn : callable
        A picklable (module-level) function when ``jobs > 1``.
    items : sequence
        Inputs, one call each.
    jobs : int
        Worker processes; 1 runs in this process (no pickling, easiest to
        debug), 0 means one per core.
    progress : str, optional
        Description for a progress bar on stderr; shown only on a terminal.
    local : bool
        Run in this process even inside :func:`using_scheduler` (for
        functions of in-memory data that must not travel).

    Returns
    -------
    list
        One result per item, in the order of ``items``. The first exception
        raised by ``fn`` propagates unchanged (an ArcollideError stays one).
    """
    items = list(items)
    if _cluster is not None and not local:
        return _cluster.map(fn, items, progress)
    jobs = 1 if local else min(resolve_jobs(jobs), max(1, len(items)))
    if jobs == 1 and progress is None:
        # no bar and no pool: nothing to import (tqdm and the process pool are
        # 0.04 s of a quick command's start-up)
        return [fn(x) for x in items]
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    bar = tqdm(total=len(items), desc=progress, disable=progress is None or None, leave=False)
    try:
        if jobs == 1:
            out = []
            for x in items:
                out.append(fn(x))
                bar.update()
            return out
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            out = []
            for r in pool.map(fn, items):
                out.append(r)
                bar.update()
            return out
    finally:
        bar.close()


def _grouped_task(args):
    load, shared, work, items = args
    value = load(shared)
    return [work(value, x) for x in items]


def grouped_map(
    load: Callable,
    shared: Sequence,
    work: Callable,
    items: Sequence[Sequence],
    jobs: int = 1,
    progress: str | None = None,
) -> list[list]:
    """``[[work(load(s), x) for x in xs] for s, xs in zip(shared, items)]``: one load per group.

    For work that shares one expensive input per group (a log's model
    terms, read from its file): on a cluster each ``load(s)`` stays on the
    worker that made it and each ``work`` is its own task there (progress
    counts those); in worker processes or this process one task runs a
    whole group (progress counts groups).

    Parameters
    ----------
    load, work : callable
        Module-level functions (picklable).
    shared : sequence
        One input of ``load`` per group.
    items : sequence of sequences
        The inputs of ``work`` per group.
    jobs, progress
        As :func:`parallel_map`.

    Returns
    -------
    list of lists
        Results per group, in input order.
    """
    if _cluster is not None:
        return _cluster.grouped_map(load, shared, work, items, progress)
    return parallel_map(_grouped_task, [(load, s, work, list(xs)) for s, xs in zip(shared, items)],
                        jobs=jobs, progress=progress)
