"""Reference trajectories: speed sweeps, random point-to-point motion.

Every trajectory is a sum of smooth moves: a move of displacement ``delta``
(rad, per joint) follows a unit profile with raised-cosine velocity ramps of
``ramp`` seconds and a constant-speed cruise between them, so position is C2
(continuous acceleration). Moves may overlap in time, which blends one into
the next without stopping: where a joint's direction of motion changes in an
overlap, it reverses while the arm keeps moving.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arcollide.errors import SimError


@dataclass(frozen=True)
class Move:
    """One smooth move: start time (s), duration (s), ramp time (s), displacement (rad, (n,))."""

    start: float
    duration: float
    ramp: float
    delta: np.ndarray


@dataclass(frozen=True)
class Reference:
    """A sampled reference: time (N,) in s, q (rad), dq (rad/s), ddq (rad/s^2), each (N, n)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray


def unit_profile(t: np.ndarray, duration: float, ramp: float):
    """Path parameter s in [0, 1] and its first two time derivatives for one move.

    Velocity rises as ``V (1 - cos(pi t / ramp)) / 2`` over ``ramp`` seconds,
    cruises at ``V = 1 / (duration - ramp)`` and falls symmetrically.
    """
    if duration < 2 * ramp - 1e-12 or ramp <= 0:
        raise SimError(f"move of {duration} s cannot have ramps of {ramp} s")
    v = 1.0 / (duration - ramp)
    t = np.clip(t, 0.0, duration)
    w = np.pi / ramp

    def rising(x):
        return (
            0.5 * v * (x - np.sin(w * x) / w),
            0.5 * v * (1.0 - np.cos(w * x)),
            0.5 * v * w * np.sin(w * x),
        )

    s = np.empty_like(t)
    ds = np.empty_like(t)
    dds = np.zeros_like(t)
    up = t < ramp
    down = t > duration - ramp
    mid = ~(up | down)
    s_up, ds_up, dds_up = rising(t[up])
    s[up], ds[up], dds[up] = s_up, ds_up, dds_up
    s[mid] = 0.5 * v * ramp + v * (t[mid] - ramp)
    ds[mid] = v
    s_dn, ds_dn, dds_dn = rising(duration - t[down])
    s[down], ds[down], dds[down] = 1.0 - s_dn, ds_dn, -dds_dn
    return s, ds, dds


def sample_moves(q0: np.ndarray, moves: list[Move], dt: float, tail: float = 0.5) -> Reference:
    """Sample ``q0 + sum of moves`` every ``dt`` s until ``tail`` s after the last move."""
    q0 = np.asarray(q0, dtype=float)
    end = max((m.start + m.duration for m in moves), default=0.0) + tail
    n_samples = int(round(end / dt)) + 1
    t = np.arange(n_samples) * dt
    q = np.tile(q0, (n_samples, 1))
    dq = np.zeros_like(q)
    ddq = np.zeros_like(q)
    for m in moves:
        i0 = int(np.floor(m.start / dt))
        i1 = min(n_samples, int(np.ceil((m.start + m.duration) / dt)) + 1)
        s, ds, dds = unit_profile(t[i0:i1] - m.start, m.duration, m.ramp)
        q[i0:i1] += s[:, None] * m.delta
        q[i1:] += m.delta
        dq[i0:i1] += ds[:, None] * m.delta
        ddq[i0:i1] += dds[:, None] * m.delta
    return Reference(t, q, dq, ddq)


def default_sweep_speeds(n_levels: int = 10, low: float = 0.01, high: float = 1.5) -> np.ndarray:
    """Log-spaced sweep speeds in rad/s (default 10 levels, 0.01 to 1.5 rad/s)."""
    if n_levels < 1 or not 0 < low <= high:
        raise SimError(f"sweep speeds need 0 < low <= high and at least one level, got {low}..{high}, {n_levels}")
    return np.geomspace(low, high, n_levels)


def sweep_range(speed: float, plateau: float = 2.5, min_range: float = 0.04, max_range: float = 1.0) -> float:
    """Position range in rad covered at constant speed in each direction.

    ``speed * plateau`` clipped to [min_range, max_range]: a slow speed covers
    a short range (0.04 rad at 0.01 rad/s, 4 s per pass) so the sweep stays
    short, a fast one a long range (1 rad, 0.67 s per pass at 1.5 rad/s).
    Both directions of one speed cover the same range.
    """
    return float(np.clip(speed * plateau, min_range, max_range))


