"""Physics of the simulator on short runs: dynamics, energy, friction, contact torque, model error."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from arcollide.errors import SimError
from arcollide.robot import dynamics as rd
from arcollide.sim import (
    Collision,
    ControllerConfig,
    LuGreParams,
    Perturbation,
    SensorConfig,
    bristle_step,
    default_lugre,
    perturb_model,
    run_closed_loop,
    simulate_collision_log,
    simulate_sweep_log,
    steady_state_friction,
)
from arcollide.sim.plant import RigidBodyKernel
from arcollide.sim.trajectory import Reference

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def nominal(ar10):
    return ar10


@pytest.fixture(scope="module")
def robot(true_ar10):
    return true_ar10


def _still_reference(q, seconds, dt=1e-3):
    n_steps = int(round(seconds / dt))
    q = np.tile(np.asarray(q, dtype=float), (n_steps, 1))
    zeros = np.zeros_like(q)
    return Reference(np.arange(n_steps) * dt, q, zeros, zeros.copy())


def test_kernel_matches_robot_dynamics(robot):
    """The simulator's fast M, C q' + g and point Jacobian equal arcollide.robot.dynamics."""
    true = robot.true_model
    kernel = RigidBodyKernel(true)
    rng = np.random.default_rng(3)
    q = rng.uniform(-2, 2, (5, true.n))
    dq = rng.uniform(-1.5, 1.5, (5, true.n))
    mass, bias, frames = kernel.terms(q, dq)
    np.testing.assert_allclose(mass, rd.mass_matrix(true, q), atol=1e-10)
    np.testing.assert_allclose(bias, rd.coriolis_term(true, q, dq) + rd.gravity_torque(true, q), atol=1e-9)
    point = np.array([0.05, -0.02, 0.1])
    for link in (2, 5):
        np.testing.assert_allclose(kernel.point_jacobian(frames, link, point),
                                   rd.point_jacobian(true, q, link, point), atol=1e-12)


def test_energy_is_conserved_without_friction_and_control(robot):
    """Free fall of the frictionless, uncontrolled arm keeps kinetic + potential energy."""
    true = robot.true_model
    q0 = np.array([0.3, -0.8, 1.1, -0.4, 0.7, 0.2])
    dq0 = np.array([0.5, -0.4, 0.6, 1.0, -0.8, 1.2])
    ref = _still_reference(q0, 1.0)
    run = run_closed_loop(true, ref, np.zeros_like(ref.q), None, SensorConfig(), q0=q0, dq0=dq0,
                          gains=(np.zeros(6), np.zeros(6)))
    # energy from the robot layer's momentum (independent of the simulator's kernel)
    kinetic = 0.5 * np.einsum("ij,ij->i", run.dq, rd.momentum(true, run.q, run.dq))
    masses = true.masses
    poses = rd.link_poses(true, run.q)
    com = np.array([j.link.com for j in true.joints])
    com_world = np.einsum("tnij,nj->tni", poses[..., :3, :3], com) + poses[..., :3, 3]
    potential = -np.einsum("n,tnd,d->t", masses, com_world, true.gravity)
    energy = kinetic + potential
    assert kinetic.max() > 20.0, "the test must actually swing the arm"
    drift = np.abs(energy - energy[0]).max()
    assert drift < 1e-4 * kinetic.max(), f"energy drift {drift:.2e} J of {kinetic.max():.1f} J kinetic"
    assert np.ptp(potential) > 20.0
    # the drift is integration error: second order in the control period
    fine = _still_reference(q0, 1.0, dt=5e-4)
    run_fine = run_closed_loop(true, fine, np.zeros_like(fine.q), None, SensorConfig(), q0=q0, dq0=dq0,
                               gains=(np.zeros(6), np.zeros(6)), controller=ControllerConfig(dt=5e-4))
    energy_fine = RigidBodyKernel(true).energy(run_fine.q, run_fine.dq)
    assert np.abs(energy_fine - energy_fine[0]).max() < drift / 3


def test_bristle_step_is_exact_and_stable():
    params = default_lugre([f"joint_{i}" for i in range(1, 7)])
    v = np.array([0.001, -0.01, 0.1, -0.5, 1.0, 2.0])
    q = np.zeros(6)
    z = np.zeros(6)
    # one huge step lands on the steady state, never beyond (exact solution)
    z_big, f_big = bristle_step(params, z, v, q, 10.0)
    np.testing.assert_allclose(params.sigma0 * z_big + params.sigma2 * v, steady_state_friction(params, v, q),
                               rtol=1e-9)
    # small steps: two half steps equal one full step (exactness for held v)
    z1, _ = bristle_step(params, z, v, q, 1e-4)
    z_half, _ = bristle_step(params, z, v, q, 5e-5)
    z2, _ = bristle_step(params, z_half, v, q, 5e-5)
    np.testing.assert_allclose(z1, z2, rtol=1e-10, atol=1e-16)
    with pytest.raises(SimError, match="fs must be at least the Coulomb friction fc"):
        LuGreParams(1e4, 10, 1, fc=2.0, fs=1.0, vs=0.1, delta=2, ripple=0, ripple_freq=1, ripple_phase=0)


def test_steady_state_friction_in_closed_loop_equals_lugre_curve(robot):
    """On constant-speed plateaus the plant's friction is the LuGre steady-state curve."""
    sim = simulate_sweep_log(robot, "joint_2", speeds=[0.05, 0.6], seed=1, plateau=1.0)
    run = sim.run
    j = 1
    checked = 0
    for plateau in sim.truth["sweep"]["plateaus"]:
        sel = (run.t > plateau["start"] + 0.3) & (run.t < plateau["end"])
        expected = steady_state_friction(robot.friction, run.dq[sel], run.q[sel])[:, j]
        actual = run.friction[sel, j]
        assert abs(actual.mean() - expected.mean()) < 0.01 * abs(expected.mean()) + 0.02
        assert np.abs(actual - expected).max() < 0.05 * np.abs(expected).max()
        assert abs(run.dq[sel, j].mean() - plateau["speed"]) < 0.01 * abs(plateau["speed"])
        checked += 1
    assert checked == 4
    # joint_2's Stribeck dip: friction at 0.6 rad/s below the breakaway level at 0.05 rad/s
    params = robot.friction
    assert steady_state_friction(params, np.full(6, 0.3))[j] < steady_state_friction(params, np.full(6, 0.01))[j]


