"""What a user checks first about a log (``arcollide info``)."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from arcollide.logs.readwrite import read_log
from arcollide.logs.resolution import position_resolution
from arcollide.logs.timebase import sampling
from arcollide.logs.saturation import DEFAULT_MARGIN, at_limit, episodes, has_limits, mask_time

# A step longer than this many median steps counts as a gap (dropped samples).
GAP_FACTOR = 1.5


def timing(t: np.ndarray) -> dict[str, Any]:
    """Sample-rate figures of strictly increasing times ``t`` [s].

    Returns
    -------
    dict
        ``median_dt_s``, ``sample_rate_hz`` (1 / median step), ``dt_std_s``
        (jitter), ``dt_min_s``, ``dt_max_s``, ``gaps`` (steps longer than
        1.5 median steps), ``missing_samples`` (estimated: per gap,
        round(step / median) - 1), ``longest_gap_s``. ``None`` where a log of
        one sample has no step.
    """
    steps = np.diff(np.asarray(t, dtype=np.float64))
    if steps.size == 0:
        return {"median_dt_s": None, "sample_rate_hz": None, "dt_std_s": None, "dt_min_s": None,
                "dt_max_s": None, "gaps": 0, "missing_samples": 0, "longest_gap_s": None}
    med = float(np.median(steps))
    gap = steps > GAP_FACTOR * med
    missing = int(np.sum(np.maximum(np.rint(steps[gap] / med) - 1, 1))) if gap.any() else 0
    return {
        "median_dt_s": med,
        "sample_rate_hz": 1.0 / med,
        "dt_std_s": float(np.std(steps)),
        "dt_min_s": float(steps.min()),
        "dt_max_s": float(steps.max()),
        "gaps": int(gap.sum()),
        "missing_samples": missing,
        "longest_gap_s": float(steps[gap].max()) if gap.any() else None,
    }


def saturation_summary(t: np.ndarray, tau: np.ndarray, joint_names, robot=None,
                       margin: float = DEFAULT_MARGIN) -> dict[str, Any]:
    """Time each joint spends at its torque limit (:func:`arcollide.logs.saturation.at_limit`).

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    tau : ndarray, shape (N, n)
        Joint torque, N m, columns in ``joint_names`` order.
    joint_names : sequence of str
    robot : RobotModel, optional
        Its ``tau_max`` (matched by name) are the limits; without it nothing is known.
    margin : float
        At the limit: ``|tau| >= (1 - margin) tau_max``.

    Returns
    -------
    dict
        ``checked`` (bool) and, when not, ``reason``; when checked:
        ``margin``, per joint (name -> value, None for a joint without a
        limit) ``tau_max_nm``, ``samples`` and ``saturated_s`` (samples at
        the limit, their share of the log times its duration), and for the
        whole arm ``any_samples``, ``any_s`` (some joint at its limit) and
        ``episodes`` (runs of such samples).
    """
    names = list(joint_names)
    if robot is None:
        return {"checked": False, "reason": "no robot model given (--robot), so no effort limits"}
    model = list(robot.joint_names)
    lim = np.array([robot.tau_max[model.index(n)] if n in model else np.inf for n in names], dtype=np.float64)
    if not has_limits(lim):
        return {"checked": False, "reason": f"the robot model {robot.where} has no effort limits"}
    limited = at_limit(tau, lim, margin)
    has = np.isfinite(lim) & (lim > 0)
    arm = limited.any(axis=1)
    return {
        "checked": True,
        "margin": float(margin),
        "tau_max_nm": {n: float(lim[j]) if has[j] else None for j, n in enumerate(names)},
        "samples": {n: int(limited[:, j].sum()) if has[j] else None for j, n in enumerate(names)},
        "saturated_s": {n: mask_time(t, limited[:, j]) if has[j] else None for j, n in enumerate(names)},
        "any_samples": int(arm.sum()),
        "any_s": mask_time(t, arm),
        "episodes": int(episodes(arm)[0].size),
    }


def inspect_log(path: str | Path, robot=None, robot_path: str | Path | None = None,
                state_topic: str | None = None, target_topic: str | None = None,
                effort: str = "torque") -> dict[str, Any]:
    """Summary of one log, as a JSON-ready dict.

    Parameters
    ----------
    path : str or Path
        The log.
    robot : RobotModel, optional
        When given, joints are matched to it and the mapping is reported.
    robot_path : str or Path, optional
        Where the model came from, only for the report.
    state_topic, target_topic, effort
        As for :func:`arcollide.logs.read_log`.

    Returns
    -------
    dict
        ``path``, ``format``, ``size_bytes``, ``topics`` (MCAP: topic, type,
        messages, role), ``joint_names`` (file order), ``mapping`` (file joint
        -> model joint and column, when ``robot``), ``samples``,
        ``start_s``/``end_s``/``duration_s``, the :func:`timing` figures,
        ``duplicate_stamps`` (samples recorded twice, stamp and data, and
        dropped; see :mod:`arcollide.logs.timeorder`), ``target`` (topic, type, velocity, position,
        alignment), ``velocity_source``, ``effort_source``,
        ``position_step_rad`` (joint -> encoder count seen in the log, rad; 0
        when none shows, see :func:`arcollide.logs.resolution.position_resolution`),
        ``sampling`` (uniform samples with jittered stamps, or jittered
        sampling, and the nominal period's count of missing samples: see
        :func:`arcollide.logs.timebase.sampling`).
        ``saturation`` (time at the torque limits, :func:`saturation_summary`;
        needs ``robot``).

    Raises
    ------
    LogError
        Whatever :func:`read_log` raises for a bad file.
    """
    path = Path(path)
    log = read_log(path, robot=robot, state_topic=state_topic, target_topic=target_topic,
                   effort=effort)
    meta = log.metadata
    src = log.source or path
    info: dict[str, Any] = {
        "path": str(src),
        "format": meta.get("format"),
        "size_bytes": src.stat().st_size if src.is_file() else None,
    }
    if meta.get("format") == "mcap":
        roles = {meta.get("state_topic"): "state"}
        if meta.get("target_topic"):
            roles[meta["target_topic"]] = "target"
        info["topics"] = [dict(t, role=roles.get(t["topic"])) for t in meta.get("topics", [])]
        info["state_topic"] = meta.get("state_topic")
        info["state_messages"] = meta.get("state_messages")
    file_names = list(meta.get("file_joint_names", log.joint_names))
    info["joint_names"] = file_names
    if robot is not None:
        model = list(robot.joint_names)
        info["robot"] = str(robot_path) if robot_path is not None else getattr(robot, "name", None)
        info["mapping"] = [
            {"file_joint": n, "file_index": i,
             "model_joint": n if n in model else None,
             "model_index": model.index(n) if n in model else None}
            for i, n in enumerate(file_names)
        ]
        info["in_file_order"] = [n for n in file_names if n in model] == model
        info["extra_joints"] = meta.get("extra_joints", [])
    # the sampling check (the stamps' grid) is the slowest of the checks below and numpy releases
    # the GIL in it: it runs on a second core beside the others (0.04 s of 0.7 on a 10-minute bag)
    with ThreadPoolExecutor(1, thread_name_prefix="info-sampling") as pool:
        grid = pool.submit(sampling, log.t, log.q)
        info["samples"] = log.n_samples
        info["start_s"] = float(log.t[0])
        info["end_s"] = float(log.t[-1])
        info["duration_s"] = log.duration
        info.update(timing(log.t))
        info["duplicate_stamps"] = int(meta.get("duplicate_stamps_dropped", 0))
        info["sampling"] = None  # below, when the thread is done (the key keeps its place)
        info["target"] = {
            "topic": meta.get("target_topic"),
            "type": meta.get("target_type"),
            "velocity": log.dq_ref is not None,
            "position": log.q_ref is not None,
            "alignment": meta.get("target_alignment"),
        }
        info["velocity_source"] = meta.get("velocity_source")
        if "velocity_filter" in meta:
            info["velocity_filter"] = meta["velocity_filter"]
        info["effort_source"] = meta.get("effort_source", "torque")
        # the dither presliding friction ignores (arcollide.friction.standstill.presliding_travel)
        info["position_step_rad"] = dict(zip(log.joint_names, position_resolution(log.q).tolist()))
        # a drive at its limit: the detectors suppress every criterion there (arcollide.detect.saturation)
        info["saturation"] = saturation_summary(log.t, log.tau, log.joint_names, robot)
        info["sampling"] = grid.result()
    return info


def _size(n: int) -> str:
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= scale:
            return f"{n / scale:.2f} {unit}"
    return f"{n} bytes"


def _ms(x: float | None) -> str:
    return "-" if x is None else f"{x * 1e3:.3f} ms"


_SAMPLING_KINDS = {
    "uniform": "uniform samples, jittered stamps",
    "jittered": "jittered sampling (the samples follow the stamps)",
    "regular": "regular (stamps on the nominal period)",
    "undetermined": "undetermined",
}


def _sampling_text(s: dict[str, Any]) -> str:
    """One line for :func:`arcollide.logs.timebase.sampling`'s result."""
    text = _SAMPLING_KINDS.get(s["kind"], s["kind"])
    if s.get("followed_share") is not None:
        text += (f" (positions follow {s['followed_share']:.3f} +/- {s['followed_share_se']:.3f} "
                 "of the stamp jitter)")
    elif s["kind"] == "undetermined":
        text += " (too little motion or jitter to tell)"
    return text
