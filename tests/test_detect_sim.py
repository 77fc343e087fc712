"""Signals on a simulated log: perturbed robot (20 % inertial error, unknown payload).

The detector is given the *nominal* model and the true friction curve
(steady-state LuGre as a Stribeck model), as a user with a good friction
file and an imperfect rigid-body model would be.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arcollide.detect import DetectorConfig, GateSettings, compute_signals, prepare_log
from arcollide.detect.filters import first_order_lowpass
from arcollide.detect.gates import hold
from arcollide.friction import FrictionSet, JointFriction
from arcollide.robot import load_robot
from arcollide.sim import PHASES, Perturbation, make_true_robot, motion_phases, simulate_collision_log

ROBOT = Path(__file__).resolve().parents[1] / "configs" / "ar10.toml"
GAIN = 50.0


@pytest.fixture(scope="module")
def sim_signals():
    model = load_robot(ROBOT)
    robot = make_true_robot(model, Perturbation(mass_error=0.2, inertia_error=0.2), robot_seed=4)
    # strong contacts, three of them in constant motion (where the model error
    # changes slowly, so the change of r is the contact's)
    sim = simulate_collision_log(robot, duration=20.0, n_collisions=6, seed=3, force_range=(40.0, 150.0))
    fr = robot.friction
    friction = FrictionSet({
        n: JointFriction(n, "stribeck", {"Fc": fr.fc[i], "Fs": fr.fs[i], "vs": fr.vs[i],
                                         "delta": fr.delta[i], "sigma2": fr.sigma2[i]})
        for i, n in enumerate(model.joint_names)
    })
    cfg = DetectorConfig(kind="rate+residual", gain=GAIN, thresholds={"rate": 300.0, "residual": 10.0},
                         standstill="deadband", deadband=0.01,
                         gate=GateSettings(kind="velocity_error", threshold=0.05, hold_s=0.2))
    terms = prepare_log(sim.log, model, friction)
    sig = compute_signals(terms, cfg)
    t = terms.t
    ext = np.stack([np.interp(t, sim.run.t, sim.run.tau_ext[:, j]) for j in range(model.n)], axis=1)
    ref = sim.reference
    phase = motion_phases(ref.t, ref.dq, ref.ddq)[np.clip(np.searchsorted(ref.t, t - 1e-4), 0, ref.t.size - 1)]
    in_collision = np.zeros(t.size, dtype=bool)
    for lab in sim.labels:
        in_collision |= (t >= lab["start"] - 0.05) & (t <= lab["end"] + 0.5)
    transition = np.isin(phase, [PHASES.index(p) for p in ("accelerating", "decelerating", "reversal")])
    near_transition = hold(t, transition, 0.3) | hold(-t[::-1], transition[::-1], 0.3)[::-1]
    return dict(t=t, sig=sig, ext=ext, phase=phase, labels=sim.labels, truth=sim.truth,
                in_collision=in_collision, transition=transition, near_transition=near_transition)


def test_residual_tracks_external_torque_after_filter_lag(sim_signals):
    s = sim_signals
    t, r = s["t"], s["sig"].residual
    # what r should be: the true external torque through K/(s + K)
    ext_f = first_order_lowpass(t, s["ext"], 1.0 / GAIN, y0=0.0)
    checked = 0
    for row in s["truth"]["collisions"]:
        # constant motion only: while accelerating or reversing the inertial
        # error times the contact's own acceleration adds to r, and at
        # standstill static friction takes up part of the contact torque
        # without any motion or motor torque change, so no observer sees it
        if row["phase"] != "constant" or row["peak_tau_ext_max"] < 5.0:
            continue
        w = (t >= row["start"]) & (t <= row["end"] + 5.0 / GAIN)
        j = int(np.argmax(np.abs(s["ext"][w]).max(axis=0)))
        before = np.searchsorted(t, row["start"]) - 1
        change = r[w, j] - r[before, j]  # r minus its model-error offset before contact
        peak = np.abs(ext_f[w, j]).max()
        assert np.abs(change - ext_f[w, j]).max() < 0.15 * peak + 2.0, row
        checked += 1
    assert checked >= 3


def test_free_motion_residual_nonzero_but_rate_quiet_away_from_starts_and_stops(sim_signals):
    s = sim_signals
    sig, free = s["sig"], ~s["in_collision"]
    # model error (inertia, payload, friction) leaves r visibly off zero in free motion
    assert np.percentile(np.abs(sig.residual[free]), 99, axis=0).max() > 3.0
    constant = (s["phase"] == PHASES.index("constant")) & ~s["near_transition"] & free
    assert constant.sum() > 1000
    quiet = np.percentile(np.abs(sig.rate[constant]), 99, axis=0).max()
    at_transitions = np.abs(sig.rate[s["near_transition"] & free]).max()
    assert quiet < 0.05 * at_transitions


def test_velocity_error_large_exactly_at_starts_stops_reversals(sim_signals):
    s = sim_signals
    e = np.abs(s["sig"].velocity_error).max(axis=1)
    free = ~s["in_collision"]
    constant = (s["phase"] == PHASES.index("constant")) & ~s["near_transition"] & free
    assert np.median(e[s["transition"] & free]) > 10 * np.median(e[constant])
    big = (e > 5 * np.percentile(e[constant], 99)) & free
    assert big.sum() > 100
    assert (big & s["near_transition"]).sum() / big.sum() > 0.8
