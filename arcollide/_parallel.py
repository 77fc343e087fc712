"""Run one function over many inputs, in worker processes when asked."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

from tqdm import tqdm

T = TypeVar("T")
R = TypeVar("R")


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

    Returns
    -------
    list
        One result per item, in the order of ``items``. The first exception
        raised by ``fn`` propagates unchanged (an ArcollideError stays one).
    """
    items = list(items)
    jobs = min(resolve_jobs(jobs), max(1, len(items)))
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
