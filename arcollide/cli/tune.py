"""``arcollide tune``: observer gains, filters, gate and thresholds from labeled logs."""

from __future__ import annotations

import contextlib
import shlex
import sys

import click

from arcollide._defaults import SATURATION_HOLD_S, SATURATION_MARGIN
from arcollide._serialize import to_json
from arcollide.cli.types import FINITE_FLOAT, JOBS, robot_option, scheduler_option


@click.command("tune")
@click.argument("logs", nargs=-1, required=True)
@robot_option()
@click.option("--friction", "friction_path", required=True, type=click.Path(dir_okay=False),
              help="Friction TOML (from fit-friction).")
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="Detector TOML to write.")
@click.option("--holdout", "holdout", multiple=True,
              help="Held-out labeled logs (files, directories or globs; repeatable): scored, never tuned on.")
@click.option("--detectors", default="torque,residual,rate,rate+residual", show_default=True,
              help="Detector kinds searched. rate+residual is the rate (gated, rising) plus the residual "
                   "as an ungated constant backstop for slow pushes; with rate also searched, each drawn "
                   "rate candidate is scored with and without it.")
@click.option("--gates", default="none,velocity_error,target", show_default=True, help="Gate kinds searched.")
@click.option("--gains", default="25,50,100", show_default=True, help="Observer gains K_O searched [1/s].")
@click.option("--rate-filters", default="0.01,0.02,0.05,0.1", show_default=True,
              help="Rate low-pass time constants T searched [s].")
@click.option("--rate-estimates", default="first_order,second_order", show_default=True,
              help="Rate low-passes searched: first_order 1/(1+sT) and/or second_order 1/(1+sT)^2 (critically "
                   "damped: band-limited, for a real arm's velocity noise).")
@click.option("--residual-filters", default="0,0.02,0.1", show_default=True,
              help="Low-passes 1/(1+sT_r) of the residual criterion searched [s] (0: the residual itself); a "
                   "real arm's velocity noise enters the residual about K x inertia times over.")
@click.option("--per-joint-rate-filters/--one-rate-filter", default=True, show_default=True,
              help="Also choose the gain and rate filter per joint among --gains and --rate-filters for the best "
                   "drawn candidates of each kind (each joint the one whose threshold detects the most training "
                   "collisions on it), or keep one K and T for every joint.")
@click.option("--standstill", default="presliding,deadband", show_default=True,
              help="Standstill friction settings searched (velocity, deadband, target, presliding, stiction; "
                   "presliding distances are estimated from the training logs; stiction is presliding whose "
                   "friction takes up the applied torque while the joint sticks).")
@click.option("--deadbands", default="auto,0.03", show_default=True,
              help="Friction deadbands searched for the deadband/target settings [rad/s]; "
                   "'auto' = 3 x the log's velocity resolution.")
@click.option("--velocity-error-thresholds", default="0.01,0.02,0.05", show_default=True,
              help="Velocity-error gate thresholds [rad/s].")
@click.option("--target-accel-thresholds", default="0.05,0.5", show_default=True,
              help="Target gate acceleration thresholds [rad/s^2].")
@click.option("--holds", default="0.05,0.15,0.3", show_default=True, help="Gate hold times [s].")
@click.option("--gate-scopes", default="arm,joint", show_default=True,
              help="Gate scopes searched: arm (any joint's condition suppresses every joint) and/or joint "
                   "(each joint's own condition suppresses that joint only).")
@click.option("--gate-modes", default="hard,soft", show_default=True,
              help="Gate modes searched: hard (a closed gate suppresses its criteria) and/or soft (while closed, "
                   "their thresholds rise to cover the closed quiet time instead, so a collision far above "
                   "anything a start or stop shows still fires).")
@click.option("--debounce", default="1,3", show_default=True, help="Debounce values [samples].")
@click.option("--rises", default="0,1", show_default=True,
              help="Threshold rise c: threshold(t) = base (1 + c a(t)), a the largest target acceleration over "
                   "the joints, held 0.1 s [1/(rad/s^2)]; 0 = constant.")
@click.option("--margin", default="1.2,1.5,2", show_default=True,
              help="Safety margin(s) >= 1 on the largest quiet-time signal (comma-separated to search).")
@click.option("--watch-all-joints", is_flag=True,
              help="Keep a threshold on every joint; by default a joint's criterion that no training collision "
                   "reaches is switched off (inf): it could only raise false alarms.")
