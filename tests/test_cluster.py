"""--scheduler (dask.distributed) and fsspec URLs: the same results as in this process, and the faults.

One LocalCluster of two worker processes serves the module (a few seconds to
start); the CLI joins it by address, as it would join a cluster of many
hosts. The logs are tiny simulated ones.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")
fsspec = pytest.importorskip("fsspec")

from arcollide.cli import main  # noqa: E402
from arcollide.friction import write_friction  # noqa: E402
from arcollide.robot import load_robot  # noqa: E402
from arcollide.sim import simulate_collision_log, write_simulated  # noqa: E402
from tests.true_friction import true_steady_friction  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "ar10.toml"
# a small space with every family, two debounce values (the candidate blocks then
# differ in their window lead-ins) and more signal keys than blocks
SPACE = ["--gains", "25,50", "--rate-filters", "0.02", "--standstill", "deadband",
         "--velocity-error-thresholds", "0.01", "--target-accel-thresholds", "0.05",
         "--holds", "0.3", "--debounce", "1,3", "--rises", "0,1", "--max-candidates", "60"]


def _run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return exc.value.code, out, err


@pytest.fixture(scope="module")
def logs(tmp_path_factory, true_ar10):
    """Two short collision logs (one MCAP, one Parquet) and a collision-free one, labelled."""
    root = tmp_path_factory.mktemp("cluster_logs")
    robot = true_ar10  # conftest: the simulator's default true AR10
    write_friction(root / "friction.toml", true_steady_friction(robot))
    d = root / "logs"
    paths = []
    for i, fmt in enumerate(("mcap", "parquet")):
        sim = simulate_collision_log(robot, duration=10.0, n_collisions=2, seed=11, index=i,
                                     force_range=(40.0, 150.0))
        paths.append(write_simulated(sim, d, f"collisions_{i + 1:02d}", fmt, labeled=True))
    sim = simulate_collision_log(robot, duration=6.0, n_collisions=0, seed=12, index=0)
    paths.append(write_simulated(sim, d, "free_01", "mcap", labeled=True))
    return {"root": root, "dir": d, "paths": [Path(p) for p in paths], "friction": root / "friction.toml"}


@pytest.fixture(scope="module")
def cluster():
    from arcollide._cluster import Cluster

    with Cluster("local", workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def tuned_here(logs, tmp_path_factory):
    """A detector tuned in this process and its --json summary (the reference of the cluster runs)."""
    out = tmp_path_factory.mktemp("tuned") / "detector.toml"
    argv = ["tune", *logs["paths"], "--robot", ROBOT, "--friction", logs["friction"], "--out", out, "--json", *SPACE]
    capture = pytest.MonkeyPatch()
    buffer = io.StringIO()
    capture.setattr(sys, "stdout", buffer)
    try:
        with pytest.raises(SystemExit) as exc:
            main([str(a) for a in argv])
    finally:
        capture.undo()
    assert exc.value.code == 0
    return out, buffer.getvalue()


@pytest.fixture(scope="module")
def detector(tuned_here):
    return tuned_here[0]


def _url(path: Path) -> str:
    return "file://" + str(path)


def _strip_paths(doc):
    """The evaluate document without the log names (a URL there, a path here)."""
    doc = json.loads(json.dumps(doc))
    for entry in doc["logs"]:
        entry["path"] = Path(entry["path"].removeprefix("file://")).name
    return doc


def _selected(text: str) -> dict:
    doc = json.loads(text)
    sel = doc["selected"]
    return {k: sel[k] for k in ("candidate", "thresholds", "closed_factor", "training", "cross_validation")}


def test_tune_on_a_cluster_with_file_urls_writes_the_same_detector(logs, cluster, tuned_here, tmp_path, capsys):
    from arcollide.detect import load_detector

    detector, ref_text = tuned_here
    out_url = _url(tmp_path / "out" / "detector.toml")
    code, text, err = _run(["tune", _url(logs["dir"]) + "/*.*", "--robot", _url(ROBOT),
                            "--friction", _url(logs["friction"]), "--out", out_url, "--json",
                            "--scheduler", cluster.scheduler_address, *SPACE], capsys)
    assert code == 0, err
    assert _selected(text) == _selected(ref_text)
    got, ref = load_detector(tmp_path / "out" / "detector.toml"), load_detector(detector)
    assert got.thresholds == ref.thresholds and got.gate == ref.gate and got.kind == ref.kind
    assert [e["path"] for e in json.loads(text)["inputs"]["logs"]] == [_url(p) for p in sorted(logs["paths"])]
    assert not list((tmp_path / "out").glob(".*"))  # no temporary file left beside the output


def test_evaluate_on_a_cluster_with_file_urls_gives_the_same_json(logs, cluster, detector, capsys):
    common = ["--robot", ROBOT, "--friction", logs["friction"], "--detector", detector, "--json"]
    code, ref, err = _run(["evaluate", *logs["paths"], *common], capsys)
    assert code == 0, err
    code, got, err = _run(["evaluate", _url(logs["dir"]), *common, "--scheduler", cluster.scheduler_address],
                          capsys)
    assert code == 0, err
    assert _strip_paths(json.loads(got)) == _strip_paths(json.loads(ref))
    assert json.loads(got)["totals"]["collisions"] == 4


def test_memory_urls_on_a_threaded_cluster(logs, detector):
    """memory:// lives in one process: a LocalCluster of threads shares it."""
    from arcollide._parallel import using_scheduler
    from arcollide.detect.run import evaluate_outcomes, run_files
    from arcollide.logs import expand_log_paths
    from arcollide.tune import SearchSpace, TuneOptions, tune_files

    fs = fsspec.filesystem("memory")
    for p in logs["dir"].iterdir():
        fs.pipe(f"/cluster-test/{p.name}", p.read_bytes())
    fs.pipe("/cluster-test/friction.toml", logs["friction"].read_bytes())
    urls = expand_log_paths(["memory://cluster-test/"])
    assert sorted(u.name for u in urls) == sorted(p.name for p in logs["paths"])
    space = SearchSpace(gains=[50.0], rate_filters_s=[0.02], standstill=["deadband"], gates=["none", "target"],
                        target_accel_thresholds=[0.05], hold_s=[0.3], debounce=[1, 3], rise=[0.0])
    opts = TuneOptions(max_candidates=30, progress=False)
    ref = tune_files(logs["paths"], ROBOT, logs["friction"], space=space, options=opts)
    with using_scheduler("local", 2, processes=False):
        got = tune_files(urls, ROBOT, "memory://cluster-test/friction.toml", space=space,
                         options=TuneOptions(max_candidates=30, progress=False, candidate_blocks=3))
        outcomes = run_files(urls, ROBOT, "memory://cluster-test/friction.toml", detector, evaluate=True)
    assert got.config.thresholds == ref.config.thresholds
    assert got.summary["selected"]["training"] == ref.summary["selected"]["training"]
    local = run_files(logs["paths"], ROBOT, logs["friction"], detector, evaluate=True)
    assert _strip_paths(evaluate_outcomes(outcomes).as_dict()) == _strip_paths(evaluate_outcomes(local).as_dict())
    fs.rm("/cluster-test", recursive=True)


