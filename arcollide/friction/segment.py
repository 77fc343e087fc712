"""Constant-velocity plateaus of a sweep log, found from the log alone.

A friction sweep moves one joint back and forth at a few constant speeds while
the others are held. A *plateau* is one pass at constant velocity with the
acceleration transients at its ends dropped. Two ways to find them:

* with the target velocity ``dq_ref`` in the log: the runs where the target is
  constant and non-zero (exact, also for staircase profiles with several
  speeds per pass);
* without it: runs of one sign of the smoothed measured velocity, each cut to
  its longest stretch within a tolerance of its top speed (one speed per pass,
  the trapezoid of an ordinary sweep).

In both cases a settling time is dropped at the start of each plateau (the
controller's tracking transient and, for LuGre-like friction, the bristle
transient after an acceleration) and a shorter margin at the end; samples
whose measured speed still deviates from the plateau speed are masked. Samples
where another joint moves are not part of any plateau: the symmetric
difference assumes the rest of the arm is still.

Manual segments (start, end in seconds on the log clock) override detection.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arcollide.errors import FrictionError
from arcollide.logs.jointlog import JointLog


@dataclass(frozen=True)
class SegmentOptions:
    """Plateau detection settings.

    Attributes
    ----------
    settle : float or None
        Time dropped at the start of each plateau in s; ``None`` chooses
        ``max(0.1 s, 10 % of the plateau)``. Half of it is dropped at the end.
    min_duration : float
        Shortest usable plateau after trimming, s.
    min_samples : int
        Fewest samples of a usable plateau after trimming.
    speed_tolerance : float
        Relative deviation of the measured speed from the plateau speed above
        which a sample is masked (and, without a target, where a plateau ends).
    still_ratio : float
        Another joint counts as moving when its speed exceeds this fraction of
        the swept joint's plateau speed (and the velocity noise floor).
    min_range : float
        Position range in rad under which a joint counts as not moving.
    use_target : bool
        Use ``dq_ref`` where the log has it.
    """

    settle: float | None = None
    min_duration: float = 0.2
    min_samples: int = 10
    speed_tolerance: float = 0.1
    still_ratio: float = 0.05
    min_range: float = 0.01
    use_target: bool = True


@dataclass(eq=False)
class Plateau:
    """One constant-velocity pass of one joint.

    Attributes
    ----------
    joint : str
        Swept joint.
    log_index : int
        Index of the log in the list given to the analysis.
    source : str
        Name of that log (file name), for messages and plots.
    direction : int
        +1 or -1.
    speed : float
        Mean measured ``|dq|`` over the used samples, rad/s.
    target_speed : float
        ``|dq_ref|`` of the plateau in rad/s, NaN without a target.
    t_start, t_end : float
        Time span of the used samples, s (log clock).
    t, q, dq, tau : ndarray, shape (m,)
        Used samples of the swept joint: time [s], position [rad], velocity
        [rad/s], motor torque [N m].
    config : ndarray, shape (n,)
        Mean joint positions of the whole arm during the plateau [rad] (the
        swept joint's entry is its mean position).
    joint_names : tuple of str
        Names of the entries of ``config``.
    """

    joint: str
    log_index: int
    source: str
    direction: int
    speed: float
    target_speed: float
    t_start: float
    t_end: float
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    config: np.ndarray
    joint_names: tuple[str, ...]

    @property
    def duration(self) -> float:
        """Length of the used span, s."""
        return float(self.t_end - self.t_start)

    @property
    def velocity(self) -> float:
        """Signed plateau speed, rad/s."""
        return float(self.direction * self.speed)


@dataclass
class SegmentReport:
    """What detection found for one joint in one log (for error messages)."""

    joint: str
    source: str
    position_range: float
    moves: bool
    directions: set[int]
    n_candidates: int
    candidate_directions: set[int]
    n_too_short: int
    longest_short: float
    plateaus: list[Plateau]


def _moving_average(x: np.ndarray, width: int) -> np.ndarray:
    if width <= 1:
        return x.copy()
    kernel = np.ones(width) / width
    pad = width // 2
    xp = np.pad(x, (pad, width - 1 - pad), mode="edge")
    return np.convolve(xp, kernel, mode="valid")


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges [i0, i1) where ``mask`` is True."""
    if mask.size == 0:
        return []
    m = np.concatenate(([False], mask, [False])).astype(np.int8)
    d = np.diff(m)
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1)
    return list(zip(starts.tolist(), ends.tolist()))


