"""CSV and Parquet logs, read_log dispatch, and round trips of all three formats."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from arcollide.errors import LogError
from arcollide.logs import JointLog, read_log, write_log
from arcollide.logs.tabular import column_names

NAMES = ("joint_1", "joint_2", "joint_3")


def make_log(target=True, names=NAMES, n_samples=257, seed=3):
    rng = np.random.default_rng(seed)
    n = len(names)
    # Values spanning many magnitudes, where a printed-and-parsed float
    # would lose bits unless written and read exactly.
    t = np.cumsum(rng.uniform(0.9e-3, 1.1e-3, n_samples)) + 12345.678
    scale = 10.0 ** rng.integers(-12, 6, (n_samples, n))
    kw = {}
    if target:
        kw = {"dq_ref": rng.standard_normal((n_samples, n)) * scale, "q_ref": rng.standard_normal((n_samples, n))}
    return JointLog(t=t, q=rng.standard_normal((n_samples, n)) * np.pi,
                    dq=rng.standard_normal((n_samples, n)) * scale,
                    tau=rng.standard_normal((n_samples, n)) * 1e3, joint_names=names, **kw)


def assert_same(a: JointLog, b: JointLog, exact_t=True):
    assert a.joint_names == b.joint_names
    if exact_t:
        assert np.array_equal(a.t, b.t)
    for key in ("q", "dq", "tau", "dq_ref", "q_ref"):
        x, y = getattr(a, key), getattr(b, key)
        assert (x is None) == (y is None), key
        if x is not None:
            assert np.array_equal(x, y), key


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".mcap"])
@pytest.mark.parametrize("target", [True, False])
def test_round_trip_exact(tmp_path, suffix, target):
    log = make_log(target=target)
    path = write_log(log, tmp_path / f"log{suffix}")
    back = read_log(path)
    # MCAP stores integer ns stamps; the two tabular formats store t exactly.
    assert_same(back, log, exact_t=suffix != ".mcap")
    if suffix == ".mcap":
        assert np.max(np.abs(back.t - log.t)) < 1e-9 + 4 * np.spacing(log.t[-1])
    assert back.metadata["target_has_velocity"] is target


def test_parquet_of_many_row_groups_reads_exactly(tmp_path):
    """Row groups and read blocks that do not line up, a joint order kept in the file,
    columns in another order than the writer's and an extra column."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from arcollide.logs.tabular import _STACK_ROWS

    names = ("wrist", "base", "elbow")
    log = make_log(names=names, n_samples=2 * _STACK_ROWS + 1234)
    path = write_log(log, tmp_path / "w.parquet")
    table = pq.read_table(path)
    order = ["t"] + sorted(table.column_names[1:], reverse=True)
    extra = pa.array(np.arange(log.n_samples, dtype=np.int32))
    table = table.select(order).append_column("counter", extra)
    pq.write_table(table, path, row_group_size=7001)
    assert pq.ParquetFile(path).num_row_groups > 4
    back = read_log(path)
    assert_same(back, log)
    assert back.metadata["extra_columns"] == ["counter"]


def test_csv_layout_and_names_from_columns(tmp_path):
    names = ("shoulder pan", "ref_1", "q_odd")  # awkward names still round-trip
    log = make_log(names=names)
    path = write_log(log, tmp_path / "a.csv")
    header = path.read_text().splitlines()[0]
    assert header.split(",")[:7] == ["t", "q_shoulder pan", "dq_shoulder pan", "tau_shoulder pan",
                                     "dq_ref_shoulder pan", "q_ref_shoulder pan", "q_ref_1"]
    assert column_names(log) == header.split(",")
    assert read_log(path).joint_names == names


def test_csv_any_column_order_and_extra_columns(tmp_path):
    path = tmp_path / "b.csv"
    path.write_text("tau_b,q_b,t,dq_b,tau_a,dq_a,q_a,temperature\n"
                    "1,2,0.0,3,4,5,6,20\n1,2,0.001,3,4,5,6,21\n")
    log = read_log(path)
    assert log.joint_names == ("b", "a")
    assert log.q[0].tolist() == [2.0, 6.0]
    assert log.metadata["extra_columns"] == ["temperature"]
    model = SimpleNamespace(joint_names=("a", "b"))
    assert read_log(path, robot=model).tau[0].tolist() == [4.0, 1.0]


