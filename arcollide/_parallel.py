"""Run one function over many inputs, in worker processes or on a dask cluster when asked.

Every parallel step of every command goes through :func:`parallel_map` (and
:func:`grouped_map`). Inside :func:`using_scheduler` they run on a
dask.distributed cluster instead of a process pool: the same functions, the
same inputs, the same results (see :mod:`arcollide._cluster`). The one
exception is :class:`ResidentGroups`, worker processes on this machine that
keep what they loaded between calls (tune's training logs with ``--jobs``;
on a cluster tune uses :func:`grouped_map`).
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
    shared_in_task: bool = False,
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
    shared_in_task : bool
        On a cluster: True when each shared input is small (a file's path):
        it goes in its load task, so the scheduler can run a load lost with
        its worker again. False (a log in memory): scattered to one worker,
        and a worker lost with it stops the run with a
        :class:`~arcollide._cluster.ClusterError`.

    Returns
    -------
    list of lists
        Results per group, in input order.
    """
    if _cluster is not None:
        return _cluster.grouped_map(load, shared, work, items, progress, shared_in_task)
    return parallel_map(_grouped_task, [(load, s, work, list(xs)) for s, xs in zip(shared, items)],
                        jobs=jobs, progress=progress)


# -- worker processes that keep what they loaded -------------------------------

RESIDENT_MEMORY_SHARE = 0.6
"""Share of the machine's memory (or of the container's limit) the worker processes of a
:class:`ResidentGroups` may take together, measured as their resident memory: past its share a worker
does not keep the value it has just used (it is loaded again when asked next time)."""


class _ResidentStore:
    """The values one worker process loaded, by group index."""

    def __init__(self, load: Callable, shared: dict, budget_bytes: int | None) -> None:
        self.load, self.shared, self.budget = load, shared, budget_bytes
        self.values: dict = {}

    def get(self, group: int):
        if group not in self.values:
            self.values[group] = self.load(self.shared[group])
        return self.values[group]

    def after(self, group: int) -> None:
        """Past the memory budget, forget the value just used (not the oldest: every pass visits a
        worker's groups in the same order, and forgetting the oldest would forget each one just before
        it is needed, so none would stay; this way the first ones stay and only the rest are loaded
        again)."""
        if self.budget is not None and len(self.values) > 1 and _resident_bytes() > self.budget:
            self.values.pop(group, None)

    def clear(self) -> None:
        self.values.clear()


_store: _ResidentStore | None = None
"""In a worker of :class:`ResidentGroups`: its loaded values."""


def _resident_bytes() -> int:
    """Resident memory of this process in bytes (Linux; 0 where /proc is not there: no limit)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def _memory_bytes() -> int | None:
    """Memory this process may use in bytes: the machine's, or a container's (cgroup v2) limit below it;
    None where the OS does not say."""
    try:
        total = int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return None
    try:
        with open("/sys/fs/cgroup/memory.max") as fh:
            limit = fh.read().strip()
        if limit.isdigit():
            total = min(total, int(limit))
    except OSError:
        pass
    return total


def _resident_init(load: Callable, shared: dict, budget_bytes: int | None) -> None:
    global _store
    _store = _ResidentStore(load, shared, budget_bytes)


def _resident_task(group: int, work: Callable, item):
    try:
        return work(_store.get(group), item)
    finally:
        _store.after(group)


def _resident_clear(_) -> None:
    _store.clear()


class ResidentGroups:
    """``work(load(shared[i]), item)`` in worker processes that keep each ``load(shared[i])``.

    For work that comes back to the same expensive inputs several times (a
    tuning run's passes over its logs' model terms): each group belongs to
    one worker, which loads it on first use and keeps it for the pool's
    life, so later calls cost only the work. A worker past its share of
    :data:`RESIDENT_MEMORY_SHARE` does not keep what it loads from then on
    (it loads it again when asked): the results never depend on what was
    kept. With one job everything runs in this process, which keeps every
    value.

    Parameters
    ----------
    load : callable
        Module-level function of one ``shared`` item.
    shared : sequence
        One input of ``load`` per group (picklable, small: a path).
    jobs : int
        Worker processes (0: one per core), at most one per group.
    budget_bytes : int, optional
        Resident memory per worker past which it keeps no more values, bytes
        (default: its share of :data:`RESIDENT_MEMORY_SHARE`).
    owners : sequence of int, optional
        The worker of each group (``owners[i] % jobs``); default: dealt out in
        turn. A caller whose passes take only some of the groups spreads those
        over the workers this way.

    Use as a context manager (the workers end with it), or call :meth:`close`.
    """

    def __init__(self, load: Callable, shared: Sequence, jobs: int = 1, budget_bytes: int | None = None,
                 owners: Sequence[int] | None = None) -> None:
        self.load, self.shared = load, list(shared)
        self.jobs = min(resolve_jobs(jobs), max(1, len(self.shared)))
        self.owner = [int(w) % self.jobs for w in owners] if owners is not None else [
            i % self.jobs for i in range(len(self.shared))]
        self._pools: list = []
        self._local: _ResidentStore | None = None
        self._closed = False
        if self.jobs == 1:
            self._local = _ResidentStore(load, dict(enumerate(self.shared)), None)
            return
        from concurrent.futures import ProcessPoolExecutor

        budget = budget_bytes
        if budget is None:
            memory = _memory_bytes()
            budget = int(memory * RESIDENT_MEMORY_SHARE / self.jobs) if memory else None
        for w in range(self.jobs):
            owned = {i: s for i, s in enumerate(self.shared) if self.owner[i] == w}
            self._pools.append(ProcessPoolExecutor(max_workers=1, initializer=_resident_init,
                                                   initargs=(load, owned, budget)))

    def __len__(self) -> int:
        return len(self.shared)

    def map(self, work: Callable, items: dict, progress: str | None = None) -> dict:
        """``{i: work(load(shared[i]), item)}`` for each group ``i`` and its ``item`` in ``items``.

        ``work`` is a module-level function when the pool has workers. An
        exception raised by ``work`` or ``load`` propagates unchanged: the one
        of the first failing group in the order of ``items``, as with one
        job (the groups after it that have not started are cancelled).
        """
        if self._closed:
            raise RuntimeError("ResidentGroups.map after close()")
        from tqdm import tqdm

        bar = tqdm(total=len(items), desc=progress, disable=progress is None or None, leave=False)
        try:
            if self._local is not None:
                out = {}
                for i, item in items.items():
                    out[i] = work(self._local.get(i), item)
                    bar.update()
                return out
            futures = {i: self._pools[self.owner[i]].submit(_resident_task, i, work, item)
                       for i, item in items.items()}
            for f in futures.values():
                f.add_done_callback(lambda _: bar.update())
            out = {}
            for i, f in futures.items():
                try:
                    out[i] = f.result()
                except BaseException:
                    for other in futures.values():
                        other.cancel()
                    raise
            return out
        finally:
            bar.close()

    def clear(self) -> None:
        """Every worker forgets its values (the groups are loaded again if asked)."""
        if self._local is not None:
            self._local.clear()
        for pool in self._pools:
            pool.submit(_resident_clear, None).result()

    def close(self) -> None:
        """End the workers (their values go with them)."""
        for pool in self._pools:
            pool.shutdown(wait=True, cancel_futures=True)
        self._pools = []
        self._local = None
        self._closed = True

    def __enter__(self) -> "ResidentGroups":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
