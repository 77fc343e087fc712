"""Batched dynamics against pinocchio (crba, rnea, aba, Coriolis matrix, gravity, Jacobians)."""

from __future__ import annotations

import numpy as np
import pytest

from arcollide.errors import RobotError
from arcollide.robot import dynamics as dyn

from .conftest import CONFIGS, require_compiled
from .pinocchio_reference import (
    pinocchio_from_model,
    pinocchio_from_urdf,
    reference_point_jacobian,
    reference_terms,
)

RTOL = 1e-9


def _states(model, n_samples=25, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (n_samples, model.n))
    dq = rng.uniform(-2.0, 2.0, (n_samples, model.n))
    ddq = rng.uniform(-5.0, 5.0, (n_samples, model.n))
    return q, dq, ddq


def _close(actual, expected):
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=RTOL * scale)


@pytest.fixture(params=["ar10-dh", "ar10-pin-from-frames", "ur5e-urdf"])
def case(request, ar10, ur5e):
    """(our model, an independent pinocchio model of the same robot)."""
    if request.param == "ur5e-urdf":
        return ur5e, pinocchio_from_urdf(CONFIGS / "ur5e.urdf", ur5e)
    if request.param == "ar10-pin-from-frames":
        payload = ar10.with_payload(
            type(ar10.joints[0].link)(2.0, [0.01, -0.02, 0.08], np.diag([0.01, 0.012, 0.008]))
        )
        return payload, pinocchio_from_model(payload)
    return ar10, pinocchio_from_model(ar10)


def test_terms_match_pinocchio(case):
    model, pm = case
    q, dq, ddq = _states(model)
    ref = reference_terms(pm, q, dq, ddq)
    _close(dyn.mass_matrix(model, q), ref["M"])
    _close(dyn.gravity_torque(model, q), ref["g"])
    _close(dyn.coriolis_term(model, q, dq), np.einsum("nij,nj->ni", ref["C"], dq))
    _close(dyn.coriolis_transpose_term(model, q, dq), np.einsum("nji,nj->ni", ref["C"], dq))
    _close(dyn.momentum(model, q, dq), np.einsum("nij,nj->ni", ref["M"], dq))
    _close(dyn.inverse_dynamics(model, q, dq, ddq), ref["tau"])
    _close(dyn.forward_dynamics(model, q, dq, ref["tau"]), ref["ddq_fd"])
    _close(dyn.link_poses(model, q), ref["poses"])
    terms = dyn.observer_terms(model, q, dq)
    _close(terms.p, np.einsum("nij,nj->ni", ref["M"], dq))
    _close(terms.g, ref["g"])
    _close(terms.coriolis_t, np.einsum("nji,nj->ni", ref["C"], dq))


def test_point_jacobian_matches_pinocchio(case):
    model, pm = case
    q, _, _ = _states(model, n_samples=5, seed=3)
    point = np.array([0.03, -0.05, 0.12])
    for link in (1, 3, model.n - 1):
        jac = dyn.point_jacobian(model, q, link, point)
        ref = np.array([reference_point_jacobian(pm, qi, link, point) for qi in q])
        _close(jac, ref)
        assert np.all(jac[:, :, link + 1:] == 0.0)


def test_mass_matrix_derivative_is_c_plus_ct(ar10, ur5e):
    """dM/dt q' = (C + C^T) q', with dM/dt from central differences along q'."""
    for model in (ar10, ur5e):
        q, dq, _ = _states(model, n_samples=10, seed=7)
        h = 1e-6
        dmass = (dyn.mass_matrix(model, q + h * dq) - dyn.mass_matrix(model, q - h * dq)) / (2 * h)
        lhs = np.einsum("nij,nj->ni", dmass, dq)
        rhs = dyn.coriolis_term(model, q, dq) + dyn.coriolis_transpose_term(model, q, dq)
        np.testing.assert_allclose(lhs, rhs, rtol=1e-6, atol=1e-6 * np.abs(rhs).max())


def test_single_sample_and_large_batches_agree(ar10):
    """Blocks of samples and the scalar single-sample path give the same numbers."""
    q, dq, _ = _states(ar10, n_samples=dyn.BLOCK + 7, seed=11)
    batch = dyn.observer_terms(ar10, q, dq)
    one = dyn.observer_terms(ar10, q[-1], dq[-1])
    assert one.p.shape == (ar10.n,)
    np.testing.assert_allclose(one.p, batch.p[-1], rtol=1e-12)
    np.testing.assert_allclose(one.coriolis_t, batch.coriolis_t[-1], rtol=1e-12, atol=1e-12)


def test_flange_pose_and_point_position(ar10):
    q, _, _ = _states(ar10, n_samples=4, seed=5)
    poses = dyn.link_poses(ar10, q)
    flange = dyn.flange_pose(ar10, q)
    np.testing.assert_allclose(flange, poses[:, -1] @ ar10.tool)
    point = np.array([0.0, 0.0, 0.1])
    x = dyn.point_position(ar10, q, ar10.n - 1, point)
    np.testing.assert_allclose(x, (poses[:, -1, :3, :3] @ point) + poses[:, -1, :3, 3])


# -- the compiled observer kernel (arcollide/robot/_rigid.c) against the numpy kernel --
def _compiled_or_skip():
    return require_compiled(dyn.compiled_kernel(), "the compiled observer kernel")


