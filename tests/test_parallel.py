"""Worker processes that keep what they loaded (arcollide._parallel.ResidentGroups)."""

from __future__ import annotations

import os
import time

import pytest

import arcollide._parallel as parallel
from arcollide._parallel import ResidentGroups


def _load(value):
    # what was loaded, where and when: a value loaded again gets a new stamp
    return {"value": value, "pid": os.getpid(), "stamp": time.perf_counter_ns()}


def _work(loaded, factor):
    return loaded["value"] * factor, loaded["pid"], loaded["stamp"]


def _fail(loaded, _):
    if loaded["value"] in (2, 3):
        if loaded["value"] == 2:
            time.sleep(0.3)  # the later group fails first in time
        raise ValueError(f"group {loaded['value']} failed")
    return loaded["value"]


@pytest.mark.parametrize("jobs", [1, 2])
def test_each_group_is_loaded_once_and_kept_between_calls(jobs):
    with ResidentGroups(_load, [1, 2, 3, 4, 5], jobs) as pool:
        first = pool.map(_work, {i: 10 for i in range(5)})
        again = pool.map(_work, {i: 3 for i in (4, 0, 2)})
    assert [first[i][0] for i in range(5)] == [10, 20, 30, 40, 50]
    assert {i: r[0] for i, r in again.items()} == {4: 15, 0: 3, 2: 9}
    for i in again:  # the same process and the same load
        assert again[i][1:] == first[i][1:]
    if jobs == 2:
        assert len({r[1] for r in first.values()}) == 2 and os.getpid() not in {r[1] for r in first.values()}


@pytest.mark.skipif(not parallel._resident_bytes(), reason="no /proc/self/statm: workers keep every value")
def test_a_worker_over_its_memory_budget_loads_again_with_the_same_results():
    with ResidentGroups(_load, [1, 2, 3, 4], 2, budget_bytes=1) as pool:  # always over: keep only the last value
        first = pool.map(_work, {i: 2 for i in range(4)})
        again = pool.map(_work, {i: 2 for i in range(4)})
    assert [r[0] for r in first.values()] == [r[0] for r in again.values()] == [2, 4, 6, 8]
    # each worker keeps the first value it loaded and loads its second again
    assert [again[i][2] == first[i][2] for i in range(4)] == [True, True, False, False]


@pytest.mark.parametrize("jobs", [1, 2])
def test_the_first_failure_in_order_propagates_unchanged(jobs):
    with ResidentGroups(_load, [1, 2, 3, 4], jobs) as pool:
        with pytest.raises(ValueError, match="group 2 failed"):  # not group 3's, which fails sooner
            pool.map(_fail, {i: None for i in range(4)})
        assert pool.map(_fail, {0: None, 3: None}) == {0: 1, 3: 4}  # and the pool still works


def test_clear_forgets_and_close_ends():
    pool = ResidentGroups(_load, [1, 2], 2)
    first = pool.map(_work, {0: 1, 1: 1})
    pool.clear()
    again = pool.map(_work, {0: 1, 1: 1})
    assert all(again[i][2] != first[i][2] for i in range(2))
    pool.close()
    with pytest.raises(RuntimeError, match="after close"):
        pool.map(_work, {0: 1})
