"""Presliding distance per joint, estimated from collision-free logs.

The ``presliding`` standstill setting (:meth:`LogTerms.friction_torque`)
turns friction through reversals and stops over a joint displacement, the
presliding distance. The steady friction curve from ``fit-friction`` says
nothing about it; the observer does: with the wrong distance every
reversal and stop leaves a torque pulse in the residual, and the pulse is
what the rate residual sees. So the distance is the one that makes the rate
residual smallest (RMS over collision-free samples), found per joint (the
observer is decoupled per joint once its input is known) by a coarse
log-spaced grid and a golden-section refinement.

The rate residual is used rather than the residual itself because it is
insensitive to the slowly varying rigid-body model error, which would
otherwise pull the estimate.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from arcollide.detect import filters
from arcollide.detect.pipeline import LogTerms
from arcollide.errors import DetectError

GRID_RAD = np.geomspace(1e-5, 1e-2, 11)
"""Coarse grid of presliding distances searched, rad (a factor 2 apart)."""
GOLDEN_STEPS = 6
"""Golden-section steps inside the best grid bracket (bracket 4x -> within ~5 %)."""
CRITERION_GAIN = 100.0
"""Observer gain of the criterion, 1/s."""
CRITERION_FILTER_S = 0.02
"""Rate filter T of the criterion, s."""
EDGE_RATIO = float((GRID_RAD[1] / GRID_RAD[0]) ** (((np.sqrt(5.0) - 1.0) / 2.0) ** GOLDEN_STEPS))
"""An estimate within this factor of the first or last grid point is at an end of the search range: the
bracket the golden section leaves next to an end of the grid is this wide (about 4 %)."""
MAX_SAMPLES = 360_000
"""Quiet samples used at most (over all logs, in order): six minutes at 1 kHz hold
hundreds of reversals, more only costs time."""


@dataclass
class PreslidingEstimate:
    """Estimated presliding distance per joint.

    Attributes
    ----------
    joint_names : tuple of str
    distance : ndarray, shape (n,)
        Presliding distance in rad.
    grid : ndarray, shape (m,)
        Coarse grid searched, rad.
    rms_rate : ndarray, shape (m, n)
        RMS rate residual over the quiet samples at each grid distance, N m/s.
    best_rms_rate : ndarray, shape (n,)
        The same at :attr:`distance`, N m/s.
    samples : int
        Quiet samples the criterion used.
    """

    joint_names: tuple[str, ...]
    distance: np.ndarray
    grid: np.ndarray
    rms_rate: np.ndarray
    best_rms_rate: np.ndarray
    samples: int

    def as_table(self) -> dict[str, float]:
        """``joint -> distance`` [rad] for a detector file."""
        return {j: float(d) for j, d in zip(self.joint_names, self.distance)}

    def search_edges(self) -> dict[str, str]:
        """``joint -> "top" or "bottom"`` for the joints whose estimate is at an end of the search range."""
        edges = {j: search_edge(d, self.grid) for j, d in zip(self.joint_names, self.distance)}
        return {j: e for j, e in edges.items() if e}

    def warnings(self) -> list[str]:
        """One warning per joint whose estimate is at an end of the search range."""
        return [edge_warning(j, float(d), self.grid) for j, d in zip(self.joint_names, self.distance)
                if search_edge(float(d), self.grid)]

    def summary(self) -> dict:
        """Plain dict (JSON): distances in rad, criterion in N m/s."""
        return {
            "distance_rad": self.as_table(),
            "rms_rate_at_distance": {j: float(v) for j, v in zip(self.joint_names, self.best_rms_rate)},
            "grid_rad": [float(g) for g in self.grid],
            "samples": int(self.samples),
            "at_search_edge": self.search_edges(),
            "warnings": self.warnings(),
        }


def search_edge(distance: float, grid: np.ndarray = GRID_RAD) -> str:
    """``"top"`` or ``"bottom"`` when a presliding distance (rad) is at an end of the searched grid, else ``""``.

    At an end the criterion was still falling (or flat) where the search
    stopped: the value is where the search ran out, not a minimum.
    """
    if distance >= grid[-1] / EDGE_RATIO:
        return "top"
    if distance <= grid[0] * EDGE_RATIO:
        return "bottom"
    return ""


def edge_warning(joint: str, distance: float, grid: np.ndarray = GRID_RAD) -> str:
    """The warning for a presliding distance (rad) at an end of the searched range ("" inside it)."""
    edge = search_edge(distance, grid)
    if not edge:
        return ""
    span = f"{grid[0] * 1e3:g}-{grid[-1] * 1e3:g} mrad"
    if edge == "top":
        return (f"presliding distance of {joint} is {distance * 1e3:.3g} mrad, the top of the range searched "
                f"({span}): the rate residual still fell there, so the distance may be larger; the friction "
                f"through {joint}'s reversals and stops is not settled")
    return (f"presliding distance of {joint} is {distance * 1e3:.3g} mrad, the bottom of the range searched "
            f"({span}): the rate residual still fell there or is flat (a joint that never reverses or "
            "stops); the distance is not settled")


def sum_squares(items: Sequence[tuple[LogTerms, np.ndarray]], distance: np.ndarray) -> np.ndarray:
    """Sum over quiet samples of the squared rate residual per joint, (N m/s)^2 (n,).

    ``items``: per log its terms and the (N, n) bool samples that count; ``distance``: presliding
    distance per joint, rad.
    """
    n = distance.size
    total = np.zeros(n)
    gains = np.full(n, CRITERION_GAIN)
    for terms, quiet in items:
        state = filters.presliding_state(terms.presliding_travel(), distance)
        # Not through terms.friction_torque: its cache would keep one array per trial distance.
        tau_f = terms.friction.presliding_torque(list(terms.joint_names), terms.dq, state)
        u = filters.observer_input(terms.tau_m, tau_f, terms.coriolis_t, terms.gravity)
        _, rate = filters.observer_and_rate(terms.t, terms.p, u, gains, CRITERION_FILTER_S)
        total += np.sum(np.where(quiet, rate, 0.0) ** 2, axis=0)
    return total


def budgeted(quiet: np.ndarray, shape: tuple[int, int], remaining: int) -> np.ndarray:
    """A log's quiet samples (N,) or (N, n) as (N, n), cut after its first ``remaining`` quiet samples."""
    quiet = np.asarray(quiet, dtype=bool)
    if quiet.ndim == 1:
        quiet = quiet[:, None]
    quiet = np.broadcast_to(quiet, shape).copy()
    # the budget counts quiet samples: logs mostly inside label windows do not use it up
    quiet[np.cumsum(quiet[:, 0]) > int(remaining)] = False
    return quiet


