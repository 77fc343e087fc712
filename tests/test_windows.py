"""Running maxima and minima in numpy (arcollide/_windows.py) against scipy.ndimage and a per-sample loop."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from arcollide._windows import ahead_min, trailing_max, trailing_min


def _loop(x, size, op, trailing):
    """The definition, one sample at a time: windows shortened at the edges."""
    n = x.shape[0]
    rows = []
    for k in range(n):
        window = x[max(0, k - size + 1):k + 1] if trailing else x[k:k + size]
        rows.append(op(window, axis=0))
    return np.array(rows, dtype=x.dtype)


@pytest.mark.parametrize("n", [1, 2, 5, 64, 65, 301])
@pytest.mark.parametrize("size", [1, 2, 3, 8, 64, 200, 1000])
def test_windows_match_a_per_sample_loop(n, size):
    rng = np.random.default_rng(n * 1000 + size)
    for x in (rng.standard_normal(n), rng.integers(-3, 4, (n, 3)).astype(np.float32)):
        np.testing.assert_array_equal(trailing_max(x, size), _loop(x, size, np.max, True))
        np.testing.assert_array_equal(trailing_min(x, size), _loop(x, size, np.min, True))
        np.testing.assert_array_equal(ahead_min(x, size), _loop(x, size, np.min, False))
        assert trailing_max(x, size).dtype == x.dtype


def test_trailing_windows_equal_scipys_filters_on_random_sizes():
    rng = np.random.default_rng(7)
    for _ in range(200):
        n, size = int(rng.integers(1, 500)), int(rng.integers(1, 600))
        x = rng.standard_normal((n, 6)) if rng.random() < 0.5 else np.cumsum(rng.standard_normal(n))
        origin = (size - 1) // 2  # scipy's way of saying "the window ends at the sample"
        np.testing.assert_array_equal(trailing_max(x, size),
                                      maximum_filter1d(x, size, axis=0, origin=origin, mode="nearest"))
        np.testing.assert_array_equal(trailing_min(x, size),
                                      minimum_filter1d(x, size, axis=0, origin=origin, mode="nearest"))


def test_inputs_are_left_as_they_are_and_bad_windows_raise():
    x = np.arange(10.0)[::-1].copy()
    before = x.copy()
    trailing_max(x, 3)
    np.testing.assert_array_equal(x, before)
    np.testing.assert_array_equal(trailing_max(x, 1), x)
    assert trailing_max(x, 1) is not x
    with pytest.raises(ValueError, match="at least 1"):
        trailing_max(x, 0)
    with pytest.raises(ValueError, match="1-d or 2-d"):
        trailing_min(np.zeros((2, 2, 2)), 2)
    assert trailing_max(np.zeros((0, 3)), 5).shape == (0, 3)
