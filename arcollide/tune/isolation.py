"""Isolation in tuning: the link-set level calibrated on the training collisions, and the isolation figures.

The detector's link probabilities (:mod:`arcollide.detect.isolation`) rest on
a model of the noise and of where contacts happen; whether a set of a given
share of them holds the true link as often as that share says is a question
for data. Where the training labels name the link, tune takes the smallest
level of :data:`ISOLATION_LEVELS` whose sets hold the labelled link of at
least :data:`ISOLATION_COVERAGE` of the detected training collisions, so the
sets are as small as the training collisions allow. With fewer than
:data:`MIN_ISOLATION_LABELS` such collisions the default level stays.
"""

from __future__ import annotations

from collections.abc import Sequence

from arcollide.detect.isolation import ISOLATION_LEVEL, links_at_level

ISOLATION_LEVELS = (0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)
"""Levels tune chooses the link-set level from (shares of the link probability a set covers)."""
ISOLATION_COVERAGE = 0.95
"""Share of the detected training collisions whose labelled link the sets must hold."""
MIN_ISOLATION_LABELS = 10
"""Fewest detected training collisions with a labelled link to calibrate the level on: with fewer, one
collision more or less moves the coverage by more than the step between levels."""


def label_link(row: dict) -> int | None:
    """A label row's contact link (0-based), None when the labels do not say."""
    try:
        return int(row.get("link"))
    except (TypeError, ValueError):
        return None


def _calibration_rows(rows: Sequence[dict]) -> list[dict]:
    return [r for r in rows if r.get("detected") and r.get("link_probability") is not None
            and label_link(r) is not None]


def calibrated_level(rows: Sequence[dict]) -> float:
    """The smallest level of :data:`ISOLATION_LEVELS` whose sets hold the labelled link often enough.

    Parameters
    ----------
    rows : sequence of dict
        Label rows of the training logs (``evaluate``'s, with ``link`` and the
        first matching event's ``link_probability``).

    Returns
    -------
    float
        The level; :data:`~arcollide.detect.isolation.ISOLATION_LEVEL` with
        too few rows, the largest level where none is enough.
    """
    usable = _calibration_rows(rows)
    if len(usable) < MIN_ISOLATION_LABELS:
        return ISOLATION_LEVEL
    for level in ISOLATION_LEVELS:
        held = sum(label_link(r) in links_at_level(r["link_probability"], level) for r in usable)
        if held >= ISOLATION_COVERAGE * len(usable):
            return level
    return ISOLATION_LEVELS[-1]


def relabel_links(rows: Sequence[dict], level: float) -> None:
    """Each row's ``links_estimate`` (and ``link_estimate``, its most distal link) at another level, in place."""
    for r in rows:
        if r.get("link_probability") is not None:
            r["links_estimate"] = links_at_level(r["link_probability"], level)
            r["link_estimate"] = r["links_estimate"][-1]


def isolation_figures(rows: Sequence[dict]) -> dict | None:
    """Over the detected collisions whose labels give the link: ``n``, ``link_in_set``, ``single_link``."""
    known = [r for r in rows if r.get("detected") and r.get("links_estimate") and label_link(r) is not None]
    if not known:
        return None
    return {"n": len(known), "link_in_set": sum(label_link(r) in r["links_estimate"] for r in known),
            "single_link": sum(len(r["links_estimate"]) == 1 for r in known)}
