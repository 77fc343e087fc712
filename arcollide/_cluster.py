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
import threading
import time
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


STALL_S = 600.0
"""How long a run may go without a finished task while no worker can start one (every
worker paused at its memory limit with nothing running, or every worker gone) before it
is an error, s: dask would wait for ever, and an unattended CI job with it."""
STALL_CONFIRM_S = 30.0
"""How long that condition must hold on every poll before the run is stopped, s: one
look is not enough (a nanny restarting its only worker shows none for a moment)."""
STALL_POLL_S = 5.0
"""How often the stall watch asks the scheduler for its workers' state, s."""


class ClusterError(ArcollideError):
    """The scheduler named by ``--scheduler`` cannot be reached or started, or its run failed."""


class _StallWatch:
    """A thread that ends a run stalled on workers that cannot start a task (see :data:`STALL_S`).

    The run's loop reports each finished task (:meth:`progressed`) and what is in flight
    (:meth:`track`); on a stall the watch cancels those futures, which wakes the loop, and
    :attr:`stalled` says why. Stalled means: every worker paused with no task executing, or
    no worker at all after some task of the run had finished (workers that have not come yet,
    a batch queue's, are waited for as dask waits).
    """

    def __init__(self, cluster: "Cluster") -> None:
        self._cluster = cluster
        self._stop = threading.Event()
        self._last = time.monotonic()
        self._finished_any = False
        self._in_flight: Callable[[], list] = list
        self.stalled: str | None = None
        self._thread = threading.Thread(target=self._watch, name="arcollide-stall-watch", daemon=True)

    def __enter__(self) -> "_StallWatch":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=2 * STALL_POLL_S)  # a daemon: a hung scheduler query does not hold the exit

    def progressed(self) -> None:
        self._last = time.monotonic()
        self._finished_any = True

    def track(self, in_flight: Callable[[], list]) -> None:
        self._in_flight = in_flight

    def _why(self) -> str | None:
        """Why no worker can start a task now, or None (also when the scheduler cannot be asked)."""
        client = self._cluster.client
        try:
            # the RPC itself: Client.scheduler_info swallows a broken connection and returns its
            # cached identity, whose worker list is empty
            info = client.sync(client.scheduler.identity, n_workers=-1)
        except Exception:
            return None
        workers = info.get("workers", {})
        if len(workers) != info.get("n_workers", len(workers)):
            return None  # a partial answer
        if not workers:
            return "every worker is gone" if self._finished_any else None
        for w in workers.values():
            executing = w.get("metrics", {}).get("task_counts", {}).get("executing", 0)
            # a paused worker finishes what it runs; only one with nothing running is stuck
            if w.get("status") != "paused" or executing:
                return None
        return "every worker is paused at its memory limit with nothing running"

    def _futures(self) -> list:
        while True:
            try:
                return list(self._in_flight())
            except RuntimeError:  # the loop changed the set while it was copied: copy again
                continue

    def _watch(self) -> None:
        since = None  # when the stall condition was first seen, of the polls in a row that saw it
        while not self._stop.wait(STALL_POLL_S):
            # _last read again after the scheduler's answer: a task may have finished meanwhile
            why = self._why() if time.monotonic() - self._last >= STALL_S else None
            if why is None or time.monotonic() - self._last < STALL_S:
                since = None
                continue
            if since is None:
                since = time.monotonic()
            if time.monotonic() - since < STALL_CONFIRM_S:
                continue
            futures = self._futures()
            if not futures:
                continue  # between two groups: look again
            self.stalled = (f"--scheduler {self._cluster.address}: no task finished in {STALL_S:g} s and {why}; "
                            f"the run stopped")
            try:
                self._cluster.client.cancel(futures, reason="stalled: " + why)
            except Exception:
                self.stalled = None
                continue
            return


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
        """The cluster's own failures (not a task's error) as one :class:`ClusterError` line, and
        the run's :class:`_StallWatch`."""
        from concurrent.futures import CancelledError

        from distributed import KilledWorker

        watch = _StallWatch(self)
        try:
            with watch:
                yield watch
        except KilledWorker as exc:
            raise ClusterError(f"--scheduler {self.address}: every worker that ran {exc.task} died (out of memory, "
                               f"or killed); the run stopped") from None
        except CancelledError as exc:
            if watch.stalled:
                raise ClusterError(watch.stalled) from None
            # the usual cause: a worker died holding an input scattered to it, which nothing can make again
            raise ClusterError(f"--scheduler {self.address}: the cluster lost a task's input or result, "
                               f"most likely with a worker that died ({_one_line(exc)})") from None

    def map(self, fn: Callable, items: Sequence, progress: str | None = None) -> list:
        """``[fn(x) for x in items]`` on the cluster, in input order; the first error propagates."""
        with self._failures() as watch:
            return self._map(fn, items, progress, watch)

    def _map(self, fn: Callable, items: Sequence, progress: str | None, watch: _StallWatch) -> list:
        from distributed import as_completed

        items = list(items)
        if not items:
            return []
        futures = self.client.map(fn, items, pure=False)
        watch.track(lambda: futures)
        bar = tqdm(total=len(items), desc=progress, disable=progress is None or None, leave=False)
        try:
            for fut in as_completed(futures, loop=self.client.loop, raise_errors=False):
                if fut.status == "error":
                    fut.result()  # raises the task's own exception (an ArcollideError stays one)
                watch.progressed()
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
        with self._failures() as watch:
            return self._grouped_map(load, shared, work, items, progress, shared_in_task, watch)

    def _grouped_map(self, load: Callable, shared: Sequence, work: Callable, items: Sequence[Sequence],
                     progress: str | None, shared_in_task: bool, watch: _StallWatch) -> list[list]:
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
        watch.track(lambda: [*outstanding, *loads.values()])

        def start_next() -> bool:
            g = next(pending, None)
            while g is not None and not items[g]:
                g = next(pending, None)
            if g is None:
                return False
            # in the task when the caller says it is small (a path): the scheduler can run the load
            # again if its worker dies; else scattered, not put in the graph: a large input (a log in
            # memory) goes straight to a worker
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
                watch.progressed()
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
