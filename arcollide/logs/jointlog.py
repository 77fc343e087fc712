"""The one in-memory log type: :class:`JointLog`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from arcollide._storage import as_path
from arcollide.errors import LogError


def _where(source: Path | None) -> str:
    return str(source) if source is not None else "<in-memory log>"


@dataclass(frozen=True, eq=False)
class JointLog:
    """Joint state of one recording, as arrays in SI units.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times in seconds on the log's own clock, strictly increasing.
    q : ndarray, shape (N, n)
        Joint positions in rad.
    dq : ndarray, shape (N, n)
        Joint velocities in rad/s.
    tau : ndarray, shape (N, n)
        Motor torque at the joint output in N m.
    joint_names : tuple of str
        Name of each of the n columns.
    dq_ref, q_ref : ndarray, shape (N, n), optional
        Target joint velocity in rad/s and target position in rad, aligned to
        the state samples ``t``.
    source : Path, optional
        File the log was read from; named in every error message.
    metadata : dict
        Free-form facts about the recording (topics, dropped duplicates,
        how velocity was obtained, ...).

    Notes
    -----
    Construction validates shapes, finiteness and time order and raises
    :class:`~arcollide.errors.LogError` naming the source. Time must be
    strictly increasing. The readers get there from what was recorded by the
    rules of :mod:`arcollide.logs.timeorder`: a sample repeated with its stamp
    and data is dropped and counted in ``metadata["duplicate_stamps_dropped"]``;
    time going backwards, or one stamp with two different samples, is an
    error (the recording was spliced or the clock jumped), never sorted away.
    Small jitter is kept as is: every consumer of a log works with the
    actual, non-uniform time steps, so jitter needs no resampling. Where the
    samples are uniform and only the stamps jitter, the detector can step on
    the nominal period instead (:mod:`arcollide.logs.timebase`).
    """

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    tau: np.ndarray
    joint_names: tuple[str, ...]
    dq_ref: np.ndarray | None = None
    q_ref: np.ndarray | None = None
    source: Path | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = _where(self.source)
        names = tuple(str(n) for n in self.joint_names)
        object.__setattr__(self, "joint_names", names)
        if self.source is not None:
            object.__setattr__(self, "source", as_path(self.source))
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise LogError(f"{where}: duplicate joint names {dup}")
        t = np.ascontiguousarray(self.t, dtype=np.float64)
        if t.ndim != 1:
            raise LogError(f"{where}: time must be one-dimensional, got shape {t.shape}")
        if t.size == 0:
            raise LogError(f"{where}: log is empty (no samples)")
        object.__setattr__(self, "t", t)
        n = len(names)
        if n == 0:
            raise LogError(f"{where}: log has no joints")
        for key in ("q", "dq", "tau", "dq_ref", "q_ref"):
            value = getattr(self, key)
            if value is None:
                continue
            arr = np.ascontiguousarray(value, dtype=np.float64)
            if arr.shape != (t.size, n):
                raise LogError(
                    f"{where}: {key} has shape {arr.shape}, expected ({t.size}, {n}) "
                    f"for {t.size} samples of {n} joints"
                )
            # A sum is finite exactly when every value is (NaN and Inf propagate),
            # and costs no (N, n) temporary; look closer only when it is not.
            bad = None if np.isfinite(arr.sum()) else ~np.isfinite(arr)
            if bad is not None and bad.any():
                i, j = np.argwhere(bad)[0]
                raise LogError(
                    f"{where}: {key} of joint {names[j]} is {arr[i, j]} at t={t[i]:.6f} s "
                    f"(sample {i}); {int(bad.sum())} non-finite values in all"
                )
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        if not np.all(np.isfinite(t)):
            i = int(np.argmin(np.isfinite(t)))
            raise LogError(f"{where}: time stamp of sample {i} is {t[i]}")
        steps = np.diff(t)
        if steps.size and steps.min() <= 0.0:
            i = int(np.argmin(steps))
            what = "repeats" if steps[i] == 0 else "goes backwards"
            raise LogError(
                f"{where}: time {what} at sample {i + 1} "
                f"({t[i]:.6f} s -> {t[i + 1]:.6f} s)"
            )
        t.setflags(write=False)

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t.size)

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return len(self.joint_names)

    @property
    def duration(self) -> float:
        """Time from first to last sample in seconds."""
        return float(self.t[-1] - self.t[0])

    @property
    def has_target_velocity(self) -> bool:
        """Whether the target joint velocity ``dq_ref`` is present."""
        return self.dq_ref is not None

    @property
    def name(self) -> str:
        """Short name for tables: the source file name, or ``<in-memory log>``."""
        return self.source.name if self.source is not None else "<in-memory log>"

    def reorder(self, joint_names: Sequence[str]) -> JointLog:
        """Return the log with its columns in the order of ``joint_names``.

        Joints are matched by name, never by position (ROS publishes them in
        any order, often alphabetical). Every name must be in the log; joints
        of the log that are not asked for are dropped.

        Raises
        ------
        LogError
            If a requested joint is missing, naming the missing and the
            available joints.
        """
        wanted = [str(n) for n in joint_names]
        index = {n: i for i, n in enumerate(self.joint_names)}
        missing = [n for n in wanted if n not in index]
        if missing:
            raise LogError(
                f"{_where(self.source)}: joints {missing} of the robot model are not in the log "
                f"(log has {list(self.joint_names)})"
            )
        cols = [index[n] for n in wanted]
        if cols == list(range(self.n_joints)):
            return self

        def take(a):
            return None if a is None else a[:, cols]

        return replace(
            self, q=take(self.q), dq=take(self.dq), tau=take(self.tau),
            dq_ref=take(self.dq_ref), q_ref=take(self.q_ref), joint_names=tuple(wanted),
        )

    def slice_time(self, start: float, end: float) -> JointLog:
        """Samples with ``start <= t <= end`` (seconds) as a new log."""
        mask = (self.t >= start) & (self.t <= end)
        return self.take(mask)

    def take(self, index: np.ndarray | slice) -> JointLog:
        """Subset of samples by boolean mask, index array or slice."""

        def pick(a):
            return None if a is None else a[index]

        return replace(
            self, t=self.t[index], q=pick(self.q), dq=pick(self.dq), tau=pick(self.tau),
            dq_ref=pick(self.dq_ref), q_ref=pick(self.q_ref),
        )
