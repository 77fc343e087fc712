"""The observer input a block of rows at a time (arcollide/detect/inputs.py) against the whole-log path.

Run with the compiled recurrences (bit for bit) and with the numpy scans (to rounding).
"""

from __future__ import annotations

import numpy as np
import pytest

from arcollide.detect import filters, inputs
from arcollide.detect.pipeline import FrictionSetting, LogTerms
from arcollide.friction import FrictionSet, JointFriction
from arcollide.friction.io import EVALUATION_ROWS

COUNT = 2.0 * np.pi / 2**20
"""An encoder count in rad: positions are quantized, so the presliding travel's play has a band."""


def _terms(n_rows: int = 3 * EVALUATION_ROWS + 1234, seed: int = 0) -> LogTerms:
    """Three joints that move, reverse, stand still (dithering a count) and creep; Stribeck, viscous and
    Coulomb-viscous friction."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_rows) * 1e-3
    slow = np.sin(2 * np.pi * 0.2 * t)
    q = np.column_stack([0.3 * slow * (np.abs(slow) > 0.3), 0.05 * np.sin(2 * np.pi * 1.3 * t), 1e-4 * t])
    q += 0.4 * COUNT * rng.standard_normal(q.shape)
    q = np.round(q / COUNT) * COUNT
    dq = np.diff(q, axis=0, prepend=q[:1]) / 1e-3 + 1e-3 * rng.standard_normal(q.shape)
    dq_ref = 0.5 * np.diff(q, axis=0, prepend=q[:1]) / 1e-3
    shape = q.shape
    fs = FrictionSet({
        "a": JointFriction("a", "stribeck", {"Fc": 1.5, "Fs": 2.5, "vs": 0.05, "delta": 2.0, "sigma2": 3.0}),
        "b": JointFriction("b", "coulomb_viscous", {"Fc": 0.8, "sigma2": 1.0}),
        "c": JointFriction("c", "sigmoid", {"Fc": 0.5, "vt": 0.01, "sigma2": 0.2}),
    })
    return LogTerms(t=t, q=q, dq=dq, tau_m=rng.standard_normal(shape), dq_ref=dq_ref, p=np.zeros(shape),
                    gravity=rng.standard_normal(shape), coriolis_t=rng.standard_normal(shape),
                    joint_names=("a", "b", "c"), source=None, metadata={}, model=None, friction=fs)


SETTINGS = [
    FrictionSetting.of("velocity"),
    FrictionSetting.of("deadband", np.array([0.01, 0.02, 0.005])),
    FrictionSetting.of("target", np.array([0.01, 0.02, 0.005])),
    FrictionSetting.of("presliding", presliding=np.array([2e-4, 5e-5, 1e-3])),
]


@pytest.mark.parametrize("key", SETTINGS, ids=lambda k: k.mode)
def test_observer_input_by_blocks_is_the_whole_logs(key, recurrences):
    reference = _terms()
    whole = filters.observer_input(reference.tau_m, reference.friction_of(key), reference.coriolis_t,
                                   reference.gravity)
    terms = _terms()
    got = terms.observer_input(key)
    assert not terms.cache.friction  # the friction was made a block at a time, and not kept
    if recurrences == "compiled" or key.mode != "presliding":
        assert np.array_equal(got, whole)
    else:  # the numpy presliding state sums the travel along each block instead of along the log
        assert np.allclose(got, whole, rtol=0, atol=1e-12 * np.abs(whole).max())


def test_presliding_blocks_from_a_travel_already_made_and_in_other_blocks(recurrences):
    terms = _terms(seed=1)
    key = SETTINGS[-1]
    names = terms.joint_names
    whole = terms.friction_of(key)
    travel = terms.presliding_travel()
    for rows in (EVALUATION_ROWS, 2 * EVALUATION_ROWS):
        for made in (None, travel):
            got = np.concatenate(list(inputs.friction_blocks(
                terms.friction, names, "presliding", terms.q, terms.dq, presliding=np.array(key.presliding),
                travel=made, rows=rows)))
            if recurrences == "compiled":
                assert np.array_equal(got, whole)
            else:
                assert np.allclose(got, whole, rtol=0, atol=1e-12 * np.abs(whole).max())


def test_a_cached_friction_or_stiction_takes_the_whole_log_path(monkeypatch):
    """The choice itself, seen through a spy on the block path: blocks unless the friction is kept or stiction."""
    made_by_blocks = []
    blocks = inputs.friction_blocks
    monkeypatch.setattr(inputs, "friction_blocks", lambda *a, **k: made_by_blocks.append(a[2]) or blocks(*a, **k))
    terms = _terms(n_rows=5000)
    kept, fresh = SETTINGS[1], SETTINGS[2]
    friction = terms.friction_of(kept)
    assert np.array_equal(terms.observer_input(kept),
                          filters.observer_input(terms.tau_m, friction, terms.coriolis_t, terms.gravity))
    assert made_by_blocks == []  # the kept friction was read
    terms.observer_input(fresh)
    assert made_by_blocks == ["target"] and fresh not in terms.cache.friction
    stiction = FrictionSetting.of("stiction", presliding=np.array(SETTINGS[-1].presliding), stick_s=0.03)
    terms.observer_input(stiction)
    assert made_by_blocks == ["target"] and stiction in terms.cache.friction  # made whole
    with pytest.raises(ValueError, match="not made by blocks"):
        next(blocks(terms.friction, terms.joint_names, "stiction", terms.q, terms.dq))


def test_block_checks():
    terms = _terms(n_rows=100)
    with pytest.raises(ValueError, match="multiple of"):
        next(inputs.friction_blocks(terms.friction, terms.joint_names, "velocity", terms.q, terms.dq, rows=1000))
    short = iter([np.zeros((60, 3))])
    with pytest.raises(ValueError, match="cover 60 rows of 100"):
        inputs.observer_input(terms.tau_m, short, terms.coriolis_t, terms.gravity)
    empty = _terms(n_rows=0)
    assert terms.observer_input(SETTINGS[-1]).shape == (100, 3)
    assert empty.observer_input(SETTINGS[-1]).shape == (0, 3)