@click.option("--max-candidates", type=int, default=1000, show_default=True,
              help="Candidate budget (families share it equally).")
@click.option("--race", is_flag=True,
              help="Race the candidates (6 training logs or more): every one scored on a third of the logs, the "
                   "best tenth and the best of each family on all. Faster; it may miss the detector the full search "
                   "finds (docs/method.md, Tuning: the search in two rounds).")
@click.option("--tolerance", type=FINITE_FLOAT, default=0.1, show_default=True,
              help="An event matches a label when start <= t <= end + tolerance [s].")
@click.option("--refractory", type=FINITE_FLOAT, default=0.2, show_default=True,
              help="Crossings closer than this merge into one event [s].")
@click.option("--settle", type=FINITE_FLOAT, default=0.5, show_default=True,
              help="Start-up time of each log without alarms (observer at rest, arm settling) [s].")
@click.option("--saturation-margin", type=FINITE_FLOAT, default=SATURATION_MARGIN, show_default=True,
              help="A drive is at its torque limit where |tau| >= (1 - margin) x the robot model's effort limit; "
                   "while any is, every criterion is suppressed and no threshold is set.")
@click.option("--saturation-hold", type=FINITE_FLOAT, default=SATURATION_HOLD_S, show_default=True,
              help="Time after a drive leaves its limit during which the criteria stay suppressed [s].")
@click.option("--virtual", "virtual", default=None, metavar="N",
              help="Inject N virtual collisions in all into the collision-free time of the training logs "
                   "(shared in proportion to it) and tune on them too; logs without a labels sidecar then count "
                   "as collision-free. Without it, tune does so by default (2 per minute of log, at least 30) only "
                   "when no training log labels a collision. Velocity-error gates are not searched on virtual "
                   "collisions.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the candidate sampling and of the virtual collisions.")
@click.option("--time-base", type=click.Choice(["stamps", "nominal", "auto"]), default="auto", show_default=True,
              help="Times the observer steps on, written to the detector (detect and evaluate then use it): "
                   "the log's stamps; the nominal period; or auto: nominal where the samples are uniform and "
                   "only the stamps jitter or run late (see info), else the stamps.")
@click.option("--velocity", type=click.Choice(["log", "positions", "auto"]), default="auto", show_default=True,
              help="Velocity the observer takes, written to the detector: the log's; the backward difference "
                   "of the positions on the time base; or auto: per joint, the positions' where its noise is "
                   "below half the log's velocity's.")
@click.option("--jobs", type=JOBS, default=1, show_default=True, help="Worker processes over logs (0: one per core).")
@scheduler_option()
@click.option("--summary", "summary_path", type=click.Path(dir_okay=False), default=None,
              help="Also write the JSON summary to this file (for arcollide report).")
