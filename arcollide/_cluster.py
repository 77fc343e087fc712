"""The dask.distributed path of :mod:`arcollide._parallel`: a cluster for ``--scheduler``.

Imported only when a scheduler is asked for (``arcollide --help`` and every
run without ``--scheduler`` never load dask). The scheduler owns the
retries: a task whose worker dies is run again on another worker (up to
``distributed.scheduler.allowed-failures`` times), and since every task is a
pure function of its inputs the results are the same as an undisturbed run.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Sequence

from tqdm import tqdm

from arcollide.errors import ArcollideError

CONNECT_TIMEOUT_S = 20.0
"""How long joining a running scheduler may take before it is an error, s
(a scheduler on another host answers in well under a second; a wrong
address otherwise hangs)."""
WORKER_ENVIRON = {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1}
"""Environment of LocalCluster workers: dask's default without ``MALLOC_TRIM_THRESHOLD_``.

dask sets that variable to hand freed memory back to the system sooner;
it also switches off glibc's adaptive mmap threshold, so every large numpy
temporary becomes a fresh mapping and page faults: the tune search ran
about 1.5-2x slower on such a worker than in a plain process. One BLAS
thread per worker (dask's default) keeps workers from oversubscribing cores."""
GROUPS_IN_FLIGHT_PER_WORKER = 2
"""Shared inputs (a tuning log's model terms, hundreds of MB for an hour of
log) alive at once per worker: one being worked on and one ready, so a
worker never waits, and memory stays bounded however many logs there are."""


class ClusterError(ArcollideError):
    """The scheduler named by ``--scheduler`` cannot be reached or started."""


class Cluster:
    """A dask client (and the LocalCluster it started, for ``local``).

    Parameters
    ----------
    address : str
        ``local`` (a LocalCluster of ``workers`` processes on this machine) or
        a scheduler address such as ``tcp://host:8786``.
    workers : int
        Worker processes of a LocalCluster (ignored for an address).
    processes : bool
        LocalCluster only: False runs the workers as threads of this process
        (they then share its in-memory filesystem, ``memory://``).
    """

    def __init__(self, address: str, workers: int = 1, processes: bool = True) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise ClusterError("--scheduler needs dask.distributed: pip install 'arcollide[cluster]'") from None
        self.address = address
        self._local = None
        try:
            if address == "local":
                import dask

                with dask.config.set({"distributed.nanny.pre-spawn-environ": WORKER_ENVIRON}):
                        self._local = LocalCluster(n_workers=workers, threads_per_worker=1, processes=processes,
                                               dashboard_address=":0", silence_logs=logging.ERROR)
                self.client = Client(self._local, set_as_default=False)
            else:
                self.client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            self.close()
            raise ClusterError(f"--scheduler {address}: cannot connect ({exc})") from None

    def close(self) -> None:
        """Disconnect; a LocalCluster this object started is shut down."""
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
        if self._local is not None:
            self._local.close()

    def __enter__(self) -> "Cluster":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def scheduler_address(self) -> str:
        """The address other clients join (``tcp://127.0.0.1:PORT`` for a LocalCluster)."""
        return self.client.scheduler.address

    @property
    def workers(self) -> int:
        """Workers connected now (at least 1)."""
        return max(1, len(self.client.scheduler_info(n_workers=-1).get("workers", {})))

    @contextlib.contextmanager
    def _failures(self):
        """The cluster's own failures (not a task's error) as one :class:`ClusterError` line."""
        from concurrent.futures import CancelledError

        from distributed import KilledWorker

        try:
            yield
        except KilledWorker as exc:
            raise ClusterError(f"--scheduler {self.address}: every worker that ran {exc.task} died (out of memory, "
                               f"or killed); the run stopped") from None
        except CancelledError as exc:
            # the usual cause: a worker died holding an input scattered to it, which nothing can make again
            raise ClusterError(f"--scheduler {self.address}: the cluster lost a task's input or result, "
                               f"most likely with a worker that died ({_one_line(exc)})") from None

    def map(self, fn: Callable, items: Sequence, progress: str | None = None) -> list:
        """``[fn(x) for x in items]`` on the cluster, in input order; the first error propagates."""
        with self._failures():
            return self._map(fn, items, progress)

    def _map(self, fn: Callable, items: Sequence, progress: str | None) -> list:
        from distributed import as_completed

        items = list(items)
        if not items:
            return []
        futures = self.client.map(fn, items, pure=False)
        bar = tqdm(total=len(items), desc=progress, disable=progress is None or None, leave=False)
        try:
            for fut in as_completed(futures, loop=self.client.loop, raise_errors=False):
                if fut.status == "error":
                    fut.result()  # raises the task's own exception (an ArcollideError stays one)
                bar.update()
            return self.client.gather(futures)
        finally:
            bar.close()
            self.client.cancel(futures)

    def grouped_map(self, load: Callable, shared: Sequence, work: Callable, items: Sequence[Sequence],
                    progress: str | None = None, shared_in_task: bool = False) -> list[list]:
        """``[[work(load(s), x) for x in xs] for s, xs in zip(shared, items)]`` with ``load(s)`` kept on a worker.

        Each ``load(s)`` result stays on the worker that made it; the
        ``work`` tasks of its group run where it is and only their results
        travel. At most ``GROUPS_IN_FLIGHT_PER_WORKER`` groups per worker are
        loaded at once; a group's shared value is dropped when its last
        task is done. ``shared_in_task``: see
        :func:`arcollide._parallel.grouped_map`.
        """
        with self._failures():
            return self._grouped_map(load, shared, work, items, progress, shared_in_task)

    def _grouped_map(self, load: Callable, shared: Sequence, work: Callable, items: Sequence[Sequence],
                     progress: str | None, shared_in_task: bool) -> list[list]:
        from distributed import as_completed

        shared = list(shared)
        items = [list(xs) for xs in items]
        out: list[list] = [[None] * len(xs) for xs in items]
        total = sum(len(xs) for xs in items)
        bar = tqdm(total=total, desc=progress, disable=progress is None or None, leave=False)
        limit = max(1, GROUPS_IN_FLIGHT_PER_WORKER * self.workers)
        pending = iter(range(len(shared)))
        where: dict = {}
        left: dict[int, int] = {}
        loads: dict = {}
        done = as_completed(loop=self.client.loop, raise_errors=False)
        # the futures not yet collected: a collected one is released at once, or its result (a log's
        # statistics) would stay in its worker's memory until the end, every log's piling up there
        outstanding: set = set()

        def start_next() -> bool:
            g = next(pending, None)
            while g is not None and not items[g]:
                g = next(pending, None)
            if g is None:
                return False
            # in the task when small: the scheduler can run it again if its worker dies; else
            # scattered, not put in the graph: a large input (a log in memory) goes straight to a worker
            arg = shared[g] if shared_in_task else self._scatter(shared[g])
            loads[g] = self.client.submit(load, arg, pure=False)
            left[g] = len(items[g])
            for k, x in enumerate(items[g]):
                fut = self.client.submit(work, loads[g], x, pure=False)
                where[fut.key] = (g, k)
                outstanding.add(fut)
                done.add(fut)
            return True

        try:
            started = 0
            while started < limit and start_next():
                started += 1
            for fut in done:
                g, k = where.pop(fut.key)
                if fut.status == "error":
                    fut.result()
                out[g][k] = fut.result()
                outstanding.discard(fut)
                fut.release()
                bar.update()
                left[g] -= 1
                if left[g] == 0:
                    loads.pop(g).release()
                    start_next()
            return out
        finally:
            bar.close()
            self.client.cancel(list(outstanding) + list(loads.values()))

    def _scatter(self, value):
        """``value`` scattered to one worker (its future)."""
        try:
            return self.client.scatter(value, hash=False)
        except TimeoutError as exc:  # here, not around the tasks: a task's own timeout is its error
            why = _one_line(exc) or "timed out"
            raise ClusterError(f"--scheduler {self.address}: no worker took an input ({why}); "
                               f"the workers may be paused at their memory limit") from None


def _one_line(exc: BaseException) -> str:
    """An exception's message on one line (dask's cancellation messages span several)."""
    return " ".join(str(exc).split())
