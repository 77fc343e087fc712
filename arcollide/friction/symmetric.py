"""Symmetric difference and half-sum of paired passes (paper eq. 11).

At the same position and speed the gravity torque of a joint is the same in
both directions and friction is odd, so for passes at ``+v`` and ``-v``

    friction  tau_F(v) = (tau+ - tau-) / 2
    gravity   g(q)     = (tau+ + tau-) / 2.

Passes are first grouped into *speed levels* (speeds within a relative gap of
each other, pooled over every log of the joint). Within a level, passes are
paired only with passes of the same log and the same configuration of the other
joints (their gravity differs otherwise). Each pair's torque is averaged over
the bins of a common position grid on the range both directions cover; the
difference is taken per bin. A level's friction is the mean of its bin
differences, its *spread* their standard deviation (position-dependent friction
plus noise), which is what the paper's Fig. 4-5 error bars show.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from arcollide.friction.segment import Plateau


@dataclass
class SpeedLevel:
    """Friction measured at one speed.

    Attributes
    ----------
    speed : float
        Mean plateau speed of the level, rad/s.
    friction : float
        Mean symmetric difference, N m (friction at ``+speed``).
    spread : float
        Standard deviation of the symmetric difference over position bins, N m.
    n_plateaus : int
        Plateaus (both directions) that contributed.
    n_bins : int
        Position bins with both directions.
    q : ndarray, shape (m,)
        Bin centres of the swept joint, rad.
    difference : ndarray, shape (m,)
        Symmetric difference per bin, N m.
    half_sum : ndarray, shape (m,)
        Half-sum per bin (gravity estimate), N m.
    config : ndarray, shape (m, n)
        Full arm configuration of each bin (others at their held positions), rad.
    """

    speed: float
    friction: float
    spread: float
    n_plateaus: int
    n_bins: int
    q: np.ndarray
    difference: np.ndarray
    half_sum: np.ndarray
    config: np.ndarray


@dataclass
class PairingReport:
    """Levels and what could not be paired (for error messages)."""

    levels: list[SpeedLevel] = field(default_factory=list)
    unpaired_levels: list[float] = field(default_factory=list)
    no_overlap: list[tuple[float, tuple[float, float], tuple[float, float]]] = field(
        default_factory=list
    )


def cluster_speeds(speeds: Sequence[float], gap: float = 0.15) -> list[list[int]]:
    """Group indices of ``speeds`` whose sorted neighbours differ by < ``gap`` (relative)."""
    speeds = np.asarray(speeds, dtype=float)
    if speeds.size == 0:
        return []
    order = np.argsort(speeds)
    groups = [[int(order[0])]]
    for a, b in zip(order[:-1], order[1:]):
        if speeds[b] > speeds[a] * (1.0 + gap):
            groups.append([])
        groups[-1].append(int(b))
    return groups


def _context_key(p: Plateau, tol: float) -> tuple:
    """Log and (rounded) configuration of the other joints."""
    j = p.joint_names.index(p.joint)
    others = np.delete(p.config, j)
    return (p.log_index, tuple(np.round(others / tol).astype(int).tolist()))


def pair_levels(
    plateaus: Sequence[Plateau],
    speed_gap: float = 0.15,
    bin_width: float = 0.01,
    max_bins: int = 60,
    min_overlap: float = 0.02,
    config_tol: float = 0.02,
) -> PairingReport:
    """Speed levels from the plateaus of one joint.

    Parameters
    ----------
    plateaus : sequence of Plateau
        Every usable plateau of the joint, any logs.
    speed_gap : float
        Relative gap between speeds that separates levels.
    bin_width : float
        Target width of position bins, rad (at most ``max_bins`` bins).
    max_bins : int
        Most bins per pairing.
    min_overlap : float
        Shortest common position range of a pairing, rad.
    config_tol : float
        Resolution of the other joints' positions when grouping, rad.

    Returns
    -------
    PairingReport
        Levels sorted by speed; levels with one direction only and pairings
        without common range are listed in the report.
    """
    report = PairingReport()
    groups = cluster_speeds([p.speed for p in plateaus], speed_gap)
    for group in groups:
        members = [plateaus[i] for i in group]
        speed = float(np.mean([p.speed for p in members]))
        contexts: dict[tuple, list[Plateau]] = {}
        for p in members:
            contexts.setdefault(_context_key(p, config_tol), []).append(p)
        qs, diffs, sums, configs = [], [], [], []
        used = 0
        any_pair = False
        for ctx_members in contexts.values():
            pos = [p for p in ctx_members if p.direction > 0]
            neg = [p for p in ctx_members if p.direction < 0]
            if not pos or not neg:
                continue
            any_pair = True
            q_pos = np.concatenate([p.q for p in pos])
            q_neg = np.concatenate([p.q for p in neg])
            lo = max(q_pos.min(), q_neg.min())
            hi = min(q_pos.max(), q_neg.max())
            if hi - lo < min_overlap:
                report.no_overlap.append(
                    (speed, (float(q_pos.min()), float(q_pos.max())),
                     (float(q_neg.min()), float(q_neg.max())))
                )
                continue
            nb = int(np.clip(np.ceil((hi - lo) / bin_width), 1, max_bins))
            edges = np.linspace(lo, hi, nb + 1)

            def bin_mean(p_list):
                q = np.concatenate([p.q for p in p_list])
                tau = np.concatenate([p.tau for p in p_list])
                inside = (q >= lo) & (q <= hi)
                k = np.clip(np.searchsorted(edges, q[inside], side="right") - 1, 0, nb - 1)
                count = np.bincount(k, minlength=nb)
                total = np.bincount(k, weights=tau[inside], minlength=nb)
                with np.errstate(invalid="ignore", divide="ignore"):
                    return total / count, count

            tp, cp_ = bin_mean(pos)
            tn, cn = bin_mean(neg)
            both = (cp_ > 0) & (cn > 0)
            if not both.any():
                continue
            centres = 0.5 * (edges[:-1] + edges[1:])[both]
            qs.append(centres)
            diffs.append(0.5 * (tp - tn)[both])
            sums.append(0.5 * (tp + tn)[both])
            j = pos[0].joint_names.index(pos[0].joint)
            base = 0.5 * (np.mean([p.config for p in pos], axis=0) + np.mean([p.config for p in neg], axis=0))
            cfg = np.tile(base, (centres.size, 1))
            cfg[:, j] = centres
            configs.append(cfg)
            used += len(pos) + len(neg)
        if not any_pair:
            report.unpaired_levels.append(speed)
            continue
        if not diffs:
            continue
        d = np.concatenate(diffs)
        report.levels.append(
            SpeedLevel(
                speed=speed,
                friction=float(np.mean(d)),
                spread=float(np.std(d, ddof=1)) if d.size > 1 else 0.0,
                n_plateaus=used,
                n_bins=int(d.size),
                q=np.concatenate(qs),
                difference=d,
                half_sum=np.concatenate(sums),
                config=np.concatenate(configs),
            )
        )
    report.levels.sort(key=lambda lv: lv.speed)
    return report
