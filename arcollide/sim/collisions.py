"""Contact forces on the links: where, when, how hard, and their joint torques.

A collision is a force ``F(t)`` (N, world frame, fixed direction) at a point
fixed on one link. Its joint torque is ``tau_ext = J_c(q)^T F`` with
``J_c`` the point's linear Jacobian (:func:`arcollide.robot.dynamics.point_jacobian`).

Kinds:

* ``impact``: a hard hit, half-sine force of 10 to 50 ms;
* ``push``: a hand pressing the arm, 0.2 to 2 s, raised-cosine rise and fall
  over a quarter of the duration each, flat between.

Peak forces are drawn log-uniformly from 5 to 150 N by default.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from arcollide.errors import SimError
from arcollide.logs.phases import PHASES
from arcollide.robot.model import RobotModel

KINDS = ("impact", "push")


@dataclass(frozen=True)
class Collision:
    """One contact event.

    Attributes
    ----------
    start : float
        Onset in s on the simulation clock.
    duration : float
        Length in s.
    kind : str
        ``"impact"`` or ``"push"``.
    link : int
        0-based link index (the body moved by joint ``link``).
    point : ndarray, shape (3,)
        Contact point in the link frame in m.
    site : str
        Where on the arm (``end_effector``, ``behind_joint_4``, ...).
    peak_force : float
        Largest force magnitude in N.
    direction : ndarray, shape (3,)
        Unit force direction in the world frame.
    """

    start: float
    duration: float
    kind: str
    link: int
    point: np.ndarray
    site: str
    peak_force: float
    direction: np.ndarray

    @property
    def end(self) -> float:
        """End time in s."""
        return self.start + self.duration

    def magnitude(self, t) -> np.ndarray:
        """Force magnitude in N at times t (s); zero outside the event."""
        tau = (np.asarray(t, dtype=float) - self.start) / self.duration
        inside = (tau >= 0.0) & (tau <= 1.0)
        if self.kind == "impact":
            shape = np.sin(np.pi * np.clip(tau, 0.0, 1.0))
        else:
            rise = 0.25
            edge = np.minimum(np.clip(tau, 0.0, 1.0), np.clip(1.0 - tau, 0.0, 1.0)) / rise
            shape = np.where(edge >= 1.0, 1.0, 0.5 * (1.0 - np.cos(np.pi * np.clip(edge, 0.0, 1.0))))
        return np.where(inside, self.peak_force * shape, 0.0)


def contact_sites(model: RobotModel, radius: float = 0.05) -> list[dict]:
    """Candidate contact places on a 6-joint arm, points in link frames.

    Sites (with the weight of being chosen): ``end_effector`` (0.45; the
    tool point 5 cm out from the flange), ``behind_joint_4`` (0.25; on the
    forearm just before joint 4, as the paper's collision 3), ``upper_arm``
    (0.15) and ``wrist`` (0.15). Points on a segment lie ``radius`` m off the
    line between consecutive joint origins (the link's surface).
    """
    from arcollide.robot.dynamics import flange_pose, link_poses

    q0 = np.zeros(model.n)
    poses = link_poses(model, q0)
    flange = flange_pose(model, q0)
    origins = [poses[i, :3, 3] for i in range(model.n)] + [flange[:3, 3]]
    last = model.n - 1
    tool_point = np.linalg.solve(poses[last], flange @ np.array([0.0, 0.0, 0.05, 1.0]))[:3]
    sites = [{"site": "end_effector", "link": last, "range": None, "point": tool_point, "weight": 0.45}]
    if model.n >= 4:
        sites.append({"site": "behind_joint_4", "link": 2, "range": (0.7, 0.95), "weight": 0.25})
        sites.append({"site": "upper_arm", "link": 1, "range": (0.3, 0.8), "weight": 0.15})
        sites.append({"site": "wrist", "link": min(4, last), "range": (0.2, 0.8), "weight": 0.15})
    for s in sites:
        if s["range"] is None:
            continue
        i = s["link"]
        a = origins[i]
        # next distinct origin along the chain gives the segment's direction
        b = next((o for o in origins[i + 1 :] if np.linalg.norm(o - a) > 1e-3), a + poses[i, :3, 2] * 0.1)
        s["segment"] = (a, b, poses[i])
    return sites


def _site_point(site: dict, rng: np.random.Generator, radius: float) -> np.ndarray:
    if site["range"] is None:
        return np.asarray(site["point"], dtype=float)
    a, b, pose = site["segment"]
    axis = b - a
    length = np.linalg.norm(axis)
    axis = axis / length
    perp = rng.normal(size=3)
    perp -= perp @ axis * axis
    perp /= np.linalg.norm(perp)
    world = a + rng.uniform(*site["range"]) * (b - a) + radius * perp
    return (np.linalg.inv(pose) @ np.append(world, 1.0))[:3]


def schedule_collisions(
    rng: np.random.Generator,
    model: RobotModel,
    ref,
    phases: np.ndarray,
    n_collisions: int,
    force_range: tuple[float, float] = (5.0, 150.0),
    impact_fraction: float = 0.5,
    gap: float = 1.5,
) -> list[Collision]:
    """Draw ``n_collisions`` events at random times, places and motion phases.

    The time from 1.5 s to 3 s before the end is cut into one slot per event;
    in its slot, each event first draws a motion phase uniformly among the
    phases the reference has there, then an onset in that phase, so
    collisions during acceleration, reversal and standstill are as common as
    the rest. Events keep ``gap`` s apart. Force
    directions are random, turned against the contact point's motion when it
    moves faster than 5 cm/s.

    Raises
    ------
    SimError
        If the log is too short for that many collisions.
    """
    from arcollide.robot.dynamics import point_jacobian

    lo_force, hi_force = force_range
    if not 0 < lo_force <= hi_force:
        raise SimError(f"force range must satisfy 0 < low <= high, got {force_range}")
    t = ref.t
    duration = float(t[-1])
    need = n_collisions * (1.0 + gap) + 4.5
    if n_collisions and duration < need:
        raise SimError(
            f"{n_collisions} collisions need at least {need:.0f} s of log, duration is {duration:.0f} s"
        )
    sites = contact_sites(model)
    weights = np.array([s["weight"] for s in sites])
    weights /= weights.sum()
    # One slot of the usable time per event, so every event has room.
    first, last = 1.5, duration - 3.0
    slot = (last - first) / max(1, n_collisions)
    events: list[Collision] = []
    for i in range(n_collisions):
        kind = "impact" if rng.random() < impact_fraction else "push"
        room = slot - gap
        length = rng.uniform(0.010, 0.050) if kind == "impact" else rng.uniform(0.2, max(0.2, min(2.0, room)))
        lo = first + i * slot + (0.5 * gap if i else 0.0)
        hi = max(lo, first + (i + 1) * slot - 0.5 * gap - length)
        window = (t >= lo) & (t <= hi)
        present = [k for k in range(len(PHASES)) if np.any(window & (phases == k))]
        code = present[int(rng.integers(len(present)))]
        candidates = np.flatnonzero(window & (phases == code))
        k = int(rng.choice(candidates))
        start = round(float(t[k]), 6)  # whole microseconds: clean label files
        site = sites[int(rng.choice(len(sites), p=weights))]
        point = _site_point(site, rng, 0.05)
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        jac = point_jacobian(model, ref.q[k], site["link"], point)
        velocity = jac @ ref.dq[k]
        if np.linalg.norm(velocity) > 0.05 and direction @ velocity > 0:
            direction = -direction
        peak = float(np.exp(rng.uniform(np.log(lo_force), np.log(hi_force))))
        events.append(Collision(start, round(float(length), 6), kind, int(site["link"]), point, site["site"],
                                peak, direction))
    events.sort(key=lambda c: c.start)
    return events
