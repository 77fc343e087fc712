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
