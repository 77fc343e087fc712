"""Min/max decimation against a brute-force peak check, and mask spans against a loop."""

import numpy as np
import pytest

from arcollide.report.decimate import bucket_edges, mask_spans, minmax_decimate


def _brute_extremes(y, edges):
    """Per bucket (min, max) by a plain Python loop."""
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        seg = [v for v in y[a:b] if not np.isnan(v)]
        out.append((min(seg), max(seg)) if seg else (np.nan, np.nan))
    return out


@pytest.mark.parametrize("n, buckets", [(10_007, 100), (50_000, 333), (4_001, 2_000)])
def test_every_bucket_keeps_its_min_and_max(n, buckets):
    rng = np.random.default_rng(n)
    t = np.cumsum(rng.uniform(0.5e-3, 1.5e-3, n))
    y = rng.normal(size=n).cumsum() * 0.01
    spikes = rng.choice(n, 25, replace=False)
    y[spikes] += rng.choice([-1, 1], 25) * rng.uniform(50, 100, 25)  # one-sample peaks
    td, yd = minmax_decimate(t, y, buckets)
    edges = bucket_edges(n, buckets)
    want = _brute_extremes(y, edges)
    assert yd.size == 2 * (edges.size - 1)
    got = yd.reshape(-1, 2)
    for k, (lo, hi) in enumerate(want):
        assert min(got[k]) == lo and max(got[k]) == hi
    # every kept point is a real sample, in time order
    idx = np.searchsorted(t, td)
    assert np.array_equal(t[idx], td) and np.array_equal(y[idx], yd)
    assert np.all(np.diff(td) >= 0)
    # no spike is lost: the bucket holding it reaches at least as far
    # (two spikes in one bucket share a pixel column: the larger is drawn)
    bucket = np.searchsorted(edges, spikes, side="right") - 1
    for s, k in zip(spikes, bucket):
        assert got[k].max() >= y[s] if y[s] > 0 else got[k].min() <= y[s]
    assert yd.max() == y.max() and yd.min() == y.min()


def test_columns_decimate_independently_and_short_signals_pass_through():
    rng = np.random.default_rng(1)
    t = np.arange(20_000) * 1e-3
    y = rng.normal(size=(20_000, 3))
    y[12_345, 1] = 40.0
    y[777, 2] = -40.0
    td, yd = minmax_decimate(t, y, 500)
    assert td.shape == yd.shape == (1000, 3)
    assert yd[:, 1].max() == 40.0 and yd[:, 2].min() == -40.0
    for c in range(3):
        assert yd[:, c].max() == y[:, c].max() and yd[:, c].min() == y[:, c].min()
    ts, ys = minmax_decimate(t[:800], y[:800], 500)
    assert np.array_equal(ys, y[:800]) and np.array_equal(ts[:, 0], t[:800])


def test_nan_buckets_break_the_line_and_nans_do_not_hide_peaks():
    t = np.arange(10_000) * 1e-3
    y = np.sin(t)
    y[2_000:3_000] = np.nan
    y[5_000] = np.nan
    y[5_001] = 9.0
    td, yd = minmax_decimate(t, y, 100)
    assert 9.0 in yd
    assert np.isnan(yd).sum() == 2 * 10  # ten all-NaN buckets, two points each
    assert np.nanmax(yd) == np.nanmax(y)


def test_mask_spans_match_a_loop_and_merge_small_gaps():
    rng = np.random.default_rng(3)
    t = np.arange(5_000) * 1e-3
    mask = rng.random(5_000) < 0.05
    mask[100:400] = True
    spans = mask_spans(t, mask)
    loop, start = [], None
    for k, m in enumerate(mask):
        if m and start is None:
            start = k
        if not m and start is not None:
            loop.append((t[start], t[k - 1]))
            start = None
    if start is not None:
        loop.append((t[start], t[-1]))
    assert spans == loop
    merged = mask_spans(t, mask, min_gap_s=0.05)
    assert len(merged) < len(spans)
    covered = np.zeros_like(mask)
    for a, b in merged:
        covered |= (t >= a) & (t <= b)
    assert np.all(covered[mask])  # merging never drops a True sample
    assert mask_spans(t, np.zeros(5_000, bool)) == []
