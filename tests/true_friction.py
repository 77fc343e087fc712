"""The simulated true arm's steady-state friction as a friction file would hold it.

What ``fit-friction`` would find from perfect sweeps of that arm: its LuGre
steady-state curve as the Stribeck model, per joint. Tests that are about
tuning and detection, not friction identification, start from it.
"""

from __future__ import annotations

from arcollide.friction import FrictionSet, JointFriction


def true_steady_friction(robot) -> FrictionSet:
    """The :class:`~arcollide.sim.TrueRobot`'s steady-state friction per joint of its nominal model."""
    fr = robot.friction
    return FrictionSet({name: JointFriction(name, "stribeck", {"Fc": fr.fc[j], "Fs": fr.fs[j], "vs": fr.vs[j],
                                                               "delta": fr.delta[j], "sigma2": fr.sigma2[j]})
                        for j, name in enumerate(robot.nominal.joint_names)})