@pytest.mark.parametrize("where", ["here", "cluster"])
def test_an_unreadable_log_fails_alone_with_exit_2(logs, cluster, detector, tmp_path, capsys, where):
    bad = tmp_path / "broken.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 200)  # the magic, then no footer: a recording cut off
    shutil.copy(logs["dir"] / "collisions_01.labels.csv", tmp_path / "broken.labels.csv")
    extra = ["--scheduler", cluster.scheduler_address] if where == "cluster" else []
    common = ["--robot", ROBOT, "--friction", logs["friction"], "--detector", detector, *extra]
    code, out, err = _run(["evaluate", *logs["paths"], bad, *common], capsys)
    assert code == 2
    assert "TOTAL" in out and "collisions_02" in out and "free_01" in out  # the others are reported
    lines = [line for line in err.splitlines() if line.startswith("arcollide: error:")]
    assert any(str(bad) in line and "truncated" in line for line in lines)
    assert lines[-1] == "arcollide: error: 1 of 4 log(s) failed (listed above)"
    code, out, err = _run(["detect", *logs["paths"], bad, *common, "--json"], capsys)
    assert code == 2
    doc = json.loads(out)
    assert [Path(e["path"]).name for e in doc["logs"]] == [p.name for p in sorted(logs["paths"])]
    assert doc["failed"][0]["path"] == str(bad) and "truncated" in doc["failed"][0]["error"]