def test_contact_torque_is_jacobian_transpose_force(robot):
    """tau_ext = J_c^T F with J_c from arcollide.robot.dynamics.point_jacobian; the arm yields."""
    true = robot.true_model
    q0 = np.array([0.0, -0.5, 1.0, -0.5, 0.6, 0.0])
    ref = _still_reference(q0, 1.2)
    ff = rd.inverse_dynamics(robot.nominal, ref.q, ref.dq, ref.ddq)
    point = np.array([0.0, 0.0, 0.15])
    direction = np.array([0.6, 0.0, -0.8])
    push = Collision(0.4, 0.5, "push", 5, point, "end_effector", 80.0, direction)
    run = run_closed_loop(true, ref, ff, robot.friction, SensorConfig(), collisions=[push])
    dt = 1e-3
    active = np.flatnonzero(np.abs(run.tau_ext).sum(axis=1) > 0)
    assert active.size > 400
    q_mid = run.q[active] + 0.5 * dt * run.dq[active]
    jac = rd.point_jacobian(true, q_mid, 5, point)
    force = push.magnitude(run.t[active] + 0.5 * dt)[:, None] * direction
    expected = np.einsum("kdj,kd->kj", jac, force)
    np.testing.assert_allclose(run.tau_ext[active], expected, atol=1e-6)
    assert np.abs(run.tau_ext).max() > 15.0
    j = int(np.argmax(np.abs(run.tau_ext).max(axis=0)))
    rest = run.q[380, j]
    moved = np.abs(run.q[400:1000, j] - rest).max()
    quiet = np.abs(run.q[200:400, j] - rest).max()
    assert moved > 5 * quiet and moved > 1e-4, "the controlled arm must give way to the push"


def test_free_motion_residual_from_model_error(robot):
    """Without collision, the nominal model misses torque the true model explains."""
    sim = simulate_collision_log(robot, duration=6.0, n_collisions=0, seed=5)
    run = sim.run
    dt = 1e-3
    ddq = np.gradient(run.dq, dt, axis=0)
    sl = slice(200, -200)
    applied = run.tau_cmd[sl]

    def residual(model):
        return applied - rd.inverse_dynamics(model, run.q[sl], run.dq[sl], ddq[sl]) - run.friction[sl]

    rms_true = np.sqrt((residual(robot.true_model) ** 2).mean(axis=0))
    rms_nominal = np.sqrt((residual(robot.nominal) ** 2).mean(axis=0))
    # shoulder and elbow: a clear floor from the model error alone
    assert np.all(rms_nominal[1:3] > 1.0), rms_nominal
    assert np.all(rms_nominal[1:3] > 5 * rms_true[1:3]), (rms_nominal, rms_true)
    # and it shows in the logged (measured) torque too
    logged = sim.log
    keep = (logged.t > 0.2) & (logged.t < logged.t[-1] - 0.2)
    assert np.abs(np.median(logged.tau[keep, 1] - np.interp(logged.t[keep], run.t, run.tau_cmd[:, 1]))) < 0.1


def test_perturbed_model_is_physical_and_seeded(nominal):
    true_a, truth_a = perturb_model(nominal, Perturbation(), seed=4)
    true_b, _ = perturb_model(nominal, Perturbation(), seed=4)
    true_c, _ = perturb_model(nominal, Perturbation(), seed=5)
    assert np.array_equal(true_a.masses, true_b.masses)
    assert not np.array_equal(true_a.masses, true_c.masses)
    for name, link in truth_a["links"].items():
        assert abs(link["mass"] / link["mass_nominal"] - 1) <= 0.2 + 1e-12
    for joint in true_a.joints[:-1]:
        eig = np.linalg.eigvalsh(joint.link.inertia)
        assert eig.min() > 0 and 2 * eig.max() <= eig.sum() + 1e-12  # triangle inequality
    assert 1.0 <= truth_a["payload"]["mass"] <= 2.0
    assert abs(true_a.masses.sum() - sum(v["mass"] for v in truth_a["links"].values())
               - truth_a["payload"]["mass"]) < 1e-9
    ratio = np.array(truth_a["rotor"]["rotor_inertia"]) / nominal.rotor_inertia
    assert np.all(np.abs(ratio - 1) <= 0.15 + 1e-12)
    none, truth_none = perturb_model(nominal, Perturbation(payload_mass=0.0), seed=4)
    assert truth_none["payload"]["mass"] == 0.0