@click.option("--note", default=None, help="Free text recorded in the detector's provenance (how inputs were made).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON.")
def tune(logs, robot_path, friction_path, out, holdout, detectors, gates, gains, rate_filters, rate_estimates,
         residual_filters, per_joint_rate_filters, standstill,
         deadbands, velocity_error_thresholds, target_accel_thresholds, holds, gate_scopes, gate_modes, debounce,
         rises, margin, watch_all_joints, max_candidates, race,
         tolerance, refractory, settle, saturation_margin, saturation_hold, virtual, seed, time_base, velocity, jobs,
         scheduler, summary_path, note, as_json):
    """Tune a detector on labeled LOGS (files, directories or globs).

    Model terms are computed once per log; every candidate (detector kind,
    gain, rate filter, standstill friction, gate, debounce, threshold rise)
    gets per-joint thresholds = margin x its largest quiet-time signal
    (outside label windows and a hard gate; a soft gate gets its own
    thresholds for the time it is closed), so no training log has a false
    alarm; a joint no training collision reaches is switched off (see
    --watch-all-joints). Candidates are ranked by leave-one-log-out alarms,
    then recall, then fewer watched joints, then delay, then margin; the
    best is written to --out with provenance, training, leave-one-log-out
    and --holdout figures and the ablation (torque, residual, rate without
    gate).

    Labeled collision-free logs alone (header-only sidecars) are enough:
    tune then injects virtual collisions into them and tunes on those
    (--virtual N to choose how many, or to add them to labeled collisions).
    A detector that detects none of the training collisions is never
    written (exit 2).

    Every log is put on --time-base as it is read (auto: the nominal
    period where the samples are uniform and only the stamps jitter or run
    late), and each joint's velocity taken as --velocity says (auto: the
    encoder's difference where the drive's velocity is the noisier); the
    detector records both, and detect, evaluate, sensitivity and report
    run it the same way.
    """
    from arcollide._fileio import atomic_path, check_output
    from arcollide._parallel import using_scheduler
    from arcollide.detect.config import SaturationSettings
    from arcollide.errors import TuneError
    from arcollide.logs import expand_log_paths
    from arcollide.tune import (
        SearchSpace,
        TuneOptions,
        format_summary,
        parse_list,
        tune_files,
        write_result,
    )
    from arcollide.tune.virtual import parse_count

    def words(text, option):
        return [w.strip() for w in text.split(",") if w.strip()] or [""]

    space = SearchSpace(
        detectors=words(detectors, "--detectors"),
        gates=words(gates, "--gates"),
        gains=parse_list(gains, float, "--gains"),
        rate_filters_s=parse_list(rate_filters, float, "--rate-filters"),
        rate_estimates=words(rate_estimates, "--rate-estimates"),
        residual_filters_s=parse_list(residual_filters, float, "--residual-filters"),
        per_joint_rate_filters=per_joint_rate_filters,
        standstill=words(standstill, "--standstill"),
        deadbands=parse_list(",".join("0" if w == "auto" else w for w in words(deadbands, "--deadbands")),
                             float, "--deadbands"),
        velocity_error_thresholds=parse_list(velocity_error_thresholds, float, "--velocity-error-thresholds"),
        target_accel_thresholds=parse_list(target_accel_thresholds, float, "--target-accel-thresholds"),
        hold_s=parse_list(holds, float, "--holds"),
        gate_scopes=words(gate_scopes, "--gate-scopes"),
        gate_modes=words(gate_modes, "--gate-modes"),
        debounce=parse_list(debounce, float, "--debounce"),
        rise=parse_list(rises, float, "--rises"),
        margins=parse_list(margin, float, "--margin"),
    )
    space.validate()
    space.debounce = [int(d) for d in space.debounce]
    check_output(out, TuneError, "--out", inputs=[robot_path, friction_path])
    if summary_path:
        check_output(summary_path, TuneError, "--summary", inputs=[out])
    if tolerance < 0:
        raise TuneError(f"--tolerance must not be negative, got {tolerance}")
    if refractory < 0:
        raise TuneError(f"--refractory must not be negative, got {refractory}")
    if settle < 0:
        raise TuneError(f"--settle must not be negative, got {settle}")
    if max_candidates < 1:
        raise TuneError(f"--max-candidates must be at least 1, got {max_candidates}")
    if not 0 <= saturation_margin < 1:
        raise TuneError(f"--saturation-margin must be in [0, 1) (a fraction of the limit), got {saturation_margin}")
    if saturation_hold < 0:
        raise TuneError(f"--saturation-hold must not be negative, got {saturation_hold}")
    virtual_count = parse_count(virtual) if virtual is not None else None
    paths = expand_log_paths(list(logs))
    hold_paths = expand_log_paths(list(holdout)) if holdout else []
    overlap = sorted(set(map(str, paths)) & set(map(str, hold_paths)))
    if overlap:
        raise TuneError(f"--holdout: {overlap[0]} is also a training log; held-out logs must be others")
    command = "arcollide tune " + " ".join(shlex.quote(a) for a in sys.argv[2:]) if len(sys.argv) > 2 else None
    opts = TuneOptions(tolerance=tolerance, refractory_s=refractory, settle_s=settle, max_candidates=max_candidates, seed=seed,
                       jobs=jobs, progress=True, prune=not watch_all_joints,
                       saturation=SaturationSettings(margin=saturation_margin, hold_s=saturation_hold),
                       virtual=virtual_count, time_base=time_base, velocity=velocity,
                       race=race)
    with using_scheduler(scheduler, jobs):
        result = tune_files(paths, robot_path, friction_path, hold_paths, space, opts, command=command)
    if note:
        result.config.provenance["note"] = note
    text = to_json(result.summary)
    # Both files move into place only when both are written.
    with atomic_path(out) as tmp_out, contextlib.ExitStack() as stack:
        if summary_path:
            stack.enter_context(atomic_path(summary_path)).write_text(text + "\n", encoding="utf-8")
        write_result(result, tmp_out)
    if as_json:
        click.echo(text)
    else:
        click.echo(format_summary(result.summary))
        click.echo(f"wrote {out}")
