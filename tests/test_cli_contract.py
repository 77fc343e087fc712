"""The user-error contract across commands: exit 2, one line, no partial output."""

from __future__ import annotations

import pytest

from arcollide.cli import main

from .conftest import CONFIGS, DATA


def _run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    out = capsys.readouterr()
    return exc.value.code, out.err


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["info", "x.mcap", "--effort", "amps"], "'--effort'"),
        (["info", "x.mcap", "--jobs", "-3"], "'--jobs'"),
        (["evaluate", "x.mcap", "--friction", "f", "--detector", "d", "--tolerance", "nan"], "not a finite number"),
        (["evaluate", "x.mcap", "--friction", "f", "--detector", "d", "--min-recall", "5"], "'--min-recall'"),
        (["fit-model", "x.mcap", "--robot", "r.toml", "--friction", "f", "--out", "m.toml", "--window", "inf"],
         "not a finite number"),
        (["tune"], "Missing argument"),
        (["no-such-command"], "No such command"),
    ],
)
def test_usage_errors_are_one_line(argv, fragment, capsys):
    code, err = _run(argv, capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert fragment in err


def test_unwritable_output_is_one_line_and_leaves_nothing(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    out = blocker / "friction.toml"  # parent is a file: cannot be created
    code, err = _run(["fit-friction", DATA / "sweep_joint_5.mcap", "--robot", CONFIGS / "ar10.toml", "--out", out],
                     capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert str(blocker) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_output_may_not_overwrite_an_input(tmp_path, capsys):
    log = tmp_path / "sweep.csv"
    from arcollide.logs import read_log, write_log

    write_log(read_log(DATA / "sweep_joint_5.mcap"), log)
    before = log.read_bytes()
    code, err = _run(["fit-friction", log, "--robot", CONFIGS / "ar10.toml", "--out", log], capsys)
    assert code == 2 and "overwrite" in err
    assert log.read_bytes() == before


def test_second_output_failing_leaves_neither(tmp_path, capsys):
    """fit-model writes the model and its summary together or not at all."""
    logs = sorted(DATA.glob("free_*.mcap")) + sorted(DATA.glob("collisions_*.mcap"))
    friction = tmp_path / "f.toml"
    code, err = _run(["fit-friction", *sorted(DATA.glob("sweep_joint_*.mcap")), "--robot", CONFIGS / "ar10.toml",
                      "--out", friction], capsys)
    assert code == 0, err
    summary_dir = tmp_path / "summary.json"
    summary_dir.mkdir()  # a directory where the summary file should go
    code, err = _run(["fit-model", *logs, "--robot", CONFIGS / "ar10.toml", "--friction", friction,
                      "--out", tmp_path / "m.toml", "--summary", summary_dir], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.toml").exists()


def test_version_names_the_compiled_kernels(capsys, monkeypatch):
    from arcollide import __version__, _compiled

    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"arcollide, version {__version__}"
    assert out[1].startswith("compiled kernels: _arcollide_rigid ")
    monkeypatch.setattr(_compiled, "recurrences", lambda: None)
    with pytest.raises(SystemExit):
        main(["--version"])
    assert "_arcollide_recurrences not built (its numpy formulation runs)" in capsys.readouterr().out
