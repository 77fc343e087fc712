"""Friction at standstill, stops and reversals: the standstill modes the detectors choose from.

A friction model (:mod:`arcollide.friction.models`) is a function of
velocity, and velocity says nothing reliable where a joint stands still or
turns: it crosses zero in noise, and the model's sign flips with it. The
modes (``[observer] standstill`` of a detector file, docs/method.md,
Standstill friction) replace the model there, each a plain function of
arrays:

* ``velocity``: the model of the measured velocity (:meth:`FrictionSet.torque`);
* ``deadband``: below a deadband, the straight line through 0 and the
  model's value at the deadband edge (:func:`deadband_friction`);
* ``target``: below the deadband, the edge value in the direction of the
  target velocity where the target moves (the arm is breaking away), else
  the line (:func:`target_friction`);
* ``presliding``: the model's level times a presliding (Dahl) state driven
  by the joint's travel (:meth:`FrictionSet.presliding_torque` of
  :func:`arcollide.detect.filters.presliding_state` of
  :func:`presliding_travel`);
* ``stiction``: ``presliding``, except where the joint sticks
  (:func:`sticking`): there friction takes up every change of the torque
  the model needs from it with no external torque (:func:`stuck_step`), up
  to the breakaway level.

The presliding state itself is a filter over travelled distance and lives
with the other exact recurrences in :mod:`arcollide.detect.filters`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from arcollide import _compiled
from arcollide.logs.resolution import position_resolution

# Rows per block of the play operator's scan: its temporaries (about four
# times a block) stay in cache, and log2 of it passes compose a block.
_PLAY_ROWS = 4096


def _as_2d(x: np.ndarray) -> tuple[np.ndarray, bool]:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        return x[:, None], True
    return x, False


def play(x: np.ndarray, half_width: np.ndarray | float, start: np.ndarray | None = None) -> np.ndarray:
    """Play (backlash) operator: ``y_i = clip(y_i-1, x_i - w, x_i + w)``, ``y_0 = x_0``.

    The output follows the input only once it has moved more than ``w``
    away, so a position that dithers between adjacent encoder counts at
    standstill reads as standing still, while any motion beyond the band
    passes through, lagging by at most ``w``.

    Parameters
    ----------
    x : ndarray, shape (N, n) or (N,)
        Input, unit U (e.g. joint position in rad).
    half_width : float or ndarray, shape (n,)
        Half-width ``w`` of the band per column, U, >= 0 (0 passes ``x`` through).
    start : ndarray, shape (n,), optional
        ``y_-1``, the output before the first sample, U: the operator goes on
        from there (``y_0 = clip(start, x_0 - w, x_0 + w)``), so a log played a
        block of rows at a time, each block starting from the last output of
        the one before, gives the whole log's output. None: ``y_0 = x_0``.

    Returns
    -------
    ndarray, same shape as ``x``
        U.

    Raises
    ------
    ValueError
        A half-width that is negative, not finite or not one per column.

    Notes
    -----
    Where the package was built with its compiled recurrences
    (:mod:`arcollide._compiled`), the per-sample loop itself, in C.
    Otherwise: each step is the clamp ``y -> clip(y, lo_i, hi_i)``; a composition of
    clamps is again a clamp, ``clip(clip(y, l1, h1), l2, h2) = clip(y,
    clip(l1, l2, h2), clip(h1, l2, h2))``, so the steps are composed by a
    prefix scan in ``log2 B`` vectorized passes instead of a loop over samples,
    in blocks of ``B`` rows that stay in cache; each block's clamps then act on
    the output before the block. Clamps only pick among their bounds (no
    rounding), so the result equals the per-sample loop exactly.
    """
    x2, was_1d = _as_2d(x)
    w = np.broadcast_to(np.asarray(half_width, dtype=np.float64), (x2.shape[1],))
    if not np.all(np.isfinite(w) & (w >= 0)):
        raise ValueError(f"play half-width must be finite and >= 0, got {w}")
    if start is not None:
        start = np.array(np.broadcast_to(np.asarray(start, dtype=np.float64), (x2.shape[1],)))
    kernel = _compiled.recurrences()
    if kernel is not None:
        y = np.empty(x2.shape)
        if y.size:
            kernel.play(np.ascontiguousarray(w), np.ascontiguousarray(x2), x2[0].copy() if start is None else start, y)
        return y[:, 0] if was_1d else y
    y = np.empty_like(x2)
    # clip(a, l, h) as min(max(a, l), h) into reused buffers: the same values, half the time of np.clip
    lo_new = np.empty((_PLAY_ROWS, x2.shape[1]))
    hi_new = np.empty_like(lo_new)
    before = x2[:1] if start is None else start[None, :]  # clamping x_0 by its own band leaves it: y_0 = x_0
    for s in range(0, x2.shape[0], _PLAY_ROWS):
        xs = x2[s : s + _PLAY_ROWS]
        lo = xs - w
        hi = xs + w
        shift = 1
        while shift < xs.shape[0]:
            # compose each clamp with the one `shift` steps earlier (Hillis-Steele)
            a, b = lo_new[: xs.shape[0] - shift], hi_new[: xs.shape[0] - shift]
            np.minimum(np.maximum(lo[:-shift], lo[shift:], out=a), hi[shift:], out=a)
            np.minimum(np.maximum(hi[:-shift], lo[shift:], out=b), hi[shift:], out=b)
            lo[shift:] = a
            hi[shift:] = b
            shift *= 2
        block = y[s : s + xs.shape[0]]
        np.minimum(np.maximum(before, lo, out=block), hi, out=block)
        before = block[-1:]
    return y[:, 0] if was_1d else y


def presliding_travel(q: np.ndarray) -> np.ndarray:
    """Joint position as presliding friction sees it: encoder dither removed.

    A joint resting between two encoder counts reads as toggling between
    them. Taken as travel, every toggle would move the presliding state, and
    since a step against the state's sign moves it more than a step with it
    (``ds/dx = (sign(dx) - s) / distance``), the toggling ratchets a resting
    joint's friction toward zero: on the simulated wrist (presliding distance
    about 0.05 mrad, 0.5 urad per count) from 0.7 to 0.15 N m in 1.5 s. The
    play operator (:func:`play`) with a half-width
    of one count (:func:`position_resolution`) holds through toggling that
    spans up to two counts and passes real motion, at most a count late.

    Parameters
    ----------
    q : ndarray, shape (N, n)
        Joint position in rad.

    Returns
    -------
    ndarray, shape (N, n)
        rad.
    """
    return play(q, position_resolution(q))


STICK_TRAVEL = 0.02
"""A joint sticks while it travels less than this fraction of its presliding distance in ``stick_s``:
a few encoder counts. A joint crawling under a push travels more, and its friction is not taken to
balance the push (which would freeze the residual at the push's value when it ends)."""


def sticking(t: np.ndarray, q: np.ndarray, distance: np.ndarray, stick_s: float,
             travel: float = STICK_TRAVEL) -> np.ndarray:
    """Samples where a joint sticks: its position spans less than ``travel x distance`` over the trailing ``stick_s``.

    Judged from the position, not the velocity: a joint dragged along by a
    target creeping at a few encoder steps per second toggles in and out of
    any velocity deadband, but its presliding state hardly moves.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s.
    q : ndarray, shape (N, n)
        Joint position, rad.
    distance : ndarray, shape (n,)
        Presliding distance per joint, rad.
    stick_s : float
        Window in s, > 0 (in samples of the median step; at least two
        samples, or no sample is stuck).
    travel : float
        Fraction of the presliding distance.

    Returns
    -------
    ndarray of bool, shape (N, n)
        True from the end of the first full window on.
    """
    from arcollide._windows import trailing_max, trailing_min

    n_rows = q.shape[0]
    dt = float(np.median(np.diff(t[: min(t.size, 100_000)]))) if t.size > 1 else 1.0
    size = round(stick_s / dt) + 1
    if size < 2 or size > n_rows:  # a one-sample window has no travel; a window longer than the log is never full
        return np.zeros(q.shape, dtype=bool)
    span = trailing_max(q, size)
    span -= trailing_min(q, size)
    out = span < travel * np.asarray(distance, dtype=np.float64)
    out[: size - 1] = False  # the window reaches back before the log
    return out


def deadband_friction(friction, names: Sequence[str], dq: np.ndarray, deadband: np.ndarray,
                      plain: np.ndarray | None = None) -> np.ndarray:
    """Friction (N, n) in N m: the model outside ``|dq| < deadband``, the line through 0 and the edge inside.

    The line keeps velocity noise at rest from chattering between +/- the
    static level.

    Parameters
    ----------
    friction : FrictionSet
    names : sequence of str
        Joint of each column.
    dq : ndarray, shape (N, n)
        Measured velocity, rad/s.
    deadband : ndarray, shape (n,)
        rad/s, > 0.
    plain : ndarray, shape (N, n), optional
        ``friction.torque(names, dq)`` when already computed, N m.
    """
    db = np.asarray(deadband, dtype=np.float64)
    edge = friction.torque(list(names), db[None, :])[0]
    if plain is None:
        plain = friction.torque(list(names), dq)
    return np.where(np.abs(dq) < db, dq * (edge / db), plain)


def target_friction(friction, names: Sequence[str], dq: np.ndarray, dq_ref: np.ndarray, deadband: np.ndarray,
                    plain: np.ndarray | None = None) -> np.ndarray:
    """Friction (N, n) in N m: :func:`deadband_friction`, except that inside the deadband, where the target
    moves (``|dq_ref| >= deadband``: the arm is breaking away), the edge value in the target's direction.

    Parameters as :func:`deadband_friction`; ``dq_ref`` (N, n) is the target velocity in rad/s.
    """
    db = np.asarray(deadband, dtype=np.float64)
    edge = friction.torque(list(names), db[None, :])[0]
    if plain is None:
        plain = friction.torque(list(names), dq)
    line = np.where(np.abs(dq_ref) >= db, np.sign(dq_ref) * edge, dq * (edge / db))
    return np.where(np.abs(dq) < db, line, plain)


def stuck_step(friction, names: Sequence[str], balance: np.ndarray) -> np.ndarray:
    """Change of the presliding state into each sample where a joint sticks, (N, n), dimensionless.

    A stuck joint's friction is whatever holds it: it takes up every change of
    ``balance``, the torque the model needs from friction with no external
    torque, in units of the joint's breakaway level.

    Parameters
    ----------
    friction : FrictionSet
    names : sequence of str
    balance : ndarray, shape (N, n)
        ``tau_m + C^T dq - g - dp/dt`` (low-passed), N m.
    """
    n = len(names)
    level = friction.presliding_torque(list(names), np.zeros((1, n)), np.ones((1, n)))[0]
    step = np.zeros_like(balance)
    step[1:] = np.diff(balance, axis=0) / np.where(level > 0, level, np.inf)
    return step