def _close_gaps(mask: np.ndarray, max_gap: int) -> np.ndarray:
    """``mask`` with False runs of at most ``max_gap`` samples between Trues filled."""
    out = mask.copy()
    for i0, i1 in _runs(~mask):
        if i0 > 0 and i1 < mask.size and i1 - i0 <= max_gap:
            out[i0:i1] = True
    return out


def _noise_sigma(x: np.ndarray) -> float:
    """Sample-to-sample noise standard deviation (robust, from differences)."""
    if x.size < 3:
        return 0.0
    d = np.diff(x)
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / np.sqrt(2.0))


def _target_runs(dq_ref: np.ndarray, floor: float) -> list[tuple[int, int, float]]:
    """Runs of constant, non-zero target velocity: (i0, i1, value)."""
    scale = float(np.max(np.abs(dq_ref))) if dq_ref.size else 0.0
    # Tolerates float noise of a recorded target; ramps change the target by
    # far more per sample (3 rad/s^2 at 1 kHz: 3e-3 rad/s).
    eps = 1e-4 * scale + 1e-12
    same = np.abs(np.diff(dq_ref)) <= eps
    out = []
    # A run of k "same" steps covers k + 1 samples.
    for i0, i1 in _runs(same):
        value = float(np.median(dq_ref[i0 : i1 + 1]))
        if abs(value) > floor:
            out.append((i0, i1 + 1, value))
    return out


def _measured_runs(
    dq_s: np.ndarray, floor: float, tol_abs: float, rel_tol: float, max_gap: int
) -> list[tuple[int, int, float]]:
    """Plateaus from the smoothed measured velocity: (i0, i1, level).

    Noise excursions beyond the tolerance shorter than ``max_gap`` samples do
    not split a plateau (they are masked later, sample by sample).
    """
    out = []
    for sign in (1.0, -1.0):
        for i0, i1 in _runs(_close_gaps(sign * dq_s > floor, max_gap)):
            seg = sign * dq_s[i0:i1]
            top = seg >= 0.7 * seg.max()
            level = float(np.median(seg[top]))
            near = np.abs(seg - level) <= max(rel_tol * level, tol_abs)
            near = _close_gaps(near, max_gap)
            best = max(_runs(near), key=lambda r: r[1] - r[0], default=None)
            if best is not None:
                out.append((i0 + best[0], i0 + best[1], sign * level))
    out.sort()
    return out