def test_csv_without_velocity_differentiates(tmp_path):
    path = tmp_path / "c.csv"
    t = np.arange(500) / 250.0
    rows = "\n".join(f"{float(ti)!r},{float(3 * ti)!r},0" for ti in t)
    path.write_text("t,q_a,tau_a\n" + rows + "\n")
    log = read_log(path)
    assert log.metadata["velocity_source"] == "differentiated"
    assert np.allclose(log.dq[:, 0], 3.0, atol=1e-9)


@pytest.mark.parametrize("body, match", [
    ("q_a,dq_a,tau_a\n1,2,3\n", "no 't' column"),
    ("t,q_a,dq_a\n0,1,2\n", "no tau_"),
    ("t,dq_a,tau_a\n0,1,2\n", r"missing columns \['q_a'\]"),
    ("t,q_a,dq_a,tau_a,q_b,tau_b\n0,1,2,3,4,5\n", "dq columns for some joints only"),
    ("t,q_a,dq_a,tau_a\n0,1,x,3\n", "not a numeric CSV"),
    ("t,q_a,dq_a,tau_a\n", "empty"),
    ("t,q_a,dq_a,tau_a\n0,1,nan,3\n", "is nan"),
    ("t,q_a,dq_a,tau_a\n0,1,inf,3\n", "is inf"),
    ("t,q_a,dq_a,tau_a\n0,1,,3\n", "is nan"),
    ("t,q_a,dq_a,tau_a\n0.002,1,2,3\n0.001,1,2,3\n", "time goes backwards"),
])
def test_csv_bad_input(tmp_path, body, match):
    path = tmp_path / "bad.csv"
    path.write_text(body)
    with pytest.raises(LogError, match=match) as exc:
        read_log(path)
    assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_parquet_not_parquet_and_duplicates(tmp_path):
    path = tmp_path / "x.parquet"
    path.write_text("hello")
    with pytest.raises(LogError, match="not a readable Parquet file"):
        read_log(path)
    log = make_log(target=False, n_samples=5)
    t = log.t.copy()
    t[3] = t[2]
    dup = JointLog(t=np.arange(5.0), q=log.q, dq=log.dq, tau=log.tau, joint_names=log.joint_names)
    path = write_log(dup, tmp_path / "d.csv")
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:4] + [lines[3]] + lines[4:]) + "\n")  # line 5 repeats line 4
    back = read_log(path)
    assert back.n_samples == 5 and back.metadata["duplicate_stamps_dropped"] == 1
    assert np.array_equal(back.q, dup.q)
    text = path.read_text().replace("\n3,", "\n2,")  # the row with t=3 now claims t=2 with other data
    path.write_text(text)
    with pytest.raises(LogError, match="line 6 has the stamp of line 5 .* but other data"):
        read_log(path)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_clock_jumping_back_is_an_error(tmp_path, suffix):
    log = make_log(target=False, n_samples=2000)
    t = np.arange(2000) * 1e-3
    t[1000:] -= 0.5  # back 0.5 s at sample 1001, then on
    path = tmp_path / f"jump{suffix}"
    if suffix == ".csv":
        write_log(JointLog(t=np.arange(2000.0), q=log.q, dq=log.dq, tau=log.tau, joint_names=log.joint_names), path)
        lines = path.read_text().splitlines()
        path.write_text("\n".join([lines[0]] + [f"{float(t[i])!r}," + line.split(",", 1)[1]
                                                 for i, line in enumerate(lines[1:])]) + "\n")
        where = "line 1002"
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols = {"t": t}
        for j, name in enumerate(log.joint_names):
            cols.update({f"q_{name}": log.q[:, j], f"dq_{name}": log.dq[:, j], f"tau_{name}": log.tau[:, j]})
        pq.write_table(pa.table(cols), path)
        where = "row 1001"
    with pytest.raises(LogError) as exc:
        read_log(path)
    msg = str(exc.value)
    assert str(path) in msg and f"time goes backwards at {where}, stamped 0.500000 s" in msg and "0.999000 s" in msg


def test_unknown_suffix_and_missing(tmp_path):
    with pytest.raises(LogError, match="No such file"):
        read_log(tmp_path / "nope.csv")
    (tmp_path / "x.txt").write_text("t\n")
    with pytest.raises(LogError, match="unknown log format"):
        read_log(tmp_path / "x.txt")
    with pytest.raises(LogError, match="unknown log format"):
        write_log(make_log(), tmp_path / "y.txt")
