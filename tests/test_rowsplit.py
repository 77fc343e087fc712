"""Rows shared with forked processes: same results as computed here, failures recomputed here."""

from __future__ import annotations

import os
import threading

import numpy as np
import pytest

from arcollide import _rowsplit
from arcollide._rowsplit import can_fork, row_ranges, shared_empty, split_rows
from arcollide.robot import dynamics as dyn

needs_fork = pytest.mark.skipif(not can_fork(), reason="forking is used on Linux only, without other threads")


def test_ranges_cover_the_rows_once_on_block_starts():
    for n_rows, parts, align in [(10, 3, 1), (100_000, 2, 8192), (8193, 4, 8192), (5, 8, 1), (0, 2, 4)]:
        ranges = row_ranges(n_rows, parts, align)
        covered = [i for a, b in ranges for i in range(a, b)]
        assert covered == list(range(n_rows))
        assert all(a % align == 0 for a, _ in ranges)
        assert len(ranges) <= parts
    assert len(row_ranges(8193, 4, 8192)) == 2  # two blocks, two parts at most


def _squares(out, x):
    def fill(a, b):
        out[a:b] = x[a:b] ** 2 + np.sqrt(x[a:b])
    return fill


@needs_fork
def test_split_rows_fills_shared_arrays_from_children():
    x = np.linspace(0.0, 9.0, 100_003)
    out = shared_empty(x.shape)
    used = split_rows(_squares(out, x), x.size, 3, align=1000)
    assert used == 3
    np.testing.assert_array_equal(out, x**2 + np.sqrt(x))


@needs_fork
def test_rows_of_a_failed_child_are_computed_here():
    parent = os.getpid()
    x = np.arange(50_000, dtype=float)
    out = shared_empty(x.shape)
    out[:] = -1.0

    def fill(a, b):
        if os.getpid() != parent:
            out[a : a + 10] = 99.0  # a partial write, then the child dies
            raise MemoryError("child out of memory")
        out[a:b] = 2.0 * x[a:b]

    split_rows(fill, x.size, 2)
    np.testing.assert_array_equal(out, 2.0 * x)


def test_an_error_here_propagates_and_no_child_is_left():
    x = np.arange(20_000, dtype=float)
    out = shared_empty(x.shape)

    def fill(a, b):
        if a == 0:
            raise ValueError("bad rows")
        out[a:b] = x[a:b]

    with pytest.raises(ValueError, match="bad rows"):
        split_rows(fill, x.size, 2)
    with pytest.raises(ChildProcessError):
        os.waitpid(-1, os.WNOHANG)  # every child was reaped


def test_with_another_thread_running_nothing_is_forked():
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        x = np.arange(30_000, dtype=float)
        out = np.empty_like(x)  # ordinary memory: correct only because it all runs here
        assert not can_fork()
        assert split_rows(_squares(out, x), x.size, 2) == 1
        np.testing.assert_array_equal(out, x**2 + np.sqrt(x))
    finally:
        stop.set()
        thread.join()


@needs_fork
def test_model_terms_shared_with_a_child_are_bit_identical(ar10, monkeypatch):
    calls = []
    real = _rowsplit.split_rows

    def counted(*args, **kwargs):
        calls.append(real(*args, **kwargs))
        return calls[-1]

    monkeypatch.setattr(_rowsplit, "split_rows", counted)
    rng = np.random.default_rng(3)
    n = dyn.MIN_SPLIT_SAMPLES + 3 * dyn.BLOCK + 17  # not a whole number of blocks
    q = rng.uniform(-np.pi, np.pi, (n, ar10.n))
    dq = rng.uniform(-2.0, 2.0, (n, ar10.n))
    alone = dyn.observer_terms(ar10, q, dq)
    shared = dyn.observer_terms(ar10, q, dq, workers=2)
    assert calls == [2]
    for name in ("p", "g", "coriolis_t"):
        np.testing.assert_array_equal(getattr(shared, name), getattr(alone, name))
    short = dyn.observer_terms(ar10, q[:1000], dq[:1000], workers=2)  # too short to share: nothing forked
    assert calls == [2]
    np.testing.assert_array_equal(short.p, alone.p[:1000])