def test_a_worker_killed_mid_run_gives_the_same_result(logs, cluster, detector, tmp_path, capsys):
    """The first task to start kills its worker process: the scheduler runs it again elsewhere."""
    from distributed.diagnostics.plugin import WorkerPlugin

    marker = tmp_path / "killed"

    class KillOnce(WorkerPlugin):
        def transition(self, key, start, finish, **kwargs):
            if finish == "executing" and not marker.exists():
                marker.write_text(str(os.getpid()))
                os._exit(1)

    common = ["--robot", ROBOT, "--friction", logs["friction"], "--detector", detector, "--json"]
    code, ref, err = _run(["evaluate", *logs["paths"], *common], capsys)
    assert code == 0, err
    cluster.client.register_plugin(KillOnce(), name="kill-once")
    try:
        code, got, err = _run(["evaluate", *logs["paths"], *common, "--scheduler", cluster.scheduler_address],
                              capsys)
    finally:
        cluster.client.unregister_worker_plugin("kill-once")
    assert marker.exists()  # a worker did die
    assert code == 0, err
    assert json.loads(got) == json.loads(ref)


def test_blocks_merge_to_the_statistics_of_the_whole_candidate_list(logs):
    """Every block cut gives the quiet maxima, detections and scores of one unsplit pass."""
    from arcollide.friction import load_friction
    from arcollide.tune.blocks import candidate_blocks, merge_statistics
    from arcollide.tune.data import read_tune_log
    from arcollide.tune.scoring import score_candidates
    from arcollide.tune.statistics import log_statistics
    from arcollide.tune.space import SearchSpace, enumerate_candidates

    model, friction = load_robot(ROBOT), load_friction(logs["friction"])
    tlogs = [read_tune_log(p, model, friction) for p in logs["paths"]]
    space = SearchSpace(gains=[25.0, 50.0], rate_filters_s=[0.02], standstill=["deadband"], debounce=[1, 3, 5],
                        hold_s=[0.3], velocity_error_thresholds=[0.01], target_accel_thresholds=[0.05])
    candidates = enumerate_candidates(space, 80, 0)
    whole = [log_statistics(t, candidates, 0.1, 0.5, 0.2) for t in tlogs]
    ref = score_candidates(whole, candidates)
    for n in (2, 3, 7):
        ranges = candidate_blocks(candidates, n)
        assert ranges[0][0] == 0 and ranges[-1][1] == len(candidates) and len(ranges) > 1
        assert all(a < b for a, b in ranges) and all(r[1] == s[0] for r, s in zip(ranges, ranges[1:]))
        merged = [merge_statistics([(a, log_statistics(t, candidates[a:b], 0.1, 0.5, 0.2)) for a, b in ranges])
                  for t in tlogs]
        for m, w in zip(merged, whole):
            assert len(m.quiet_max) == len(w.quiet_max) == len(candidates)
            for got_levels, want_levels in zip(m.quiet_max, w.quiet_max):
                assert got_levels.equals(want_levels)
            np.testing.assert_array_equal(m.window_t, w.window_t)
        got = score_candidates(merged, candidates)
        assert [s.index for s in got] == [s.index for s in ref]
        for g, r in zip(got, ref):
            assert (g.detected, g.collisions, g.loo_alarm_logs) == (r.detected, r.collisions, r.loo_alarm_logs)
            np.testing.assert_array_equal(g.delays_s, r.delays_s)
            # to rounding: ranks, counts and delays are what the search decides on, checked exactly above
            np.testing.assert_allclose(g.peak_ratio, r.peak_ratio, rtol=1e-12)


def test_two_passes_sharing_signals_merge_to_one_pass(logs):
    """The per-joint choice's second pass shares signal settings with the first and reads back less far
    (debounce 1): the merge keeps the copy with the full lead-in, so every window signal, quiet maximum
    and score is that of one pass over both lists."""
    import dataclasses

    from arcollide.friction import load_friction
    from arcollide.tune.blocks import merge_statistics
    from arcollide.tune.data import read_tune_log
    from arcollide.tune.scoring import score_candidates
    from arcollide.tune.space import SearchSpace, enumerate_candidates
    from arcollide.tune.statistics import log_statistics

    model, friction = load_robot(ROBOT), load_friction(logs["friction"])
    tlog = read_tune_log(logs["paths"][0], model, friction)
    space = SearchSpace(gains=[50.0], rate_filters_s=[0.02], standstill=["deadband"], debounce=[5], gates=["none"])
    first = enumerate_candidates(space, 20, 0)
    second = [dataclasses.replace(c, debounce=1, margin=1.7) for c in first[:6]]
    assert not set(first) & set(second) and {c.signals for c in second} <= {c.signals for c in first}
    whole = log_statistics(tlog, first + second, 0.1, 0.5, 0.2)
    merged = merge_statistics([(0, log_statistics(tlog, first, 0.1, 0.5, 0.2)),
                               (len(first), log_statistics(tlog, second, 0.1, 0.5, 0.2))])
    assert whole.window_signals.keys() == merged.window_signals.keys()
    for key, per_crit in whole.window_signals.items():
        for crit, values in per_crit.items():
            np.testing.assert_array_equal(merged.window_signals[key][crit], values)
    assert all(a.equals(b) for a, b in zip(merged.quiet_max, whole.quiet_max))
    got, ref = (score_candidates([st], first + second) for st in (merged, whole))
    assert [(s.index, s.detected) for s in got] == [(s.index, s.detected) for s in ref]
    for g, r in zip(got, ref):
        np.testing.assert_array_equal(g.delays_s, r.delays_s)


