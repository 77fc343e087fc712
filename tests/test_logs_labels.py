"""Labels sidecars and log path expansion."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from arcollide.errors import LogError
from arcollide.logs import JointLog, Labels, expand_log_paths, read_labels, validate_labels, write_labels
from arcollide.logs.labels import labels_path_for


def small_log(path=None):
    t = np.arange(100) / 100.0
    z = np.zeros((100, 1))
    return JointLog(t=t, q=z, dq=z, tau=z, joint_names=["a"], source=path)


def test_no_sidecar_is_unlabeled_and_header_only_is_collision_free(tmp_path):
    log_path = tmp_path / "run1.mcap"
    assert read_labels(log_path) is None
    (tmp_path / "run1.labels.csv").write_text("start,end\n")
    labels = read_labels(log_path)
    assert labels is not None and len(labels) == 0 and labels.collision_free


def test_read_with_optional_and_extra_columns(tmp_path):
    (tmp_path / "r.labels.csv").write_text(
        "start,end,kind,link,peak_force,note,operator\n"
        "0.1,0.2,impact,4,85.5,hand on link 5,anna\n"
        "0.50000000000000011,0.7,push,,,,\n"
    )
    labels = read_labels(tmp_path / "r.csv")
    assert labels.start.tolist() == [0.1, 0.50000000000000011]
    assert labels.end.tolist() == [0.2, 0.7]
    assert list(labels.extras.columns) == ["kind", "link", "peak_force", "note", "operator"]
    assert labels.column("link") == [4, None]
    assert labels.column("kind") == ["impact", "push"]
    assert labels.column("operator") == ["anna", None]
    assert labels.column("missing") is None


def test_write_read_round_trip_exact(tmp_path):
    rng = np.random.default_rng(0)
    start = np.sort(rng.uniform(0, 1, 5))
    end = start + rng.uniform(0, 0.1, 5)
    extras = pd.DataFrame({"kind": ["impact", "push", "impact", "clamp", "impact"],
                           "link": pd.array([1, None, 3, 4, 5], dtype="Int64"),
                           "peak_force": rng.uniform(10, 200, 5), "note": ["a", "b, c", "", "d", "e"]})
    path = write_labels(tmp_path / "run.parquet", Labels(start, end, extras))
    assert path == tmp_path / "run.labels.csv"
    back = read_labels(tmp_path / "run.parquet")
    assert np.array_equal(back.start, start) and np.array_equal(back.end, end)
    assert np.array_equal(back.extras["peak_force"].to_numpy(), extras["peak_force"].to_numpy())
    assert back.column("link") == [1, None, 3, 4, 5]
    assert back.column("note")[1] == "b, c"


@pytest.mark.parametrize("body, match", [
    ("", "empty labels file"),
    ("begin,end\n0,1\n", "missing \\['start'\\]"),
    ("start,end\nsoon,1\n", "row 2: start is 'soon'"),
    ("start,end\n0.5,0.4\n", "ends before it starts"),
])
def test_bad_sidecars(tmp_path, body, match):
    (tmp_path / "x.labels.csv").write_text(body)
    with pytest.raises(LogError, match=match) as exc:
        read_labels(tmp_path / "x.mcap")
    assert "x.labels.csv" in str(exc.value)


def test_validate_against_log_span(tmp_path):
    log = small_log(tmp_path / "r.csv")
    validate_labels(Labels([0.1], [0.5]), log)
    with pytest.raises(LogError, match="outside the log"):
        validate_labels(Labels([0.5], [1.5]), log)
    with pytest.raises(LogError, match="outside the log"):
        validate_labels(Labels([-0.1], [0.2]), log)
    with pytest.raises(LogError, match="ends before it starts"):
        Labels([0.5], [0.4])


def test_sidecar_beside_rosbag2_directory(tmp_path):
    bag = tmp_path / "bag1"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (bag / "bag1_0.mcap").write_bytes(b"")
    (tmp_path / "bag1.labels.csv").write_text("start,end\n1,2\n")
    assert labels_path_for(bag / "bag1_0.mcap") == bag / "bag1_0.labels.csv"
    assert read_labels(bag / "bag1_0.mcap").start.tolist() == [1.0]


def test_expand_log_paths(tmp_path):
    for name in ("b.mcap", "a.csv", "c.parquet", "a.labels.csv", "notes.txt", ".hidden.csv"):
        (tmp_path / name).write_text("x")
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x")
    (bag / "bag_0.mcap").write_text("x")
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "deep.csv").write_text("x")

    got = expand_log_paths([tmp_path])
    assert got == sorted([tmp_path / "a.csv", tmp_path / "b.mcap", tmp_path / "c.parquet",
                          bag / "bag_0.mcap"], key=str)
    assert expand_log_paths([bag]) == [bag / "bag_0.mcap"]
    assert expand_log_paths([str(tmp_path / "*.csv"), tmp_path / "a.csv"]) == [tmp_path / "a.csv"]
    assert expand_log_paths([str(tmp_path / "**" / "*.csv")]) == [tmp_path / "a.csv", sub / "deep.csv"]
    with pytest.raises(LogError, match="No such file: .*missing.mcap"):
        expand_log_paths([tmp_path / "missing.mcap"])
    with pytest.raises(LogError, match="No log file .* matches"):
        expand_log_paths([str(tmp_path / "*.bag")])
    with pytest.raises(LogError, match="not a log file"):
        expand_log_paths([tmp_path / "notes.txt"])
    with pytest.raises(LogError, match="labels sidecar"):
        expand_log_paths([tmp_path / "a.labels.csv"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(LogError, match="No log files"):
        expand_log_paths([empty])
    with pytest.raises(LogError, match="No log files given"):
        expand_log_paths([])
