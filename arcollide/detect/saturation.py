"""Drive saturation as a condition of its own: suppressed criteria and saturation events.

While a drive is at its torque limit the controller does not track: the arm
lags its target or runs ahead of it (a saturated shoulder lets the arm fall
faster than planned), and the measured torque is the limit, not what the
motion needs. The rate residual then shows the arm's unplanned motion
through every model error (on a real arm, rates ten times a tuned threshold)
and carries no information about contact, on that joint or, through the
dynamic coupling, on any other. So while any joint is at its limit
(:func:`arcollide.logs.saturation.at_limit`: ``|tau_m| >= (1 - margin)
tau_max``) and for ``hold_s`` after, every collision criterion is suppressed
for the whole arm, hard, whatever the gate; each such stretch is reported as
an event with ``"signal": "saturation"`` so it stays visible, and
``evaluate`` counts it neither as a detection nor as a false alarm.

A real clamp is not hidden by it: a contact adds its torque to what the
drive must give, so the residual and its rate rise from the contact's onset,
while the drive reaches its limit only once the controller, reacting to the
tracking error the contact causes, has used up the headroom between the
motion's torque and the limit. The detectors' thresholds are a few per cent
of the limit (residual 3-30 N m against 150-330 N m); a joint already within
``margin`` of its limit before the contact is the exception.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from arcollide._columns import any_columns
from arcollide.detect.gates import hold
from arcollide.logs.saturation import at_limit, episodes, has_limits

SIGNAL = "saturation"
"""The ``signal`` of a saturation event (collision events name their criterion)."""


@dataclass(frozen=True, eq=False)
class Saturation:
    """Drive saturation on one log.

    Attributes
    ----------
    at_limit : ndarray of bool, shape (N, n)
        Samples where a joint is at its limit.
    suppressed : ndarray of bool, shape (N,)
        Samples where the collision criteria are suppressed: some joint at
        its limit, or was within the last ``hold_s``.
    tau_m : ndarray, shape (N, n)
        Measured torque, N m.
    tau_max : ndarray, shape (n,)
        Effort limits, N m (``inf``: none).
    """

    at_limit: np.ndarray
    suppressed: np.ndarray
    tau_m: np.ndarray
    tau_max: np.ndarray


def saturation(t: np.ndarray, tau_m: np.ndarray, tau_max: np.ndarray | None, margin: float,
               hold_s: float) -> Saturation | None:
    """The saturation condition of one log; None when no joint has an effort limit.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    tau_m : ndarray, shape (N, n)
        Measured joint torque, N m.
    tau_max : ndarray, shape (n,) or None
        Effort limits, N m (``inf`` or not positive: no limit).
    margin : float
        Fraction of the limit below it that counts as at the limit, in [0, 1).
    hold_s : float
        Time after the last sample at a limit that stays suppressed, s >= 0:
        long enough for the observer (time constant 1/K) and rate filter to
        forget the unplanned motion, and the controller to catch up.

    Returns
    -------
    Saturation or None
    """
    if not has_limits(tau_max):
        return None
    lim = np.asarray(tau_max, dtype=np.float64)
    limited = at_limit(tau_m, lim, margin)
    return Saturation(limited, hold(t, any_columns(limited), hold_s), tau_m, lim)


def saturation_events(t: np.ndarray, sat: Saturation, joint_names: Sequence[str]) -> list[dict]:
    """One event per stretch of suppressed samples, in the one event format.

    ``t`` is the first sample at a limit, ``t_end`` the last suppressed one
    (the hold included), ``joints`` the joints at their limit in the
    stretch, ``peak`` the largest ``|tau_m| / tau_max`` over them (1 = at
    the limit), ``link`` None.
    """
    out = []
    first, last = episodes(sat.suppressed)
    for a, b in zip(first, last):
        sl = slice(a, b + 1)
        joints = np.flatnonzero(sat.at_limit[sl].any(axis=0))
        ratio = np.abs(sat.tau_m[sl][:, joints]) / sat.tau_max[joints]
        out.append({
            "t": float(t[a]),
            "joints": [joint_names[j] for j in joints],
            "signal": SIGNAL,
            "peak": float(ratio.max()) if ratio.size else 0.0,
            "link": None,
            "t_end": float(t[b]),
        })
    return out


def collision_events(events: Sequence[dict]) -> list[dict]:
    """The events that are collision detections (every event but saturation)."""
    return [e for e in events if e["signal"] != SIGNAL]


def saturation_count(events: Sequence[dict]) -> int:
    """Number of saturation events."""
    return sum(1 for e in events if e["signal"] == SIGNAL)