def test_blocks_are_cut_only_where_the_signal_changes():
    from types import SimpleNamespace

    from arcollide.tune.blocks import candidate_blocks

    keys = ["a"] * 5 + ["b"] * 1 + ["c"] * 4 + ["d"] * 2
    cands = [SimpleNamespace(signals=k) for k in keys]
    assert candidate_blocks(cands, 1) == [(0, 12)]
    assert candidate_blocks(cands, 2) == [(0, 6), (6, 12)]
    assert candidate_blocks(cands, 3) == [(0, 5), (5, 10), (10, 12)]
    assert candidate_blocks(cands, 10) == [(0, 5), (5, 6), (6, 10), (10, 12)]  # no more than the signal keys
    assert candidate_blocks([], 3) == []


def test_url_outputs_appear_only_complete():
    from arcollide._fileio import atomic_path

    fs = fsspec.filesystem("memory")
    with pytest.raises(RuntimeError):
        with atomic_path("memory://out-test/result.toml") as tmp:
            tmp.write_text("half")
            raise RuntimeError("the writer fails")
    assert not fs.exists("/out-test/result.toml")
    with atomic_path("memory://out-test/result.toml") as tmp:
        tmp.write_text("whole")
    assert fs.cat("/out-test/result.toml") == b"whole"
    fs.rm("/out-test", recursive=True)


def test_url_log_lists(logs):
    from arcollide.errors import LogError
    from arcollide.logs import expand_log_paths

    names = sorted(p.name for p in logs["paths"])
    assert [p.name for p in expand_log_paths([_url(logs["dir"])])] == names
    assert [p.name for p in expand_log_paths([_url(logs["dir"]) + "/*.mcap"])] == [n for n in names
                                                                                    if n.endswith(".mcap")]
    with pytest.raises(LogError, match="No such file: file://"):
        expand_log_paths([_url(logs["dir"] / "missing.mcap")])
    with pytest.raises(LogError, match="No log file"):
        expand_log_paths([_url(logs["dir"]) + "/*.bag"])


def test_a_scheduler_that_is_not_there_is_one_line_exit_2(logs, detector, capsys, monkeypatch):
    import arcollide._cluster

    monkeypatch.setattr(arcollide._cluster, "CONNECT_TIMEOUT_S", 1.0)
    code, out, err = _run(["detect", logs["paths"][0], "--robot", ROBOT, "--friction", logs["friction"],
                           "--detector", detector, "--scheduler", "tcp://127.0.0.1:1"], capsys)
    assert code == 2
    assert err.startswith("arcollide: error: --scheduler tcp://127.0.0.1:1: cannot connect")
    assert len(err.strip().splitlines()) == 1