def _numpy_terms(model, q, dq):
    return dyn._evaluate(model, dyn._observer, (q, dq), "vecs")


def test_compiled_observer_matches_the_numpy_kernel(case):
    """Many turns, a sample count that leaves a short last lane group, strided inputs."""
    _compiled_or_skip()
    model, _ = case
    rng = np.random.default_rng(21)
    n_samples = 4 * dyn.BLOCK + 3
    q = rng.uniform(-40.0, 40.0, (n_samples, model.n))
    dq = rng.uniform(-3.0, 3.0, (n_samples, model.n))
    q[::97] = rng.uniform(-2e5, 2e5, (len(q[::97]), model.n))  # beyond the kernel's own reduction: libm's
    terms = dyn.observer_terms(model, np.asfortranarray(q), dq[:, :])
    for compiled, reference in zip((terms.p, terms.g, terms.coriolis_t), _numpy_terms(model, q, dq)):
        scale = max(1.0, float(np.abs(reference).max()))
        np.testing.assert_allclose(compiled, reference, rtol=0, atol=1e-13 * scale)


def test_compiled_lane_widths_agree_bit_for_bit(case):
    """Two lanes (every CPU) and four (AVX2, where the CPU has it) round alike."""
    kernel = _compiled_or_skip()
    if len(kernel.PATHS) < 2:
        pytest.skip(f"this CPU runs one path of the compiled kernel: {kernel.PATHS}")
    model, _ = case
    rng = np.random.default_rng(22)
    q = rng.uniform(-40.0, 40.0, (4099, model.n))
    dq = rng.uniform(-3.0, 3.0, (4099, model.n))
    q[::31] = rng.uniform(-2e5, 2e5, (len(q[::31]), model.n))
    results = {}
    for path in kernel.PATHS:
        out = [np.empty_like(q) for _ in range(3)]
        kernel.observer(dyn._packed_constants(model), model.n, q, dq, *out, path)
        sin, cos = np.empty(q.size), np.empty(q.size)
        kernel.sincos(q.ravel(), sin, cos, path)
        results[path] = out + [sin, cos]
    first, *others = results.values()
    for other in others:
        for a, b in zip(first, other):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="not available"):
        kernel.sincos(q.ravel(), sin, cos, "avx9")


def test_compiled_sine_and_cosine_are_within_two_units_in_the_last_place():
    kernel = _compiled_or_skip()
    rng = np.random.default_rng(5)
    x = np.concatenate([
        np.linspace(-60.0, 60.0, 200_001),
        rng.uniform(-1e5, 1e5, 200_000),
        np.arange(-64, 65) * (np.pi / 4),  # around the quadrant boundaries
        [0.0, -0.0, 1e-300, 5e-324, 1e5, -1e5, 1e6, 1e300],
    ])
    sin, cos = np.empty_like(x), np.empty_like(x)
    kernel.sincos(x, sin, cos)
    # the reference in extended precision where the platform has it (x86: 64-bit mantissa), rounded
    # once: not numpy's float64 sin and cos, whose SIMD paths differ by CPU and numpy version
    wide = x.astype(np.longdouble)
    for ours, reference in ((sin, np.sin(wide).astype(float)), (cos, np.cos(wide).astype(float))):
        ulps = np.abs(ours - reference) / np.spacing(np.maximum(np.abs(reference), np.finfo(float).tiny))
        assert np.abs(ours - reference).max() <= 2.3e-16
        assert np.quantile(ulps, 0.999) <= 2.0
    special = np.array([np.inf, -np.inf, np.nan])
    sin, cos = np.empty(3), np.empty(3)
    kernel.sincos(special, sin, cos)
    assert np.isnan(sin).all() and np.isnan(cos).all()


def test_observer_terms_without_the_compiled_kernel_agree(monkeypatch, ar10):
    """Where the extension is not built, the numpy kernel gives the same terms (and is the one used)."""
    q, dq, _ = _states(ar10, n_samples=1000, seed=8)
    with_kernel = dyn.observer_terms(ar10, q, dq)
    monkeypatch.setattr(dyn, "compiled_kernel", lambda: None)
    without = dyn.observer_terms(ar10, q, dq)
    for a, b in zip((with_kernel.p, with_kernel.g, with_kernel.coriolis_t), (without.p, without.g, without.coriolis_t)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * max(1.0, np.abs(b).max()))


def test_compiled_kernel_rejects_mismatched_buffers(ar10):
    kernel = _compiled_or_skip()
    constants = dyn._packed_constants(ar10)
    q = np.zeros((10, ar10.n))
    out = [np.empty((10, ar10.n)) for _ in range(3)]
    with pytest.raises(ValueError, match="do not describe"):
        kernel.observer(constants[:-1], ar10.n, q, q, *out)
    with pytest.raises(ValueError, match="has 54 values"):
        kernel.observer(constants, ar10.n, q, q, out[0], out[1], np.empty((9, ar10.n)))
    with pytest.raises(TypeError, match="float64"):
        kernel.observer(constants, ar10.n, q.astype(np.float32), q, *out)
    with pytest.raises(ValueError, match="contiguous"):
        kernel.observer(constants, ar10.n, q, q, out[0], out[1], np.empty((10, ar10.n))[:, ::-1])
    with pytest.raises(RobotError, match="shape"):
        dyn.observer_terms(ar10, q, np.zeros((10, ar10.n + 1)))