def sweep_moves(
    joint: int,
    center: float,
    speeds,
    accel: float = 3.0,
    dwell: float = 0.3,
    reposition_speed: float = 0.5,
    plateau: float = 2.5,
    max_range: float = 1.0,
    n: int = 6,
) -> tuple[list[Move], list[dict]]:
    """Back-and-forth moves of one joint at each speed, the others held.

    For each speed v: move (at most ``reposition_speed``) to the start
    ``center - R/2 - d`` (R from :func:`sweep_range`, d the distance needed
    to accelerate), then one pass up and one down, each at constant v over
    ``[center - R/2, center + R/2]``, with ``dwell`` s of standstill between.

    Returns
    -------
    moves : list of Move
    plateaus : list of dict
        Per pass: ``speed`` (rad/s, signed), ``start``/``end`` (s) and
        ``q_low``/``q_high`` (rad) of the constant-speed part.
    """
    moves: list[Move] = []
    plateaus: list[dict] = []
    t = dwell
    pos = center
    for speed in speeds:
        speed = float(speed)
        if speed <= 0:
            raise SimError(f"sweep speeds must be positive, got {speed}")
        rng_ = sweep_range(speed, plateau=plateau, max_range=max_range)
        ramp = max(0.15, np.pi * speed / (2.0 * accel))
        d_acc = 0.5 * speed * ramp
        low, high = center - 0.5 * rng_ - d_acc, center + 0.5 * rng_ + d_acc
        if abs(low - pos) > 1e-12:
            dist = abs(low - pos)
            r_ramp = max(0.2, min(0.5, dist / reposition_speed / 2.0))
            dur = max(2 * r_ramp, dist / reposition_speed + r_ramp)
            delta = np.zeros(n)
            delta[joint] = low - pos
            moves.append(Move(t, dur, r_ramp, delta))
            t += dur + dwell
        for sign in (1.0, -1.0):
            dur = (high - low) / speed + ramp
            delta = np.zeros(n)
            delta[joint] = sign * (high - low)
            moves.append(Move(t, dur, ramp, delta))
            plateaus.append({
                "speed": sign * speed,
                "start": t + ramp,
                "end": t + dur - ramp,
                "q_low": center - 0.5 * rng_,
                "q_high": center + 0.5 * rng_,
            })
            t += dur + dwell
        pos = low
    if abs(pos - center) > 1e-12:
        delta = np.zeros(n)
        delta[joint] = center - pos
        dist = abs(center - pos)
        r_ramp = max(0.2, min(0.5, dist / reposition_speed / 2.0))
        moves.append(Move(t, max(2 * r_ramp, dist / reposition_speed + r_ramp), r_ramp, delta))
    return moves, plateaus


def random_point_to_point(
    rng: np.random.Generator,
    duration: float,
    home: np.ndarray,
    half_range: np.ndarray,
    q_min: np.ndarray,
    q_max: np.ndarray,
    dq_max: np.ndarray,
    ee_path_length,
    ee_speed: float = 0.4,
    accel: float = 4.0,
    p_stop: float = 0.35,
    p_reverse: float = 0.35,
) -> list[Move]:
    """Random point-to-point moves filling ``duration`` seconds.

    Targets are drawn in ``home +- half_range`` (inside the limits). Each move
    is timed for a peak end-effector speed of ``ee_speed`` (times 0.75 to
    1.25) along its path, slowed where a joint would pass 60 % of its
    velocity limit or ``accel`` rad/s^2. After a move the arm either stops
    for 0.3 to 2 s (probability ``p_stop``), or blends into the next move
    before arriving; with probability ``p_reverse`` the next move heads back
    the way it came, so joints reverse while the arm moves.

    Parameters
    ----------
    ee_path_length : callable
        ``(q_from, q_to) -> metres`` travelled by the end effector on the
        straight joint-space path.
    """
    lo = np.maximum(home - half_range, q_min + 0.1)
    hi = np.minimum(home + half_range, q_max - 0.1)
    moves: list[Move] = []
    pos = np.asarray(home, dtype=float).copy()
    t = 1.0  # a quiet second first: observers start from rest
    prev_delta = None
    while t < duration - 1.0:
        if prev_delta is not None and rng.random() < p_reverse:
            target = pos - prev_delta * rng.uniform(0.4, 1.0) + rng.normal(0, 0.05, pos.size)
        else:
            target = rng.uniform(lo, hi)
        target = np.clip(target, lo, hi)
        delta = target - pos
        if np.max(np.abs(delta)) < 0.1:
            continue
        length = max(float(ee_path_length(pos, target)), 1e-3)
        speed_scale = 1.0 / (length / (ee_speed * rng.uniform(0.75, 1.25)))  # 1/s of path parameter
        speed_scale = min(speed_scale, float(np.min(0.6 * dq_max / np.maximum(np.abs(delta), 1e-9))))
        # the ramps must fit in the move: 1/V >= ramp
        speed_scale = min(speed_scale, 4.0, np.sqrt(2.0 * accel / (np.pi * np.max(np.abs(delta)))))
        ramp = max(0.25, np.pi * speed_scale * np.max(np.abs(delta)) / (2.0 * accel))
        move_time = 1.0 / speed_scale + ramp
        if t + move_time > duration - 0.5:
            break
        moves.append(Move(t, move_time, ramp, delta))
        pos = target
        prev_delta = delta
        if rng.random() < p_stop:
            t += move_time + rng.uniform(0.3, 2.0)
        else:
            t += move_time - rng.uniform(0.2, 0.9) * ramp
    return moves
