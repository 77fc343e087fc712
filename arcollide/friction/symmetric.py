"""Symmetric difference and half-sum of paired passes (paper eq. 11).

At the same position and speed the gravity torque of a joint is the same in
both directions and friction is odd, so for passes at ``+v`` and ``-v``

    friction  tau_F(v) = (tau+ - tau-) / 2
    gravity   g(q)     = (tau+ + tau-) / 2.

Passes are first grouped into *speed levels* (speeds within a relative gap of
each other, pooled over every log of the joint). Within a level, a positive
pass is paired one-to-one with a negative pass of the same log and the same
configuration of the other joints (their gravity differs otherwise), the one
covering most nearly the same position range; passes left without a partner
(a repositioning move at a similar speed) are not used. Each pair's torque is
averaged over the bins of a position grid on the range both passes cover; the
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
    raw_friction : float
        ``friction`` before position normalization (see
        :func:`normalize_positions`), N m; equal to it where none was applied.
    position_factor : float
        ``1 + mean relative friction ripple`` over this level's positions
        against the reference range (1.0: not normalized).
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
    raw_friction: float = float("nan")
    position_factor: float = 1.0

    def __post_init__(self) -> None:
        if not np.isfinite(self.raw_friction):
            self.raw_friction = self.friction

    @property
    def position_range(self) -> float:
        """Width of the covered position range, rad."""
        return float(self.q.max() - self.q.min()) if self.q.size else 0.0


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


def _match(pos: list[Plateau], neg: list[Plateau], min_overlap: float, speed_tol: float = 0.05):
    """One-to-one pairs of passes that cover the most common position range.

    Greedy on the overlap's share of the two ranges' union (1 for passes over
    the same range), so a lone pass at a similar speed (a repositioning
    move, say) is left out instead of being averaged in. Partners differ in
    speed by at most ``speed_tol`` (relative).
    """
    cands = []
    for i, a in enumerate(pos):
        for k, b in enumerate(neg):
            if abs(a.speed - b.speed) > speed_tol * 0.5 * (a.speed + b.speed):
                continue
            lo = max(a.q.min(), b.q.min())
            hi = min(a.q.max(), b.q.max())
            if hi - lo < min_overlap:
                continue
            union = max(a.q.max(), b.q.max()) - min(a.q.min(), b.q.min())
            cands.append(((hi - lo) / union, i, k, float(lo), float(hi)))
    cands.sort(key=lambda c: -c[0])
    taken_p, taken_n, out = set(), set(), []
    for _, i, k, lo, hi in cands:
        if i in taken_p or k in taken_n:
            continue
        taken_p.add(i)
        taken_n.add(k)
        out.append((pos[i], neg[k], lo, hi))
    return out


def _pair_bins(a: Plateau, b: Plateau, lo: float, hi: float, bin_width: float, max_bins: int):
    """Bin centres, difference, half-sum and configurations of one pair."""
    nb = int(np.clip(np.ceil((hi - lo) / bin_width), 1, max_bins))
    edges = np.linspace(lo, hi, nb + 1)

    def bin_mean(p: Plateau):
        inside = (p.q >= lo) & (p.q <= hi)
        k = np.clip(np.searchsorted(edges, p.q[inside], side="right") - 1, 0, nb - 1)
        count = np.bincount(k, minlength=nb)
        total = np.bincount(k, weights=p.tau[inside], minlength=nb)
        with np.errstate(invalid="ignore", divide="ignore"):
            return total / count, count

    tp, cp_ = bin_mean(a)
    tn, cn = bin_mean(b)
    both = (cp_ > 0) & (cn > 0)
    if not both.any():
        return None
    centres = 0.5 * (edges[:-1] + edges[1:])[both]
    j = a.joint_names.index(a.joint)
    cfg = np.tile(0.5 * (a.config + b.config), (centres.size, 1))
    cfg[:, j] = centres
    return centres, 0.5 * (tp - tn)[both], 0.5 * (tp + tn)[both], cfg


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
        contexts: dict[tuple, list[Plateau]] = {}
        for p in members:
            contexts.setdefault(_context_key(p, config_tol), []).append(p)
        qs, diffs, sums, configs, used = [], [], [], [], []
        any_both = False
        for ctx_members in contexts.values():
            pos = [p for p in ctx_members if p.direction > 0]
            neg = [p for p in ctx_members if p.direction < 0]
            if not pos or not neg:
                continue
            any_both = True
            pairs = _match(pos, neg, min_overlap)
            if not pairs:
                a, b = pos[0], neg[0]
                report.no_overlap.append(
                    (float(np.mean([a.speed, b.speed])), (float(a.q.min()), float(a.q.max())),
                     (float(b.q.min()), float(b.q.max())))
                )
            for a, b, lo, hi in pairs:
                got = _pair_bins(a, b, lo, hi, bin_width, max_bins)
                if got is None:
                    continue
                qs.append(got[0])
                diffs.append(got[1])
                sums.append(got[2])
                configs.append(got[3])
                used += [a, b]
        if not diffs:
            if not any_both:
                report.unpaired_levels.append(float(np.mean([p.speed for p in members])))
            continue
        d = np.concatenate(diffs)
        report.levels.append(
            SpeedLevel(
                speed=float(np.mean([p.speed for p in used])),
                friction=float(np.mean(d)),
                spread=float(np.std(d, ddof=1)) if d.size > 1 else 0.0,
                n_plateaus=len(used),
                n_bins=int(d.size),
                q=np.concatenate(qs),
                difference=d,
                half_sum=np.concatenate(sums),
                config=np.concatenate(configs),
            )
        )
    report.levels.sort(key=lambda lv: lv.speed)
    return report


def normalize_positions(
    levels: Sequence[SpeedLevel],
    viscous: float,
    wide_fraction: float = 0.5,
    min_reference_range: float = 0.2,
    bin_width: float = 0.01,
    smooth_bins: int = 5,
    max_factor: float = 0.2,
) -> bool:
    """Put levels that cover a short position range on the wide levels' reference.

    Friction of a real joint changes a little with position (a harmonic drive
    rubs harder at some wave-generator angles), and sweeps often cover a short
    range at low speed to stay short. A slow level then measures friction at
    one spot while the fast levels average over a wide range, which bends the
    fitted curve. The wide levels show the position profile: their per-bin
    symmetric difference relative to the level's Coulomb part ``f - viscous v``
    gives ``1 + r(q)``, pooled over wide levels and smoothed. Each short level's
    Coulomb part is divided by the profile's mean over its positions, i.e.
    moved to the mean over the reference range; the viscous part is kept.

    Parameters
    ----------
    levels : sequence of SpeedLevel
        Levels of one joint; modified in place (``friction``,
        ``raw_friction``, ``position_factor``).
    viscous : float
        Viscous coefficient of a preliminary fit, N m s/rad.
    wide_fraction : float
        Levels covering at least this fraction of the widest range are the
        reference; the others are normalized.
    min_reference_range : float
        No normalization when the widest range is shorter, rad.
    bin_width : float
        Profile resolution, rad.
    smooth_bins : int
        Moving-average width of the profile, bins.
    max_factor : float
        Largest relative correction applied; a larger one is not trusted and
        the level is left as measured.

    Returns
    -------
    bool
        Whether any level was normalized.
    """
    if not levels:
        return False
    widest = max(lv.position_range for lv in levels)
    if widest < min_reference_range:
        return False
    wide = [lv for lv in levels if lv.position_range >= wide_fraction * widest]
    narrow = [lv for lv in levels if lv.position_range < wide_fraction * widest]
    if len(wide) < 2 or not narrow:
        return False
    qs, rel = [], []
    for lv in wide:
        coulomb = lv.raw_friction - viscous * lv.speed
        # A level that is nearly all viscous says little about the ripple.
        if coulomb < 0.2 * abs(lv.raw_friction):
            continue
        qs.append(lv.q)
        rel.append((lv.difference - lv.raw_friction) / coulomb)
    if len(qs) < 2:
        return False
    q = np.concatenate(qs)
    r = np.concatenate(rel)
    edges = np.arange(q.min(), q.max() + bin_width, bin_width)
    nb = max(1, edges.size - 1)
    k = np.clip(np.searchsorted(edges, q, side="right") - 1, 0, nb - 1)
    count = np.bincount(k, minlength=nb)
    total = np.bincount(k, weights=r, minlength=nb)
    ok = count > 0
    centres = (0.5 * (edges[:-1] + edges[1:]))[:nb][ok]
    profile = total[ok] / count[ok]
    if profile.size >= smooth_bins:
        pad = smooth_bins // 2
        profile = np.convolve(np.pad(profile, pad, mode="edge"), np.ones(smooth_bins) / smooth_bins,
                              mode="valid")[: centres.size]
    changed = False
    for lv in narrow:
        if lv.q.min() < centres.min() or lv.q.max() > centres.max():
            continue
        c = float(np.mean(np.interp(lv.q, centres, profile)))
        if abs(c) > max_factor:
            continue
        coulomb = lv.raw_friction - viscous * lv.speed
        lv.friction = coulomb / (1.0 + c) + viscous * lv.speed
        lv.position_factor = 1.0 + c
        changed = True
    return changed