def find_plateaus(
    log: JointLog,
    joint: str,
    log_index: int = 0,
    options: SegmentOptions | None = None,
    segments: Sequence[tuple[float, float]] | None = None,
) -> SegmentReport:
    """Constant-velocity plateaus of one joint in one log.

    Parameters
    ----------
    log : JointLog
        The sweep recording.
    joint : str
        Name of the joint whose passes are wanted.
    log_index : int
        Index recorded in each :class:`Plateau` (position in the caller's list).
    options : SegmentOptions, optional
        Detection settings.
    segments : sequence of (start, end), optional
        Manual plateau spans in s on the log clock; they replace detection.
        No settling time is dropped from them unless ``options.settle`` is
        set; samples whose speed deviates from the span's median are masked.

    Returns
    -------
    SegmentReport
        The usable plateaus and what was rejected (for error messages).

    Raises
    ------
    FrictionError
        ``joint`` is not in the log.
    """
    opt = options or SegmentOptions()
    if joint not in log.joint_names:
        raise FrictionError(f"{log.name}: joint {joint} is not in the log (has {list(log.joint_names)})")
    j = log.joint_names.index(joint)
    t, q, dq, tau = log.t, log.q[:, j], log.dq[:, j], log.tau[:, j]
    prange = float(np.ptp(q))
    report = SegmentReport(
        joint, log.name, prange, prange >= opt.min_range, set(), 0, set(), 0, 0.0, []
    )
    if not report.moves and segments is None:
        return report

    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    # ~50 ms smoothing: removes sample noise, keeps ramps of real sweeps.
    width = max(1, int(round(0.05 / dt)))
    dq_all_s = np.column_stack(
        [_moving_average(log.dq[:, k], width) for k in range(log.n_joints)]
    )
    dq_s = dq_all_s[:, j]
    sigma = _noise_sigma(dq) / np.sqrt(width)
    floor = max(1e-4, 5.0 * sigma)
    others = [k for k in range(log.n_joints) if k != j]
    other_sigma = np.array([_noise_sigma(log.dq[:, k]) / np.sqrt(width) for k in others])

    if segments is not None:
        cand = []
        for start, end in segments:
            idx = np.flatnonzero((t >= start) & (t <= end))
            if idx.size < 2:
                raise FrictionError(
                    f"{log.name}: manual segment {start:g}..{end:g} s of {joint} holds no samples"
                )
            level = float(np.median(dq_s[idx]))
            cand.append((int(idx[0]), int(idx[-1]) + 1, level))
        use_target = False
    else:
        cand = []
        use_target = False
        if opt.use_target and log.dq_ref is not None:
            # Runs shorter than a usable plateau are float-noise flats of a
            # target that is not piecewise constant.
            cand = [c for c in _target_runs(log.dq_ref[:, j], floor)
                    if t[c[1] - 1] - t[c[0]] >= opt.min_duration]
            use_target = bool(cand)
    if segments is None and not use_target:
        # No target, or a target that is never constant (a spline reference).
        # Gaps up to 0.1 s: longer than noise bursts, shorter than any ramp
        # between two passes (which also passes through standstill).
        cand = _measured_runs(
            dq_s, floor, 4.0 * sigma, opt.speed_tolerance, max(1, int(round(0.1 / dt)))
        )
    report.n_candidates = len(cand)
    report.candidate_directions = {1 if c[2] > 0 else -1 for c in cand if c[2] != 0.0}

    for i0, i1, level in cand:
        if level == 0.0:
            continue
        duration = t[i1 - 1] - t[i0]
        if opt.settle is not None:
            settle = opt.settle
        elif segments is not None:
            settle = 0.0  # the user chose the span
        else:
            settle = max(0.1, 0.1 * duration)
        keep = (t >= t[i0] + settle) & (t <= t[i1 - 1] - 0.5 * settle)
        keep[:i0] = False
        keep[i1:] = False
        # Tracking transients the settle time did not cover.
        keep &= np.abs(dq_s - level) <= max(opt.speed_tolerance * abs(level), 4.0 * sigma)
        if others:
            limit = np.maximum(opt.still_ratio * abs(level), 5.0 * other_sigma)
            keep &= np.all(np.abs(dq_all_s[:, others]) <= limit, axis=1)
        idx = np.flatnonzero(keep)
        span = float(t[idx[-1]] - t[idx[0]]) if idx.size else 0.0
        if idx.size < opt.min_samples or span < opt.min_duration:
            report.n_too_short += 1
            report.longest_short = max(report.longest_short, span)
            continue
        direction = 1 if level > 0 else -1
        report.directions.add(direction)
        report.plateaus.append(
            Plateau(
                joint=joint,
                log_index=log_index,
                source=log.name,
                direction=direction,
                speed=float(np.mean(np.abs(dq[idx]))),
                target_speed=abs(level) if use_target else float("nan"),
                t_start=float(t[idx[0]]),
                t_end=float(t[idx[-1]]),
                t=t[idx].copy(),
                q=q[idx].copy(),
                dq=dq[idx].copy(),
                tau=tau[idx].copy(),
                config=np.mean(log.q[idx], axis=0),
                joint_names=log.joint_names,
            )
        )
    return report


def moving_joints(log: JointLog, min_range: float = 0.01) -> list[str]:
    """Joints whose position range in ``log`` is at least ``min_range`` rad."""
    ranges = np.ptp(log.q, axis=0)
    return [name for name, r in zip(log.joint_names, ranges) if r >= min_range]


def read_segments_csv(path) -> dict[tuple[str | None, str], list[tuple[float, float]]]:
    """Manual plateau spans from a CSV with columns ``joint,start,end`` [+ ``log``].

    Returns
    -------
    dict
        ``(log file name or None for every log, joint) -> [(start, end), ...]``
        in s on the log clock.
    """
    import csv
    from pathlib import Path

    path = Path(path)
    try:
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except FileNotFoundError:
        raise FrictionError(f"{path}: segments file not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise FrictionError(f"{path}: cannot read segments CSV ({exc})") from None
    out: dict[tuple[str | None, str], list[tuple[float, float]]] = {}
    for lineno, row in enumerate(rows, start=2):
        try:
            joint = row["joint"].strip()
            start, end = float(row["start"]), float(row["end"])
        except (KeyError, AttributeError):
            raise FrictionError(f"{path}: needs columns joint,start,end (optional log)") from None
        except (TypeError, ValueError):
            raise FrictionError(f"{path}: line {lineno}: start/end are not numbers") from None
        if not end > start:
            raise FrictionError(f"{path}: line {lineno}: end {end} is not after start {start}")
        log_name = (row.get("log") or "").strip() or None
        out.setdefault((log_name, joint), []).append((start, end))
    return out