def estimate_presliding(
    logs: Iterable[tuple[LogTerms, np.ndarray]], max_samples: int = MAX_SAMPLES,
) -> PreslidingEstimate:
    """Presliding distance per joint that minimizes the quiet-time rate residual.

    Parameters
    ----------
    logs : iterable of (LogTerms, ndarray)
        Per log, its model terms (same joints, robot and friction for all)
        and the samples that count, bool (N,) or (N, n): collision-free and
        past the observer's start-up. Consumed only until ``max_samples``
        quiet samples are reached, so a generator that prepares logs on demand prepares
        no more than needed.
    max_samples : int
        Quiet samples looked at, over all logs in order.

    Returns
    -------
    PreslidingEstimate

    Raises
    ------
    DetectError
        No log, or no quiet sample in them (nothing to estimate from). A
        joint that never reverses gives a flat criterion; its distance is
        then the grid point the search ends on and does not matter.
    """
    items: list[tuple[LogTerms, np.ndarray]] = []
    used = 0
    for terms, quiet in logs:
        quiet = budgeted(quiet, terms.tau_m.shape, int(max_samples) - used)
        items.append((terms, quiet))
        used += int(quiet[:, 0].sum())
        if used >= max_samples:
            break
    if not items:
        raise DetectError("presliding estimate: no log given")
    names = tuple(items[0][0].joint_names)
    samples = int(sum(q[:, 0].sum() for _, q in items))
    return search_presliding(lambda d: sum_squares(items, d), names, samples)


def search_presliding(sums_of: Callable[[np.ndarray], np.ndarray], joint_names: Sequence[str],
                      samples: int) -> PreslidingEstimate:
    """The search of :func:`estimate_presliding` over a criterion computed elsewhere.

    Parameters
    ----------
    sums_of : callable
        Presliding distance per joint (n,) in rad -> :func:`sum_squares` over
        the quiet samples, (n,) in (N m/s)^2 (a caller may sum it over logs
        held in other processes).
    joint_names : sequence of str
    samples : int
        Quiet samples the sums are over.

    Raises
    ------
    DetectError
        No quiet sample.
    """
    names = tuple(joint_names)
    n = len(names)
    if samples == 0:
        raise DetectError("presliding estimate: the logs have no collision-free sample to estimate from")

    grid = GRID_RAD
    sums = np.array([sums_of(np.full(n, d)) for d in grid])
    best = np.argmin(sums, axis=0)
    # Golden section in log distance inside the bracket around each joint's best grid point.
    lo = np.log(grid[np.maximum(best - 1, 0)])
    hi = np.log(grid[np.minimum(best + 1, grid.size - 1)])
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    a = hi - ratio * (hi - lo)
    b = lo + ratio * (hi - lo)
    fa, fb = sums_of(np.exp(a)), sums_of(np.exp(b))
    for _ in range(GOLDEN_STEPS):
        left = fa < fb  # per joint: the minimum lies in [lo, b]
        hi = np.where(left, b, hi)
        lo = np.where(left, lo, a)
        new_a = np.where(left, hi - ratio * (hi - lo), b)
        new_b = np.where(left, a, lo + ratio * (hi - lo))
        f_trial = sums_of(np.exp(np.where(left, new_a, new_b)))
        fa, fb = np.where(left, f_trial, fb), np.where(left, fa, f_trial)
        a, b = new_a, new_b
    refined = np.exp(np.where(fa < fb, a, b))
    f_refined = np.minimum(fa, fb)
    grid_best = grid[best]
    f_grid = sums[best, np.arange(n)]
    distance = np.where(f_refined <= f_grid, refined, grid_best)
    best_sum = np.minimum(f_refined, f_grid)
    return PreslidingEstimate(
        joint_names=names, distance=distance, grid=grid.copy(),
        rms_rate=np.sqrt(sums / samples), best_rms_rate=np.sqrt(best_sum / samples), samples=samples,
    )
