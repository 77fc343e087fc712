"""The observer's input of a whole log, a block of rows at a time: the friction torque is never kept whole.

``u = tau_m - tau_F + C^T dq - g`` (:func:`arcollide.detect.filters.observer_input`)
needs the friction torque of a standstill setting
(:mod:`arcollide.friction.standstill`). Made for the whole log first, the
``presliding`` setting's friction is three more arrays the size of the log
(the joints' travel, the presliding state, the torque) and the ``deadband``
and ``target`` settings' one or two; an hour of six joints at 1 kHz is
173 MB an array. Here each block's friction is made, subtracted and
dropped, and only ``u`` is kept (by :meth:`arcollide.detect.pipeline.LogTerms.observer_input`,
where nothing else needs the friction: see there). Fresh memory is what a detect of an hour
pays for most after the read: its first touch costs more than the
arithmetic that fills it (an array of the hour filled in 0.10 s fresh,
0.014 s where the process had freed one, on the 2-core machine of the
README's figures).

Each block's friction is the whole log's on those rows, bit for bit where
the compiled recurrences are built (:mod:`arcollide._compiled`):

* the play operator and the presliding state go on from the last row of
  the block before (``start`` of :func:`arcollide.friction.standstill.play`,
  ``s0`` of :func:`arcollide.detect.filters.presliding_state` over that row
  and the block): both are per-sample recurrences, stepped alike;
* the blocks are the friction set's own evaluation blocks
  (:data:`arcollide.friction.io.EVALUATION_ROWS`), so every call of a
  friction model gets the rows it gets for the whole log;
* each block's ``u`` is :func:`arcollide.detect.filters.observer_input`
  of its rows, written in place.

Without the compiled recurrences, the presliding state sums the travel
along each block instead of along the log, so it agrees with the whole
log's to rounding (tested to 1e-12). The ``stiction`` setting low-passes
and windows the whole log (:func:`arcollide.friction.standstill.sticking`)
and is made whole.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from arcollide.detect import filters
from arcollide.friction import standstill
from arcollide.friction.io import EVALUATION_ROWS
from arcollide.logs.resolution import position_resolution

BLOCK_ROWS = EVALUATION_ROWS
"""Rows per block: the friction set's own evaluation block (module docstring); 786 kB a (rows, 6) array."""
BLOCKWISE_MODES = ("velocity", "deadband", "target", "presliding")
"""The standstill settings whose friction is made a block at a time (module docstring)."""


def friction_blocks(
    friction,
    names: Sequence[str],
    mode: str,
    q: np.ndarray,
    dq: np.ndarray,
    dq_ref: np.ndarray | None = None,
    deadband: np.ndarray | None = None,
    presliding: np.ndarray | None = None,
    travel: np.ndarray | None = None,
    rows: int = BLOCK_ROWS,
) -> Iterator[np.ndarray]:
    """The friction torque of one standstill setting, for consecutive blocks of ``rows`` rows.

    Parameters
    ----------
    friction : FrictionSet
        Friction of every joint of ``names``.
    names : sequence of str
        The joint of each column.
    mode : str
        One of :data:`BLOCKWISE_MODES` (:meth:`arcollide.detect.pipeline.LogTerms.friction_torque`).
    q, dq : ndarray, shape (N, n)
        Joint position in rad and velocity in rad/s.
    dq_ref : ndarray, shape (N, n), optional
        Target velocity in rad/s; needed by ``target``.
    deadband : ndarray, shape (n,), optional
        rad/s; needed by ``deadband`` and ``target``.
    presliding : ndarray, shape (n,), optional
        Presliding distance in rad; needed by ``presliding``.
    travel : ndarray, shape (N, n), optional
        :func:`arcollide.friction.standstill.presliding_travel` of ``q`` where
        already made, rad; else it is made a block at a time.
    rows : int
        Rows per block, a multiple of
        :data:`arcollide.friction.io.EVALUATION_ROWS` (module docstring).

    Yields
    ------
    ndarray, shape (rows, n)
        The friction torque of the next block in N m (the last block may be shorter).
    """
    if mode not in BLOCKWISE_MODES:
        raise ValueError(f"standstill mode {mode!r} is not made by blocks (expected one of {BLOCKWISE_MODES})")
    if rows <= 0 or rows % EVALUATION_ROWS:
        raise ValueError(f"rows per block must be a positive multiple of {EVALUATION_ROWS}, got {rows}")
    names = list(names)
    n_rows = dq.shape[0]
    if mode != "presliding":
        for s in range(0, n_rows, rows):
            block = slice(s, s + rows)
            if mode == "velocity":
                yield friction.torque(names, dq[block])
            elif mode == "deadband":
                yield standstill.deadband_friction(friction, names, dq[block], deadband)
            else:
                yield standstill.target_friction(friction, names, dq[block], dq_ref[block], deadband)
        return
    resolution = position_resolution(q) if travel is None else None
    last_travel = last_state = None
    for s in range(0, n_rows, rows):
        block = slice(s, s + rows)
        part = travel[block] if travel is not None else standstill.play(q[block], resolution, start=last_travel)
        if last_travel is None:
            state = filters.presliding_state(part, presliding)
        else:
            # the step from the block before's last row into this block's first
            state = filters.presliding_state(np.concatenate([last_travel[None], part]), presliding, last_state)[1:]
        yield friction.presliding_torque(names, dq[block], state)
        last_travel, last_state = part[-1].copy(), state[-1].copy()


def observer_input(tau_m: np.ndarray, friction: Iterator[np.ndarray], coriolis_t: np.ndarray,
                   gravity: np.ndarray) -> np.ndarray:
    """``u = tau_m - tau_F + C^T dq - g`` with the friction torque given a block at a time, N m (N, n).

    Parameters
    ----------
    tau_m, coriolis_t, gravity : ndarray, shape (N, n)
        Measured torque, ``C^T(q, dq) dq`` and ``g(q)``, N m.
    friction : iterator of ndarray
        The friction torque of consecutive row blocks in N m (:func:`friction_blocks`), together N rows.

    Returns
    -------
    ndarray, shape (N, n)
        The same values as :func:`arcollide.detect.filters.observer_input` of the whole friction torque.
    """
    u = np.empty(np.shape(tau_m))
    s = 0
    for part in friction:
        e = s + part.shape[0]
        filters.observer_input(tau_m[s:e], part, coriolis_t[s:e], gravity[s:e], out=u[s:e])
        s = e
    if s != u.shape[0]:
        raise ValueError(f"friction blocks cover {s} rows of {u.shape[0]}")
    return u
