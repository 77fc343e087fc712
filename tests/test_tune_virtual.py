"""`arcollide tune` on collision-free logs: virtual collisions injected, scored on simulated collisions.

The training logs are a few minutes of simulated collision-free motion with
header-only labels sidecars; tune injects virtual collisions into them
(:mod:`arcollide.tune.virtual`) and the detector it writes is scored on
collisions the simulator made (the closed loop reacting to the contact),
which tune never saw.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from arcollide.cli import main
from arcollide.detect import load_detector
from arcollide.errors import TuneError
from arcollide.friction import load_friction, write_friction
from arcollide.logs import JointLog, read_log, write_log
from arcollide.robot import load_robot
from arcollide.robot.dynamics import gravity_torque
from arcollide.sim import simulate_collision_log, write_simulated
from arcollide.tune import SearchSpace, TuneOptions, tune_files
from arcollide.tune.virtual import (
    FORCE_CAP_N,
    TORQUE_RANGE_N_M,
    default_count,
    draw_collisions,
    injected_tune_log,
    parse_count,
    plan_log,
    plan_training,
    share,
)
from tests.true_friction import true_steady_friction

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "configs" / "ar10.toml"
SPACE = ["--gains", "25,50", "--rate-filters", "0.01", "--standstill", "presliding",
         "--target-accel-thresholds", "0.5", "--holds", "0.3", "--gate-scopes", "arm", "--gate-modes", "soft",
         "--debounce", "1,3", "--rises", "0,1", "--margin", "2", "--max-candidates", "60"]
"""A small search; the safety margin 2 alone, since two minutes of training cannot show the rarer
collision-free peaks that an hour holds (tune warns): at 1.5 a wrist peak 0.4 % over its threshold alarmed once
in the held-out minute."""
TOLERANCE, REFRACTORY = 0.1, 0.2


def _run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return exc.value.code, out, err


def _bad(argv, capsys) -> str:
    code, out, err = _run(argv, capsys)
    assert code == 2, (out, err)
    lines = [l for l in err.strip().splitlines() if l]
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture(scope="session")
def freeset(tmp_path_factory, true_ar10):
    """2 min of collision-free training logs (header-only sidecars) and a held-out set of simulated
    collisions of 40-150 N plus a collision-free log, from one true arm; friction: its true steady-state curve."""
    root = tmp_path_factory.mktemp("tune_virtual")
    robot = true_ar10  # conftest: the simulator's default true AR10
    write_friction(root / "friction.toml", true_steady_friction(robot))
    train = [Path(write_simulated(simulate_collision_log(robot, duration=40.0, n_collisions=0, seed=301, index=i),
                                  root / "train", f"free_{i + 1:02d}", "mcap", labeled=True)) for i in range(3)]
    test = [Path(write_simulated(simulate_collision_log(robot, duration=20.0, n_collisions=3, seed=302, index=i,
                                                        force_range=(40.0, 150.0)),
                                 root / "test", f"collisions_{i + 1:02d}", "mcap", labeled=True)) for i in range(2)]
    test.append(Path(write_simulated(simulate_collision_log(robot, duration=20.0, n_collisions=0, seed=303, index=0),
                                     root / "test", "free_01", "mcap", labeled=True)))
    return {"root": root, "friction": root / "friction.toml", "train": train, "test": test}


@pytest.fixture(scope="session")
def tuned(freeset, tmp_path_factory):
    out = tmp_path_factory.mktemp("tuned_virtual") / "detector.toml"
    summary = out.with_suffix(".json")
    argv = ["tune", *freeset["train"], "--robot", ROBOT, "--friction", freeset["friction"], "--out", out,
            "--summary", summary, *sum((["--holdout", p] for p in freeset["test"]), []), *SPACE]
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in argv])
    assert exc.value.code == 0
    return out, json.loads(summary.read_text())


def test_collision_free_logs_alone_tune_a_detector_that_finds_simulated_collisions(tuned):
    out, summary = tuned
    virtual = summary["virtual"]
    assert virtual["reason"] == "no labeled collision among the training logs"
    assert virtual["planned"] == default_count(120.0) == 30 and virtual["requested"] is None
    assert virtual["injected"] == 27  # as many as fit: a 40 s log has room for nine (one per 4 s past 0.5 s)
    # held out: collisions the simulator made (the controller reacting), none of them virtual
    held = summary["selected"]["holdout"]
    bins = held["recall_by_peak_tau_ext"]
    big = [bins[b] for b in ("20-50", ">50")]
    assert sum(b["collisions"] for b in big) >= 4
    assert sum(b["detected"] for b in big) == sum(b["collisions"] for b in big)
    assert held["false_alarms"] == 0
    # the detector file says it was tuned on virtual collisions
    cfg = load_detector(out)
    assert cfg.provenance["virtual_collisions"]["injected"] == virtual["injected"]
    assert cfg.training["virtual"]["by_kind"] == virtual["by_kind"]
    assert cfg.training["training"]["collisions"] == virtual["injected"]


def test_no_velocity_error_gate_is_searched_on_virtual_collisions(tuned):
    _, summary = tuned
    assert summary["virtual"]["gates_not_searched"] == ["velocity_error"]
    assert "velocity_error" not in summary["search"]["space"]["gates"]
    assert all(row["candidate"]["gate"]["kind"] != "velocity_error" for row in summary["top"])


def test_text_output_says_it_tuned_on_virtual_collisions(freeset, tmp_path, capsys):
    code, out, err = _run(["tune", *freeset["train"], "--robot", ROBOT, "--friction", freeset["friction"],
                           "--out", tmp_path / "d.toml", "--detectors", "rate", "--gates", "none", "--gains", "25",
                           "--rate-filters", "0.01", "--standstill", "presliding", "--debounce", "1", "--rises", "0",
                           "--margin", "1.5"], capsys)
    assert code == 0, err
    line = next(l for l in out.splitlines() if l.startswith("virtual collisions"))
    assert "no labeled collision among the training logs" in line and ": 27 (" in line
    assert "velocity_error gates not searched" in line


def test_jobs_1_and_2_tune_on_the_same_virtual_collisions(freeset):
    space = SearchSpace(detectors=["rate", "rate+residual"], gains=[25.0], rate_filters_s=[0.01],
                        standstill=["presliding"], gates=["none", "target"], target_accel_thresholds=[0.5],
                        hold_s=[0.3], gate_scopes=["arm"], gate_modes=["hard"], debounce=[1], rise=[0.0],
                        margins=[1.5])
    results = [tune_files(freeset["train"], ROBOT, freeset["friction"], (), space,
                          TuneOptions(jobs=jobs, seed=3, progress=False, virtual=6)) for jobs in (1, 2)]
    a, b = (r.summary for r in results)
    assert a["virtual"] == b["virtual"] and a["virtual"]["injected"] == 6 and a["virtual"]["seed"] == 3
    assert a["selected"]["candidate"] == b["selected"]["candidate"]
    assert a["selected"]["thresholds"] == b["selected"]["thresholds"]
    assert a["selected"]["training_per_log"] == b["selected"]["training_per_log"]
    assert a["search"]["quiet_s"] == b["search"]["quiet_s"]


def _plan(paths, count, seed=0, labeled=None):
    return plan_training(paths, [True] * len(paths) if labeled is None else labeled, load_robot(ROBOT), count,
                         seed, 0.5, 0.5, TOLERANCE, REFRACTORY, True, "test")


def test_the_count_is_shared_over_the_collision_free_time(freeset):
    assert share(7, [40.0, 40.0, 40.0]) == [2, 3, 2] and share(4, [30.0, 10.0]) == [3, 1]
    plan = _plan(freeset["train"], 7)
    assert plan.doc["injected"] == 7 and plan.doc["requested"] == 7
    assert sorted(len(s.collisions) for s in plan.sources) == [2, 2, 3]
    for s in plan.sources:  # never overlapping, each with its lead and margin
        for a, b in zip(s.collisions[:-1], s.collisions[1:]):
            assert b.start - a.end >= 0.5 + 0.1
    # the same seed gives the same plan; another seed another one
    again = _plan(freeset["train"], 7)
    assert [c.start for s in again.sources for c in s.collisions] == [c.start for s in plan.sources
                                                                      for c in s.collisions]
    other = _plan(freeset["train"], 7, seed=1)
    assert [c.start for s in other.sources for c in s.collisions] != [c.start for s in plan.sources
                                                                      for c in s.collisions]


def test_contacts_are_scaled_to_their_drawn_peak_joint_torque(freeset):
    model = load_robot(ROBOT)
    log = read_log(freeset["train"][0], robot=model)
    specs, torques = draw_collisions(model, 8, seed=5)
    assert np.all((torques >= TORQUE_RANGE_N_M[0]) & (torques <= TORQUE_RANGE_N_M[1]))
    assert {s.kind for s in specs} == {"hard", "soft"} and {s.shape for s in specs if s.kind == "soft"} == {"push",
                                                                                                          "clamp"}
    placed = plan_log(log, model, specs, torques, seed=2)
    assert len(placed) == 8
    from arcollide.sim.virtual import inject

    _, labels = inject(log, model, placed)
    for c, torque, injected in zip(placed, torques, labels.extras["peak_tau_ext"]):
        assert c.peak_force <= FORCE_CAP_N
        # tau_ext is linear in the force: the injected peak is the drawn torque unless the force was capped
        want = torque if c.peak_force < FORCE_CAP_N else float(np.max(c.peak_tau_ext))
        assert injected == pytest.approx(want, rel=1e-9)
        assert injected <= torque * (1 + 1e-9)
    # one per slot: the k-th contact starts in the k-th eighth of the log after its first 0.5 s
    width = (log.t[-1] - log.t[0] - 0.5) / 8
    slots = [int((c.start - log.t[0] - 0.5) // width) for c in placed]
    assert slots == list(range(8))


def test_virtual_windows_are_left_out_of_the_quiet_time(freeset):
    from arcollide.tune.statistics import log_statistics
    from arcollide.tune.space import Candidate, GateChoice

    model = load_robot(ROBOT)
    friction = load_friction(freeset["friction"])
    plan = _plan(freeset["train"][:1], 4)
    source = plan.sources[0]
    tlog = injected_tune_log(source, plan.logs[0], model, friction)
    assert len(tlog.labels) == 4 and all(e["virtual"] for e in tlog.labels.extra)
    cand = Candidate(kind="rate", gain=25.0, rate_filter_s=0.01, standstill="deadband", gate=GateChoice(),
                     debounce=1, rise=0.0, margin=1.5)
    stats = log_statistics(tlog, [cand], TOLERANCE, 0.5, REFRACTORY)
    t = tlog.terms.t
    step = float(np.median(np.diff(t)))
    covered = sum(c.duration + TOLERANCE for c in source.collisions)
    assert stats.quiet_s == pytest.approx(t[-1] - t[0] - covered, abs=4 * len(source.collisions) * step)
    # outside the windows the injected log's torque is the recorded one; inside it is less tau_ext
    raw = read_log(source.path, robot=model)
    inside = np.zeros(t.size, dtype=bool)
    for c in source.collisions:  # on the log's own clock, where they were placed
        inside |= (raw.t >= c.start) & (raw.t <= c.end)
    assert np.array_equal(tlog.terms.tau_m[~inside], raw.reorder(model.joint_names).tau[~inside])
    assert np.abs(tlog.terms.tau_m[inside] - raw.reorder(model.joint_names).tau[inside]).max() > 1.0


def test_labeled_collisions_keep_their_windows_when_virtual_ones_are_added(freeset, tmp_path):
    log = tmp_path / "labeled.mcap"
    shutil.copy(freeset["test"][0], log)
    shutil.copy(freeset["test"][0].with_name("collisions_01.labels.csv"), tmp_path / "labeled.labels.csv")
    from arcollide.logs import read_labels

    labels = read_labels(log)
    plan = _plan([log], 2)
    assert plan.doc["injected"] == 2
    for c in plan.sources[0].collisions:
        for a, b in zip(labels.start, labels.end):
            # no virtual contact (nor its lead and margin) touches a label window widened as the quiet time is
            assert c.end + 0.5 < a - 1e-9 or c.start - 0.1 > b + TOLERANCE + REFRACTORY
    model = load_robot(ROBOT)
    tlog = injected_tune_log(plan.sources[0], plan.logs[0], model, load_friction(freeset["friction"]))
    assert len(tlog.labels) == len(labels) + 2
    assert sum(bool(e.get("virtual")) for e in tlog.labels.extra) == 2
    assert np.all(np.diff(tlog.labels.start) > 0)


def test_logs_without_sidecar_count_as_collision_free_only_with_virtual(freeset, tmp_path, capsys):
    bare = tmp_path / "bare.mcap"
    shutil.copy(freeset["train"][0], bare)
    base = ["tune", bare, "--robot", ROBOT, "--friction", freeset["friction"], "--out", tmp_path / "x.toml"]
    line = _bad(base, capsys)
    assert "no labeled log" in line and "--virtual N" in line and not (tmp_path / "x.toml").exists()
    plan = _plan([bare], 2, labeled=[False])
    assert plan.doc["unlabeled_logs_used"] == [str(bare)] and plan.doc["injected"] == 2


# -- bad input: exit 2, one line ------------------------------------------------


@pytest.mark.parametrize("value", ["0", "-3", "2.5", "many", "nan"])
def test_virtual_count_must_be_a_positive_integer(freeset, tmp_path, capsys, value):
    line = _bad(["tune", freeset["train"][0], "--robot", ROBOT, "--friction", freeset["friction"],
                 "--out", tmp_path / "x.toml", "--virtual", value], capsys)
    assert f"--virtual: '{value}' is not a positive integer" in line
    assert parse_count("12") == 12 and parse_count(" 3 ") == 3
    with pytest.raises(TuneError):
        parse_count(value)


def test_all_standstill_logs_are_refused(tmp_path, capsys, freeset):
    model = load_robot(ROBOT)
    paths = []
    for i in range(2):
        t = np.arange(0.0, 20.0, 1e-3)
        q = np.tile([0.1 * i, -0.5, 1.0, -0.5, 0.6, 0.0], (t.size, 1))
        zeros = np.zeros_like(q)
        path = tmp_path / f"still_{i}.csv"
        write_log(JointLog(t=t, q=q, dq=zeros, tau=gravity_torque(model, q), joint_names=model.joint_names,
                           dq_ref=zeros), path)
        path.with_name(f"still_{i}.labels.csv").write_text("start,end\n")
        paths.append(path)
    line = _bad(["tune", *paths, "--robot", ROBOT, "--friction", freeset["friction"], "--out", tmp_path / "x.toml"],
                capsys)
    assert "every training log is at standstill" in line and "still_0.csv" in line
    assert not (tmp_path / "x.toml").exists()


def test_logs_too_short_for_a_virtual_collision(freeset, tmp_path, capsys):
    model = load_robot(ROBOT)
    log = read_log(freeset["train"][0], robot=model)
    fastest = float(log.t[np.argmax(np.linalg.norm(log.dq_ref, axis=1))])
    keep = (log.t >= fastest - 1.5) & (log.t < fastest + 1.5)  # 3 s of motion
    short = tmp_path / "short.csv"
    write_log(JointLog(t=log.t[keep], q=log.q[keep], dq=log.dq[keep], tau=log.tau[keep], joint_names=log.joint_names,
                       dq_ref=log.dq_ref[keep], q_ref=log.q_ref[keep]), short)
    short.with_name("short.labels.csv").write_text("start,end\n")
    line = _bad(["tune", short, "--robot", ROBOT, "--friction", freeset["friction"], "--out", tmp_path / "x.toml"],
                capsys)
    assert "no room for a virtual collision" in line and "nothing to detect" in line


def test_only_velocity_error_gates_on_virtual_collisions(freeset, tmp_path, capsys):
    line = _bad(["tune", *freeset["train"], "--robot", ROBOT, "--friction", freeset["friction"],
                 "--out", tmp_path / "x.toml", "--gates", "velocity_error"], capsys)
    assert "velocity-error gate is not searched on virtual collisions" in line


def test_labels_that_nothing_detects_write_no_detector(freeset, tmp_path, capsys):
    """Label windows where the log holds no collision (a short window at a quiet moment): every candidate's
    thresholds sit above all of the log's collision-free signal, so none detects it; tune stops (exit 2)."""
    paths = []
    for i, src in enumerate(freeset["train"][:2]):
        log = tmp_path / f"mislabeled_{i}.mcap"
        shutil.copy(src, log)
        paths.append(log)
    model = load_robot(ROBOT)
    raw = read_log(paths[0], robot=model)
    speed = np.linalg.norm(raw.dq_ref, axis=1)
    still = np.flatnonzero((speed < 1e-6) & (raw.t > raw.t[0] + 2.0))
    t0 = float(raw.t[still[len(still) // 2]])
    paths[0].with_name("mislabeled_0.labels.csv").write_text(f"start,end\n{t0:.4f},{t0 + 0.01:.4f}\n")
    paths[1].with_name("mislabeled_1.labels.csv").write_text("start,end\n")
    out = tmp_path / "x.toml"
    line = _bad(["tune", *paths, "--robot", ROBOT, "--friction", freeset["friction"], "--out", out,
                 "--detectors", "rate,residual", "--gates", "none", "--gains", "25", "--rate-filters", "0.01",
                 "--standstill", "presliding", "--debounce", "1", "--rises", "0", "--margin", "1.5,2"], capsys)
    assert "no detector written" in line and "detects none of the 1 training collisions" in line
    assert not out.exists()


def test_tune_logs_without_any_collision_warns(freeset):
    """The in-memory entry point sets thresholds on collision-free logs alone (as the saturation tests
    use it) but says that nothing ranked the candidates; tune_files injects virtual collisions instead."""
    from arcollide.tune import format_summary, read_tune_log, tune_logs
    from arcollide.tune.run import NO_COLLISION

    model = load_robot(ROBOT)
    friction = load_friction(freeset["friction"])
    logs = [read_tune_log(freeset["train"][0], model, friction)]
    space = SearchSpace(detectors=["rate"], gains=[25.0], rate_filters_s=[0.01], standstill=["deadband"],
                        gates=["none"], debounce=[1], rise=[0.0], margins=[1.5])
    result = tune_logs(logs, space, options=TuneOptions(progress=False))
    assert NO_COLLISION in result.summary["warnings"] and result.summary["virtual"] is None
    assert f"warning: {NO_COLLISION}" in format_summary(result.summary)


def test_a_space_drawn_whole_still_gets_its_per_joint_choice(freeset, monkeypatch):
    """When the budget draws every gain and filter, the per-joint choice has no variant to add; it still
    composes the groups the drawn candidates form (the second pass is skipped, not the choice)."""
    import arcollide.tune.run as run
    from arcollide.tune import read_tune_log, tune_logs

    model = load_robot(ROBOT)
    friction = load_friction(freeset["friction"])
    logs = [read_tune_log(freeset["train"][0], model, friction)]
    calls = []
    real = run.compose_per_joint
    monkeypatch.setattr(run, "compose_per_joint", lambda stats, cands: calls.append(len(cands)) or real(stats, cands))
    space = SearchSpace(detectors=["rate"], gains=[25.0, 50.0], rate_filters_s=[0.01, 0.02], standstill=["deadband"],
                        deadbands=[0.0], gates=["none"], debounce=[1], rise=[0.0], margins=[1.5],
                        rate_estimates=["first_order"])
    result = tune_logs(logs, space, options=TuneOptions(progress=False))
    search = result.summary["search"]
    assert search["filter_variants_for_the_per_joint_choice"] == 0 and search["per_joint_seeds"] > 0
    assert calls == [4]  # the four drawn candidates, one group


RACE_SPACE = SearchSpace(detectors=["residual", "rate", "rate+residual"], gains=[25.0, 50.0],
                         rate_filters_s=[0.01, 0.02], standstill=["presliding"], gates=["none", "target"],
                         target_accel_thresholds=[0.5], hold_s=[0.3], gate_scopes=["arm"], gate_modes=["hard"],
                         debounce=[1, 3], rise=[0.0], margins=[1.5, 2.0], residual_filters_s=[0.0])


@pytest.fixture
def small_race(monkeypatch):
    """The race on the three training logs: one log in the first round, the best 8 kept (and the best 2 of
    each family and rate estimate, and the seeds)."""
    import arcollide.tune.race as race

    monkeypatch.setattr(race, "MIN_LOGS", 3)
    monkeypatch.setattr(race, "KEEP_LEAST", 8)
    monkeypatch.setattr(race, "KEEP_SHARE", 0.05)
    monkeypatch.setattr(race, "KEEP_PER_GROUP", 2)


def _race_and_full(freeset, jobs=1):
    return [tune_files(freeset["train"], ROBOT, freeset["friction"], (), RACE_SPACE,
                       TuneOptions(jobs=jobs, seed=4, progress=False, race=race)) for race in (True, False)]


def test_the_race_scores_the_candidates_it_keeps_exactly_as_the_full_search(freeset, small_race):
    raced, full = _race_and_full(freeset)
    race = raced.summary["search"]["race"]
    drawn = full.summary["search"]["candidates"] - full.summary["search"]["per_joint_filter_candidates"]
    assert race["candidates"] == drawn and race["kept"] < drawn / 2
    assert race["first_round_logs"] == [freeset["train"][0].name]
    assert full.summary["search"]["race"] is None
    by_candidate = {s.candidate: s for s in full.scores}
    kept = [s for s in raced.scores if not s.candidate.per_joint_filters]
    assert len(kept) == race["kept"]
    for s in kept:  # on all three logs: the same thresholds, detections, delays and leave-one-out alarms
        other = by_candidate[s.candidate]
        assert s.thresholds.equals(other.thresholds)
        assert (s.detected, s.collisions, s.loo_alarm_logs) == (other.detected, other.collisions, other.loo_alarm_logs)
        assert np.array_equal(s.delays_s, other.delays_s) and np.array_equal(s.peak_ratio, other.peak_ratio)
    # every family the full search reports in its ablation is there after the race
    def families(result):
        return [r["family"] for r in result.summary["ablation"] if "name" not in r]  # not the rate filter rows

    assert families(raced) == families(full) and len(families(full)) == 4


def test_the_race_gives_the_same_detector_with_jobs_1_and_2(freeset, small_race):
    a, b = (tune_files(freeset["train"], ROBOT, freeset["friction"], (), RACE_SPACE,
                       TuneOptions(jobs=jobs, seed=4, progress=False, race=True)) for jobs in (1, 2))
    assert a.summary["search"]["race"]["kept"] == b.summary["search"]["race"]["kept"]
    assert a.summary["selected"]["candidate"] == b.summary["selected"]["candidate"]
    assert a.summary["selected"]["thresholds"] == b.summary["selected"]["thresholds"]
    assert a.summary["selected"]["training_per_log"] == b.summary["selected"]["training_per_log"]


def test_race_on_the_command_line_says_what_it_kept(freeset, small_race, tmp_path, capsys):
    code, out, err = _run(["tune", *freeset["train"], "--robot", ROBOT, "--friction", freeset["friction"],
                           "--out", tmp_path / "d.toml", "--race", *SPACE], capsys)
    assert code == 0, err
    first = out.splitlines()[0]
    assert ", raced: all on 1 log, the best " in first and " on all in " in first


def test_race_with_too_few_logs_says_it_searched_in_one_round(freeset, tmp_path, capsys):
    code, out, err = _run(["tune", *freeset["train"], "--robot", ROBOT, "--friction", freeset["friction"],
                           "--out", tmp_path / "d.toml", "--race", "--json", *SPACE], capsys)
    assert code == 0, err
    summary = json.loads(out)
    assert summary["search"]["race"] is None
    assert "--race: every candidate was scored on every log (3 training logs, fewer than the 6 it needs)" in \
        summary["warnings"]