def test_help_does_not_import_dask():
    code = ("import sys\nfrom arcollide.cli import main\n"
            "try:\n    main(['tune', '--help'])\nexcept SystemExit:\n    pass\n"
            "assert not any(m.split('.')[0] in ('dask', 'distributed', 'fsspec') for m in sys.modules), "
            "sorted(m for m in sys.modules if m.startswith(('dask', 'distributed', 'fsspec')))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr


def test_fit_model_on_a_cluster_gives_the_same_model(logs, cluster, tmp_path, capsys):
    """The equations built per window batch on the workers are those of one pass per log."""
    common = [*logs["paths"], "--robot", ROBOT, "--friction", logs["friction"], "--json"]
    code, ref, err = _run(["fit-model", *common, "--out", tmp_path / "ref.toml"], capsys)
    assert code == 0, err
    code, got, err = _run(["fit-model", *common, "--out", tmp_path / "got.toml",
                           "--scheduler", cluster.scheduler_address], capsys)
    assert code == 0, err
    ref_doc, got_doc = json.loads(ref), json.loads(got)
    ref_doc.pop("model_file"), got_doc.pop("model_file")
    assert got_doc == ref_doc


def test_report_data_pass_on_a_cluster_to_a_url_directory(logs, cluster, detector, capsys):
    fs = fsspec.filesystem("memory")
    code, out, err = _run(["report", logs["paths"][0], "--robot", ROBOT, "--friction", logs["friction"],
                           "--detector", detector, "--out", "memory://report-test/day1", "--format", "png",
                           "--max-zooms", "0", "--json", "--scheduler", cluster.scheduler_address], capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["out"] == "memory://report-test/day1" and doc["png"]
    for url in doc["png"]:
        assert fs.cat(url.removeprefix("memory://")).startswith(b"\x89PNG")
    manifest = json.loads(fs.cat("/report-test/day1/report.json"))
    assert manifest["png"] == doc["png"]
    fs.rm("/report-test", recursive=True)


def test_library_callers_still_get_the_error_of_an_unreadable_log(logs, detector, tmp_path):
    """Only the commands keep going: run_files raises the log's own error unless asked not to."""
    from arcollide.detect.run import run_files
    from arcollide.errors import LogError

    bad = tmp_path / "broken.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(LogError, match="not an MCAP file"):
        run_files([*logs["paths"], bad], ROBOT, logs["friction"], detector, evaluate=True)
    outcomes = run_files([*logs["paths"], bad], ROBOT, logs["friction"], detector, evaluate=True, keep_going=True)
    assert [o.error is None for o in outcomes] == [True, True, True, False]
    assert isinstance(outcomes[-1].exception, LogError)


def test_tune_on_virtual_collisions_on_a_cluster_matches_this_process(logs, cluster, tmp_path, capsys):
    """Logs behind file:// URLs and virtual collisions added to the labelled ones: the workers inject the
    planned virtual collisions themselves."""
    paths = logs["paths"]
    common = ["--robot", ROBOT, "--friction", logs["friction"], "--virtual", "4", "--json", *SPACE]
    code, here, err = _run(["tune", *paths, "--out", tmp_path / "here.toml", *common], capsys)
    assert code == 0, err
    code, there, err = _run(["tune", *map(_url, paths), "--out", _url(tmp_path / "there.toml"),
                             "--scheduler", cluster.scheduler_address, *common], capsys)
    assert code == 0, err
    assert json.loads(there)["virtual"]["injected"] == json.loads(here)["virtual"]["injected"] > 0
    assert _selected(there) == _selected(here)


def _group_value(x):
    return np.full(1000, float(x))


def _keys_held(value, _x):
    from distributed import get_worker

    return len(get_worker().data)


def test_grouped_map_releases_each_result_once_collected():
    # a collected result left on its worker (a log's statistics) piled up with every log until the
    # workers paused at their memory limit (8 hours of logs: "No valid workers found")
    from arcollide._cluster import Cluster

    with Cluster("local", workers=1, processes=False) as cluster:
        out = cluster.grouped_map(_group_value, list(range(40)), _keys_held, [[0, 1, 2]] * 40)
    held = [n for xs in out for n in xs]
    assert len(held) == 120
    assert max(held) <= 20  # what is in flight (a few groups and their tasks), not the 120 done


def _load_square(s):
    return s * s


def _work_plus(v, x):
    return v + x


def _grouped_map_killing_at_first_work(cluster, marker, shared_in_task):
    from distributed.diagnostics.plugin import WorkerPlugin

    class KillAtFirstWork(WorkerPlugin):
        def transition(self, key, start, finish, **kwargs):
            if finish == "executing" and "_work_plus" in str(key) and not marker.exists():
                marker.write_text(str(os.getpid()))
                os._exit(1)

    cluster.client.register_plugin(KillAtFirstWork(), name="kill-at-first-work")
    try:
        return cluster.grouped_map(_load_square, [2, 3, 4], _work_plus, [[1, 2]] * 3, shared_in_task=shared_in_task)
    finally:
        cluster.client.unregister_worker_plugin("kill-at-first-work")
        assert marker.exists()


def test_grouped_map_runs_a_load_again_when_its_worker_dies_after_it(cluster, tmp_path):
    # the first work task kills its worker: the group's load, done on that worker, is lost with it
    # and must run again from its input (tune's is a path: it rides in the task, not scattered once)
    out = _grouped_map_killing_at_first_work(cluster, tmp_path / "killed", shared_in_task=True)
    assert out == [[5, 6], [10, 11], [17, 18]]


def test_a_scattered_input_lost_with_its_worker_is_one_cluster_error(cluster, tmp_path):
    # a scattered input (fit-model's logs in memory) lives on one worker: nothing can make it again
    from arcollide._cluster import ClusterError

    with pytest.raises(ClusterError, match=r"^--scheduler local: the cluster lost a task's input or result, most "
                                           r"likely with a worker that died \([^\n]*\)$"):
        _grouped_map_killing_at_first_work(cluster, tmp_path / "killed", shared_in_task=False)


def _kill_own_worker(_):
    os._exit(1)


def test_a_task_that_kills_every_worker_is_one_cluster_error(cluster):
    # dask gives up on the task after its allowed failures (KilledWorker): one line, not a traceback
    from arcollide._cluster import ClusterError

    with pytest.raises(ClusterError, match=r"^--scheduler local: every worker that ran .*_kill_own_worker.* died"):
        cluster.map(_kill_own_worker, [0])
    assert cluster.client.submit(_load_square, 3).result() == 9  # the nannies brought the workers back


def test_an_input_no_worker_takes_is_one_cluster_error(monkeypatch):
    # a group input not in its task is scattered; with every worker paused at its memory limit dask
    # times out ("No valid workers found"): one line naming the scheduler, not dask's traceback
    from arcollide._cluster import Cluster, ClusterError

    with Cluster("local", workers=1, processes=False) as cluster:
        def paused(*args, **kwargs):
            raise TimeoutError("No valid workers found")

        monkeypatch.setattr(cluster.client, "scatter", paused)
        with pytest.raises(ClusterError, match=r"^--scheduler local: no worker took an input \(No valid workers"):
            cluster.grouped_map(_load_square, [3], _work_plus, [[1]])
        assert cluster.grouped_map(_load_square, [3], _work_plus, [[1]], shared_in_task=True) == [[10]]  # no scatter


def _executing_seen_by_scheduler(cluster) -> int:
    info = cluster.client.sync(cluster.client.scheduler.identity, n_workers=-1)
    return sum(w.get("metrics", {}).get("task_counts", {}).get("executing", 0) for w in info["workers"].values())


def _slow_square(x):
    time.sleep(3.0)  # several stall times (the test's), and its confirmation
    return x * x


def test_a_run_stalled_on_paused_workers_is_one_cluster_error(monkeypatch):
    # every worker paused at its memory limit: dask would wait for ever (and a CI job with it)
    import dask
    from distributed.core import Status

    from arcollide import _cluster
    from arcollide._cluster import Cluster, ClusterError

    monkeypatch.setattr(_cluster, "STALL_S", 1.0)
    monkeypatch.setattr(_cluster, "STALL_CONFIRM_S", 0.3)
    monkeypatch.setattr(_cluster, "STALL_POLL_S", 0.05)
    # the worker's own memory monitor would resume it at once (it is nowhere near its limit)
    with dask.config.set({"distributed.worker.memory.pause": False}), \
            Cluster("local", workers=1, processes=False) as cluster:
        worker = next(iter(cluster._local.workers.values()))
        worker.status = Status.paused
        got: dict = {}

        def run():
            try:
                got["out"] = cluster.grouped_map(_load_square, [2, 3], _work_plus, [[1]] * 2, shared_in_task=True)
            except ClusterError as exc:
                got["error"] = str(exc)

        # in a thread, so that a watch that never fires fails this test instead of hanging it
        caller = threading.Thread(target=run, daemon=True)
        caller.start()
        caller.join(30.0)
        stuck = caller.is_alive()
        worker.status = Status.running
        caller.join()
        assert not stuck, "the stalled run was not stopped"
        assert got.get("error") == ("--scheduler local: no task finished in 1 s and every worker is paused at "
                                    "its memory limit with nothing running; the run stopped")
        # a worker paused while it runs a task longer than the stall time is no stall: it finishes it
        caller = threading.Thread(target=lambda: got.update(slow=cluster.map(_slow_square, [7])), daemon=True)
        caller.start()
        # pause only once the scheduler knows the task runs (its count comes with the worker's
        # heartbeat, late on a loaded machine): the test is then about the watch, not the heartbeat
        deadline = time.monotonic() + 30.0  # bounded: a task that never starts fails below, not hangs here
        while _executing_seen_by_scheduler(cluster) < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        worker.status = Status.paused
        caller.join(30.0)
        worker.status = Status.running
        caller.join()
        assert got.get("slow") == [49]
        assert cluster.map(_load_square, [2, 3]) == [4, 9]
