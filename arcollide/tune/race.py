"""The search in two rounds (``tune --race``): every candidate on a third of the training logs, the best on all.

Why: the statistics of a candidate on a log (:mod:`arcollide.tune.statistics`)
are the search's cost, and nearly all of it goes into candidates that rank
far down on any share of the logs. The first round computes every drawn
candidate's statistics on every :data:`FIRST_ROUND_EVERY`-th training log
and scores them there exactly as the whole search scores (thresholds from
those logs' quiet time, their collisions, leave-one-log-out over them). The
candidates kept (:func:`kept_indices`) are

* the best :data:`KEEP_SHARE` of the ranking, at least :data:`KEEP_LEAST`;
* the best :data:`KEEP_PER_GROUP` of each family and rate estimate, so the
  ablation's families, the rate filter choices and the per-joint choice's
  seeds (:data:`arcollide.tune.perjoint.SEEDS_PER_GROUP` per group, fewer
  than these) are each represented by their own best;
* with each of those, the drawn candidates that differ from it only in gain
  and rate filter: the per-joint choice composes such a group
  (:func:`arcollide.tune.perjoint.compose_per_joint`) as it composes a
  seed's variants, from every member.

The second round computes the kept candidates on the other logs. From there
on the search is the one-round search on all training logs: thresholds,
scores and ranking of the kept candidates, the per-joint choice's seeds
picked from that ranking and their gain and filter variants computed on
every log, the composites, the exact check. A kept candidate's figures are
exactly those the one-round search gives it, and where the one-round
search's seeds are among the kept, so are the composites. What the race
gives up is a candidate that ranks below the kept ones on the first third
and would have won on all logs; the default search scores every candidate
on every log.

The seeds are picked after the second round, not from the first round's
ranking (which would let their variants share the second round's pass):
on the realistic sensors of the benchmark, seeds from the first third alone
missed the per-joint composite the full search selects, and the detector
selected instead raised a held-out false alarm.

Why it is not the default: on the benchmark's realistic sensors (an hour of
collision-free logs, virtual collisions, 1000 candidates, 2 cores) the race
took 151 s against the full search's 225 s (before each rate filter ran once
per observer run; the full search now takes 138 s), and selected another detector:
105 of the 120 training collisions against 106, and one false alarm in the
40 held-out minutes where the full search's detector raised none (the
benchmark's bar). The full search's pick, a gain and filter per joint with a
target gate, ranked too low on the first third for any member of its group
to be kept.

With ``--race`` it runs when there are at least :data:`MIN_LOGS` training logs (the
first round then has at least two, so its leave-one-log-out ranking means
something) and more candidates than it would keep.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

FIRST_ROUND_EVERY = 3
"""The first round takes training logs 0, 3, 6, ... (in the order given): a third of them, spread
over the set as the user listed it."""
MIN_LOGS = 6
"""Fewest training logs the search races on."""
KEEP_SHARE = 0.1
"""Share of the first round's ranked candidates kept for the second."""
KEEP_LEAST = 50
"""Fewest candidates kept (a small search keeps its best 50 whatever its size)."""
KEEP_PER_GROUP = 6
"""Best candidates of each family and rate estimate kept beside the overall best."""


@dataclass(frozen=True)
class RacePlan:
    """Which training logs the first round runs on.

    Attributes
    ----------
    first : tuple of int
        Indices of the first round's logs.
    rest : tuple of int
        The other logs.
    """

    first: tuple[int, ...]
    rest: tuple[int, ...]


def why_not_raced(n_logs: int, n_candidates: int) -> str | None:
    """Why a search of ``n_logs`` training logs and ``n_candidates`` runs in one round (None: it races)."""
    if n_logs < MIN_LOGS:
        return f"{n_logs} training logs, fewer than the {MIN_LOGS} it needs"
    if n_candidates <= keep_count(n_candidates):
        return f"{n_candidates} candidates, no more than it would keep"
    return None


def race_plan(n_logs: int, n_candidates: int) -> RacePlan | None:
    """The first round's logs, or None when the search runs in one round (:func:`why_not_raced`)."""
    if why_not_raced(n_logs, n_candidates) is not None:
        return None
    first = tuple(range(0, n_logs, FIRST_ROUND_EVERY))
    return RacePlan(first, tuple(i for i in range(n_logs) if i % FIRST_ROUND_EVERY))


def spread_over_workers(n_logs: int) -> list[int]:
    """A worker number per training log such that the first round's logs, and the others, are dealt out in
    turn (for :class:`arcollide._parallel.ResidentGroups`; taken modulo the number of workers). Logs
    0, 1, 2, ... in turn would give every first-round log to one worker when there are three."""
    return [i // FIRST_ROUND_EVERY + i % FIRST_ROUND_EVERY for i in range(n_logs)]


def keep_count(n_candidates: int) -> int:
    """Candidates the first round keeps from its ranking, before the per-group best are added."""
    return max(KEEP_LEAST, int(round(KEEP_SHARE * n_candidates)))


def _group(cand) -> tuple[str, str]:
    return (cand.family, cand.rate_estimate if cand.uses_rate else "")


def kept_indices(ranked: Sequence, candidates: Sequence) -> list[int]:
    """Positions (in the drawn list, ascending) of the candidates the second round computes.

    Parameters
    ----------
    ranked : sequence of CandidateScore
        The first round's scores, best first (their ``index`` is the drawn position).
    candidates : sequence of Candidate
        The drawn candidates.
    """
    n_candidates = len(candidates)
    keep = {s.index for s in ranked[:keep_count(n_candidates)]}
    taken: dict[tuple[str, str], int] = {}
    for s in ranked:
        group = _group(s.candidate)
        if taken.get(group, 0) < KEEP_PER_GROUP:
            taken[group] = taken.get(group, 0) + 1
            keep.add(s.index)
    # a kept candidate's gain and filter siblings: the per-joint choice composes the whole group
    bases = {candidates[i].filter_base for i in keep if _composable(candidates[i])}
    keep |= {i for i, c in enumerate(candidates) if _composable(c) and c.filter_base in bases}
    return sorted(keep)


def _composable(cand) -> bool:
    return cand.uses_observer and not cand.per_joint_filters
