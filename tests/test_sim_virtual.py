"""Virtual collisions: injected torque against an independent J^T F, the observer's +tau_ext, planning rules.

The clean synthetic log is built from the robot model itself (tau_m = inverse
dynamics), so its momentum-observer residual is the discretization error
only, and the change an injection makes to it can be compared with the
closed form ``K/(s + K)`` applied to the injected torque (scipy's lsim).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from arcollide.detect.filters import momentum_observer, observer_input
from arcollide.detect.pipeline import prepare_log
from arcollide.errors import SimError
from arcollide.friction import FrictionSet, JointFriction
from arcollide.logs import JointLog, read_log
from arcollide.logs.phases import PHASES
from arcollide.robot.dynamics import inverse_dynamics, point_position
from arcollide.sim.virtual import (
    VirtualCollision,
    VirtualGrid,
    force_profile,
    inject,
    log_phases,
    plan_passes,
    plan_virtual_collisions,
    trial_specs,
)

from .conftest import DATA

GAIN = 30.0  # observer gain of the residual test, 1/s


def _clean_log(model, duration=6.0, dt=1e-3) -> JointLog:
    t = np.arange(0.0, duration, dt)
    amp = np.array([0.4, 0.3, 0.3, 0.5, 0.5, 0.6])
    w = np.array([0.5, 0.4, 0.6, 0.7, 0.8, 0.9]) * 2 * np.pi / 3
    q0 = np.array([0.0, -0.5, 1.0, -0.5, 0.6, 0.0])
    q = q0 + amp * np.sin(w * t[:, None])
    dq = amp * w * np.cos(w * t[:, None])
    ddq = -amp * w**2 * np.sin(w * t[:, None])
    return JointLog(t=t, q=q, dq=dq, tau=inverse_dynamics(model, q, dq, ddq), joint_names=model.joint_names,
                    dq_ref=dq)


def _frictionless(names) -> FrictionSet:
    return FrictionSet({n: JointFriction(n, "coulomb_viscous", {"Fc": 0.0, "sigma2": 0.0}) for n in names})


def _contact(kind="soft", shape="push", start=1.0, duration=1.2, link=4, force=80.0, n=6) -> VirtualCollision:
    direction = np.array([0.3, -0.8, 0.5])
    return VirtualCollision(kind, shape, start, duration, link, np.array([0.02, -0.05, 0.08]),
                            direction / np.linalg.norm(direction), force, np.zeros(n), "constant")


def test_injected_torque_is_jacobian_transpose_force(ar10):
    """tau_m drops by J^T F, with J from finite differences of the point's forward kinematics."""
    log = _clean_log(ar10)
    contact = _contact()
    injected, labels = inject(log, ar10, [contact])
    tau_ext = log.tau - injected.tau
    assert np.array_equal(injected.q, log.q) and np.array_equal(injected.dq, log.dq)
    for k in np.searchsorted(log.t, [1.05, 1.3, 1.6, 2.1]):
        q = log.q[k]
        jac = np.empty((3, ar10.n))
        h = 1e-6
        for j in range(ar10.n):
            e = np.zeros(ar10.n)
            e[j] = h
            jac[:, j] = (point_position(ar10, q + e, contact.link, contact.point)
                         - point_position(ar10, q - e, contact.link, contact.point)) / (2 * h)
        force = contact.magnitude(log.t[k]) * contact.direction
        np.testing.assert_allclose(tau_ext[k], jac.T @ force, rtol=1e-6, atol=1e-6)
    # joints past the contact link feel nothing; nothing changes outside the contact
    assert np.all(tau_ext[:, contact.link + 1:] == 0.0)
    outside = (log.t < contact.start) | (log.t > contact.end)
    assert np.all(tau_ext[outside] == 0.0)
    assert len(labels) == 1 and labels.start[0] == contact.start and labels.end[0] == contact.end
    assert labels.column("kind") == ["push"] and labels.column("shape") == ["push"]
    assert labels.column("link") == [contact.link] and labels.column("phase") == ["constant"]
    assert labels.column("peak_tau_ext")[0] == pytest.approx(np.abs(tau_ext).max(), rel=1e-12)


def test_observer_residual_tracks_plus_tau_ext(ar10):
    """The residual moves by +tau_ext through K/(s + K): the sign of the observer's convention."""
    log = _clean_log(ar10)
    contact = _contact(shape="clamp", start=1.5, duration=1.0, link=2, force=120.0)
    injected, _ = inject(log, ar10, [contact])
    friction = _frictionless(ar10.joint_names)

    def residual(lg):
        terms = prepare_log(lg, ar10, friction)
        u = observer_input(terms.tau_m, terms.friction_torque("velocity"), terms.coriolis_t, terms.gravity)
        return momentum_observer(terms.t, terms.p, u, GAIN)

    change = residual(injected) - residual(log)
    tau_ext = log.tau - injected.tau
    lowpass = signal.lti([GAIN], [1.0, GAIN])
    for j in range(contact.link + 1):
        _, expected, _ = signal.lsim(lowpass, tau_ext[:, j], log.t)
        scale = np.abs(tau_ext[:, j]).max()
        assert scale > 1.0
        np.testing.assert_allclose(change[:, j], expected, atol=1e-3 * scale)
    # the residual's peak has the sign of the injected torque's peak (not its negative)
    j = int(np.argmax(np.abs(tau_ext).max(axis=0)))
    k = int(np.argmax(np.abs(tau_ext[:, j])))
    assert np.sign(change[k, j]) == np.sign(tau_ext[k, j])


