"""The compiled kernels' loading and argument checks (their results: the dynamics and filters tests)."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest

from arcollide import _compiled

from .conftest import require_compiled


def test_an_extension_of_another_version_is_not_used(monkeypatch):
    stale = types.ModuleType("_arcollide_stale")
    stale.KERNEL_VERSION = 0
    monkeypatch.setitem(sys.modules, "_arcollide_stale", stale)
    assert _compiled.extension("_arcollide_stale", 1) is None
    assert _compiled.extension("_arcollide_stale", 0) is stale
    assert _compiled.extension("_arcollide_not_there", 1) is None


def test_available_names_every_kernel():
    found = _compiled.available()
    assert set(found) == {"_arcollide_rigid", "_arcollide_recurrences"}
    assert found["_arcollide_rigid"] == (_compiled.rigid() is not None)


def test_recurrence_kernel_rejects_mismatched_buffers():
    kernel = require_compiled(_compiled.recurrences(), "the compiled recurrence kernel")
    b, y, out = np.zeros((10, 3)), np.zeros(3), np.empty((10, 3))
    with pytest.raises(ValueError, match="not 10 rows of 1 or 3"):
        kernel.linear(np.zeros(7), b, y, out)
    with pytest.raises(ValueError, match="are not rows"):
        kernel.linear(np.zeros(10), b, y, np.empty((9, 3)))
    with pytest.raises(TypeError, match="float64"):
        kernel.play(np.zeros(3, dtype=np.float32), b, y, out)
    with pytest.raises(ValueError, match="w has 2 values"):
        kernel.play(np.zeros(2), b, y, out)
    with pytest.raises(ValueError, match="contiguous"):
        kernel.linear(np.zeros(10), b, y, np.empty((10, 6))[:, ::2])


def test_recurrence_kernel_leaves_the_state_at_the_last_row():
    kernel = require_compiled(_compiled.recurrences(), "the compiled recurrence kernel")
    y, out = np.zeros(3), np.empty((10, 3))
    kernel.linear(np.full(10, 0.5), np.ones((10, 3)), y, out)
    np.testing.assert_array_equal(y, out[-1])
    assert out[-1, 0] == pytest.approx(2.0 * (1 - 0.5**10))
    b = np.ones((10, 3))
    kernel.linear(np.full((10, 3), 0.5), b, np.zeros(3), b)  # in place: out may be b
    np.testing.assert_array_equal(b, out)


def test_the_presliding_states_expm1_is_within_one_unit_in_the_last_place():
    """The kernel's own exp(x) - 1 (x <= 0) against the C library's in extended precision, rounded once."""
    kernel = require_compiled(_compiled.recurrences(), "the compiled recurrence kernel")
    rng = np.random.default_rng(11)
    x = np.concatenate([
        -rng.exponential(0.3, 300_000),          # the small moves between samples: k = 0
        -rng.uniform(0.0, 60.0, 200_000),         # every k down to the floor
        -np.logspace(-300, 2, 20_000),            # tiny to past the floor
        -np.arange(1, 200) * np.log(2) / 2,       # where k rounds at a half
        [0.0, -5e-324, -1e-300, -37.0, -38.0, -60.0, -745.0, -1e300],
    ])
    out = np.empty_like(x)
    kernel.expm1(x, out)
    reference = np.expm1(x.astype(np.longdouble)).astype(float)
    ulps = np.abs(out - reference) / np.spacing(np.maximum(np.abs(reference), np.finfo(float).tiny))
    # where long double is float64 (no wider type), the reference itself is off by up to 1
    assert ulps.max() <= (1.0 if np.finfo(np.longdouble).nmant > 52 else 2.0)
    assert np.all(out[x < -38.0] == -1.0) and out[np.argmax(x == 0.0)] == 0.0
    special = np.array([-np.inf, np.nan, 0.0])
    kernel.expm1(special, out[:3])
    assert out[0] == -1.0 and np.isnan(out[1]) and out[2] == 0.0
    with pytest.raises(ValueError, match="x has 3 values, out 2"):
        kernel.expm1(special, np.empty(2))
    with pytest.raises(ValueError, match=r"x <= 0"):
        kernel.expm1(np.array([-1.0, 1e-300]), np.empty(2))


def test_presliding_kernel_rejects_mismatched_buffers():
    kernel = require_compiled(_compiled.recurrences(), "the compiled recurrence kernel")
    q, s, out = np.zeros((10, 2)), np.zeros(2), np.empty((10, 2))
    distance = np.full(2, 1e-3)
    with pytest.raises(ValueError, match="do not describe rows"):
        kernel.presliding(np.full(3, 1e-3), q, s, out)
    with pytest.raises(ValueError, match="must be positive"):
        kernel.presliding(np.array([1e-3, 0.0]), q, s, out)
    with pytest.raises(ValueError, match="q's shape"):
        kernel.presliding(distance, q, s, out, np.zeros((9, 2), dtype=bool), np.zeros((10, 2)))
    with pytest.raises(ValueError, match="q's shape"):
        kernel.presliding(distance, q, s, out, np.zeros((10, 2)), np.zeros((10, 2)))  # stuck not bool
    moving = np.linspace(0.0, 0.01, 10)[:, None].repeat(2, axis=1)
    kernel.presliding(distance, moving, s, out)
    assert out[0].tolist() == [0.0, 0.0] and np.all(np.diff(out[:, 0]) > 0) and s.tolist() == out[-1].tolist()
