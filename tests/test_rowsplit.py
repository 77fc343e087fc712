"""Rows shared with forked processes: same results as computed here, failures recomputed here.

A test worker of pytest-xdist has threads of its own, where nothing is
forked (as it should be): the tests that fork run their body in a fresh
interpreter (:func:`in_fresh_process`).
"""

from __future__ import annotations

import inspect
import os
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

from arcollide._rowsplit import can_fork, row_ranges, shared_empty, split_rows

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forking is used on Linux only")


def in_fresh_process(fn) -> None:
    """Run the body of ``fn`` (no arguments) in a new single-threaded interpreter; fail with its output."""
    body = textwrap.dedent("".join(inspect.getsourcelines(fn)[0][1:]))
    code = "import os, numpy as np\nfrom arcollide._rowsplit import can_fork, shared_empty, split_rows\n" + body
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr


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


def _children_fill_shared_arrays():
    assert can_fork()
    x = np.linspace(0.0, 9.0, 100_003)
    out = shared_empty(x.shape)

    def fill(a, b):
        out[a:b] = x[a:b] ** 2 + np.sqrt(x[a:b])

    assert split_rows(fill, x.size, 3, align=1000) == 3
    np.testing.assert_array_equal(out, x**2 + np.sqrt(x))


@linux_only
def test_split_rows_fills_shared_arrays_from_children():
    in_fresh_process(_children_fill_shared_arrays)


def _failed_child_rows_computed_again():
    parent = os.getpid()
    x = np.arange(50_000, dtype=float)
    out = shared_empty(x.shape)
    out[:] = -1.0

    def fill(a, b):
        if os.getpid() != parent:
            out[a : a + 10] = 99.0  # a partial write, then the child dies
            raise MemoryError("child out of memory")
        out[a:b] = 2.0 * x[a:b]

    assert split_rows(fill, x.size, 2) == 2
    np.testing.assert_array_equal(out, 2.0 * x)


@linux_only
def test_rows_of_a_failed_child_are_computed_here():
    in_fresh_process(_failed_child_rows_computed_again)


def _error_here_propagates():
    x = np.arange(20_000, dtype=float)
    out = shared_empty(x.shape)

    def fill(a, b):
        if a == 0:
            raise ValueError("bad rows")
        out[a:b] = x[a:b]

    try:
        split_rows(fill, x.size, 2)
    except ValueError as exc:
        assert str(exc) == "bad rows"
    else:
        raise AssertionError("no error")
    try:
        os.waitpid(-1, os.WNOHANG)
    except ChildProcessError:
        pass  # every child was reaped
    else:
        raise AssertionError("a child is left")


@linux_only
def test_an_error_here_propagates_and_no_child_is_left():
    in_fresh_process(_error_here_propagates)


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


def _model_terms_bit_identical():
    from arcollide import _rowsplit
    from arcollide.bundled import config_path
    from arcollide.robot import dynamics as dyn
    from arcollide.robot import load_robot

    dyn.compiled_kernel = lambda: None  # the numpy kernel forks; the compiled one has threads (below)
    calls = []
    real = _rowsplit.split_rows
    _rowsplit.split_rows = lambda *a, **k: calls.append(real(*a, **k)) or calls[-1]
    ar10 = load_robot(config_path("ar10.toml"))
    rng = np.random.default_rng(3)
    n = dyn.MIN_SPLIT_SAMPLES + 3 * dyn.BLOCK + 17  # not a whole number of blocks
    q = rng.uniform(-np.pi, np.pi, (n, ar10.n))
    dq = rng.uniform(-2.0, 2.0, (n, ar10.n))
    alone = dyn.observer_terms(ar10, q, dq)
    shared = dyn.observer_terms(ar10, q, dq, workers=2)
    assert calls == [2], calls
    for name in ("p", "g", "coriolis_t"):
        np.testing.assert_array_equal(getattr(shared, name), getattr(alone, name))
    short = dyn.observer_terms(ar10, q[:1000], dq[:1000], workers=2)  # too short to share: nothing forked
    assert calls == [2], calls
    np.testing.assert_array_equal(short.p, alone.p[:1000])


@linux_only
def test_model_terms_shared_with_a_child_are_bit_identical():
    in_fresh_process(_model_terms_bit_identical)


def test_compiled_model_terms_shared_between_threads_are_bit_identical(ar10, monkeypatch):
    from concurrent import futures

    from arcollide.robot import dynamics as dyn

    from .conftest import require_compiled

    require_compiled(dyn.compiled_kernel(), "the compiled observer kernel")
    pools = []
    real = futures.ThreadPoolExecutor

    def counted(*args, **kwargs):
        pools.append(args[0] if args else kwargs.get("max_workers"))
        return real(*args, **kwargs)

    monkeypatch.setattr(futures, "ThreadPoolExecutor", counted)
    rng = np.random.default_rng(4)
    n = dyn.MIN_SPLIT_SAMPLES + 3 * dyn.BLOCK + 17
    q = rng.uniform(-np.pi, np.pi, (n, ar10.n))
    dq = rng.uniform(-2.0, 2.0, (n, ar10.n))
    alone = dyn.observer_terms(ar10, q, dq)
    assert pools == []
    shared = dyn.observer_terms(ar10, q, dq, workers=3)
    assert pools == [2]  # two more threads beside this one
    for name in ("p", "g", "coriolis_t"):
        np.testing.assert_array_equal(getattr(shared, name), getattr(alone, name))