def test_force_profiles():
    s = np.array([-0.1, 0.0, 0.125, 0.25, 0.5, 0.7, 0.8, 0.95, 1.0, 1.1])
    np.testing.assert_allclose(force_profile("half_sine", s), [0, 0, np.sin(np.pi / 8), np.sqrt(0.5), 1,
                                                                np.sin(0.7 * np.pi), np.sin(0.8 * np.pi),
                                                                np.sin(0.95 * np.pi), 0, 0], atol=1e-12)
    np.testing.assert_allclose(force_profile("push", s), [0, 0, 0.5, 1, 1, 1, 0.5 * (1 - np.cos(np.pi * 0.8)),
                                                           0.5 * (1 - np.cos(np.pi * 0.2)), 0, 0], atol=1e-12)
    np.testing.assert_allclose(force_profile("clamp", s), [0, 0, 0.125 / 0.7, 0.25 / 0.7, 0.5 / 0.7, 1, 1, 0.5, 0, 0],
                               atol=1e-12)
    with pytest.raises(SimError, match="unknown contact shape"):
        force_profile("slap", s)


@pytest.fixture(scope="module")
def free_log(ar10):
    return read_log(DATA / "free_02.mcap", robot=ar10)


def _grid(**changes):
    base = dict(forces=(20.0, 80.0), links=(2, 5), trials=6)
    base.update(changes)
    return VirtualGrid(**base)


def test_plan_is_deterministic_for_a_seed(ar10, free_log):
    a = plan_virtual_collisions(free_log, ar10, _grid(), seed=7)
    b = plan_virtual_collisions(free_log, ar10, _grid(), seed=7)
    c = plan_virtual_collisions(free_log, ar10, _grid(), seed=8)
    assert len(a) >= 3
    def key(plan):
        return [(x.start, x.link, x.kind, x.shape, x.peak_force, tuple(x.point), tuple(x.direction)) for x in plan]

    assert key(a) == key(b)
    assert key(a) != key(c)
    specs = trial_specs(_grid(), ar10, seed=7)
    assert len(specs) == 2 * 2 * 2 * 6
    assert sorted((s.link, s.kind, s.peak_force) for s in specs) == sorted(
        (link, kind, f) for link in (2, 5) for kind in ("hard", "soft") for f in (20.0, 80.0) for _ in range(6))


def test_passes_never_overlap_and_keep_the_margin(ar10, free_log):
    margin, lead = 0.4, 0.1
    exclude = [(4.0, 4.5)]
    specs = trial_specs(_grid(), ar10, seed=3)
    passes = plan_passes(free_log, ar10, specs, seed=3, margin_s=margin, lead_s=lead, settle_s=0.5,
                         exclude=exclude)
    placed = [c for p in passes for c in p]
    assert len(placed) == len(specs)
    assert sorted((c.link, c.kind, c.peak_force, c.duration) for c in placed) == sorted(
        (s.link, s.kind, s.peak_force, s.duration) for s in specs)
    for p in passes:
        for a, b in zip(p[:-1], p[1:]):
            assert b.start - a.end >= margin + lead - 2e-3  # one sample of slack
        for c in p:
            assert c.start >= free_log.t[0] + 0.5
            assert c.end + margin <= free_log.t[-1] + 1e-9
            assert c.end + margin < exclude[0][0] or c.start - lead > exclude[0][1]
            lo, hi = (1e-3, 0.05) if c.kind == "hard" else (0.3, 2.0)
            assert lo <= c.duration <= hi
            assert np.isclose(np.linalg.norm(c.direction), 1.0)
    with pytest.raises(SimError, match="overlap"):
        inject(free_log, ar10, [_contact(start=2.0, duration=1.0), _contact(start=2.5, duration=0.5)])


def test_onsets_spread_over_motion_phases(ar10, free_log):
    codes = log_phases(free_log)
    specs = trial_specs(_grid(trials=10), ar10, seed=1)
    placed = [c for p in plan_passes(free_log, ar10, specs, seed=1, phase_codes=codes) for c in p]
    counts = {p: sum(c.phase == p for c in placed) for p in PHASES}
    assert all(counts[p] > 0 for p in PHASES), counts
    # the phase recorded is the log's phase at the onset sample
    for c in placed:
        k = int(np.searchsorted(free_log.t, c.start))
        assert PHASES[codes[k]] == c.phase
    # asked for reversals only, every onset is in a reversal
    only = [c for p in plan_passes(free_log, ar10, specs[:12], seed=1, phases=["reversal"]) for c in p]
    assert len(only) == 12 and all(c.phase == "reversal" for c in only)


def test_grid_rejects_bad_forces():
    for forces in ((), (10.0, 0.0), (-5.0,), (np.nan,), (np.inf,)):
        with pytest.raises(SimError, match="force"):
            VirtualGrid(forces=forces)
