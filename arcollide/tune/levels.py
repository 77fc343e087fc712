"""One value per joint for each criterion, with the gate open and, for a soft gate, closed.

Thresholds and quiet-time maxima both have this shape: ``open[criterion]``
is (n,) in the signal's unit (N m/s for ``rate``, N m otherwise), and a soft
gate adds ``closed[criterion]`` for the samples where it is closed.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class CriterionLevels:
    """Per-criterion, per-joint values while the gate is open and (a soft gate) closed.

    Attributes
    ----------
    open : dict
        Criterion -> (n,) values, signal unit.
    closed : dict
        Criterion -> (n,) values where a soft gate is closed; empty for a hard
        gate or none, and for a criterion the gate does not apply to.
    """

    open: dict[str, np.ndarray]
    closed: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, criterion: str) -> np.ndarray:
        """The open value of a criterion."""
        return self.open[criterion]

    def __iter__(self) -> Iterator[str]:
        return iter(self.open)

    def scaled(self, factor: float) -> CriterionLevels:
        """Every value times ``factor``."""
        return CriterionLevels({c: v * factor for c, v in self.open.items()},
                               {c: v * factor for c, v in self.closed.items()})

    def equals(self, other: CriterionLevels) -> bool:
        """Same criteria, and every value equal."""
        return (self.open.keys() == other.open.keys() and self.closed.keys() == other.closed.keys()
                and all(np.array_equal(v, other.open[c]) for c, v in self.open.items())
                and all(np.array_equal(v, other.closed[c]) for c, v in self.closed.items()))