def _saturation_text(sat: dict[str, Any]) -> str:
    if not sat["checked"]:
        return f"not checked: {sat['reason']}"
    at = f"at the limit: |tau| >= {100 * (1 - sat['margin']):g} % of tau_max"
    if not sat["any_samples"]:
        return f"no joint at its torque limit  ({at})"
    joints = ", ".join(f"{j} {s:.3f} s ({sat['samples'][j]} samples)" for j, s in sat["saturated_s"].items()
                       if s is not None and sat["samples"][j])
    return f"{joints}; any joint {sat['any_s']:.3f} s in {sat['episodes']} episode(s)  ({at})"


def format_info(info: dict[str, Any]) -> str:
    """Human-readable block for one :func:`inspect_log` result."""
    rows: list[tuple[str, str]] = [("File", info["path"]), ("Format", str(info["format"]))]
    if info.get("size_bytes") is not None:
        rows.append(("Size", _size(info["size_bytes"])))
    rows.append(("Duration", f"{info['duration_s']:.3f} s  ({info['start_s']:.6f} -> {info['end_s']:.6f} s)"))
    rows.append(("Samples", f"{info['samples']}  (repeated samples dropped: {info['duplicate_stamps']}; "
                            "same stamp and data, in recording order)"))
    if info["sample_rate_hz"] is not None:
        rows.append(("Sample rate", f"{info['sample_rate_hz']:.3f} Hz  (median dt {_ms(info['median_dt_s'])})"))
        rows.append(("dt jitter", f"std {_ms(info['dt_std_s'])}, min {_ms(info['dt_min_s'])}, "
                                  f"max {_ms(info['dt_max_s'])}"))
        gap = f"{info['gaps']} (steps > 1.5 x median dt; ~{info['missing_samples']} samples missing"
        gap += f", longest {_ms(info['longest_gap_s'])})" if info["longest_gap_s"] else ")"
        rows.append(("Gaps", gap))
    if info.get("sampling"):
        rows.append(("Sampling", _sampling_text(info["sampling"])))
        nominal = info["sampling"]
        if nominal.get("period_s"):
            rows.append(("Nominal", f"period {nominal['period_s'] * 1e3:.6f} ms; "
                                    f"{nominal['missing_samples']} samples missing by it; stamps "
                                    f"{_ms(nominal['stamp_offset_std_s'])} rms off it, "
                                    f"latest {_ms(nominal['stamp_offset_max_s'])} late"))
    if "topics" in info:
        width = max(len(t["topic"]) for t in info["topics"])
        twidth = max(len(t["type"] or "") for t in info["topics"])
        lines = []
        for t in info["topics"]:
            role = f"  <- {t['role']}" if t["role"] else ""
            lines.append(f"{t['topic']:<{width}}  {t['type'] or '-':<{twidth}}  "
                         f"{t['messages']:>9} msgs{role}")
        rows.append(("Topics", lines[0]))
        rows += [("", line) for line in lines[1:]]
    rows.append(("Joints", ", ".join(info["joint_names"])))
    if "mapping" in info:
        mapped = [f"{m['file_joint']}[{m['file_index']}] -> model[{m['model_index']}]"
                  for m in info["mapping"] if m["model_index"] is not None]
        rows.append(("Robot", f"{info['robot']}  ("
                              f"{'same order' if info['in_file_order'] else 'reordered by name'})"))
        rows.append(("Mapping", ", ".join(mapped)))
        if info["extra_joints"]:
            rows.append(("Not in model", ", ".join(info["extra_joints"]) + "  (dropped)"))
    tgt = info["target"]
    if tgt["velocity"] or tgt["position"]:
        what = " and ".join(w for w, ok in (("velocity", tgt["velocity"]), ("position", tgt["position"])) if ok)
        src = f" from {tgt['topic']} ({tgt['type']})" if tgt["topic"] else " (columns)"
        align = f"; {tgt['alignment']}" if tgt.get("alignment") else ""
        rows.append(("Target", f"{what}{src}{align}"))
    else:
        rows.append(("Target", "none (no target velocity: velocity-error gating unavailable)"))
    vel = info["velocity_source"] or "-"
    if info.get("velocity_filter"):
        vel += f" ({info['velocity_filter']})"
    rows.append(("Velocity", vel))
    rows.append(("Effort", info["effort_source"]))
    steps = info.get("position_step_rad") or {}
    if steps:
        rows.append(("Encoder", ", ".join(f"{j} {v * 1e6:.3g} urad" if v > 0 else f"{j} -"
                                          for j, v in steps.items()) + "  (one count; -: none seen)"))
    sat = info.get("saturation")
    if sat is not None:
        rows.append(("Saturation", _saturation_text(sat)))
    width = max(len(k) for k, _ in rows) + 1
    return "\n".join(f"{(k + ':') if k else '':<{width}} {v}" for k, v in rows)
