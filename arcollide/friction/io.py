"""Friction results in memory and on disk (docs/formats.md, Friction file).

File layout (every table keyed by joint name, so joint order never matters)::

    format = "arcollide-friction"
    format_version = 1

    [joints.joint_2]
    model = "stribeck"                 # a key of arcollide.friction.MODELS
    v_min = 0.01                       # swept speed range [rad/s]
    v_max = 1.5
    [joints.joint_2.params]            # model parameters (units: models.py)
    Fc = 11.9
    Fs = 15.2
    vs = 0.05
    delta = 1.4
    sigma2 = 9.8
    [joints.joint_2.fit]               # fit quality
    rms = 0.07                         # N m, residual over speed levels
    r2 = 0.998
    n_plateaus = 20                    # constant-speed passes used
    n_levels = 10                      # speed levels (points of the fit)
    criterion = "bic"                  # how the model was chosen
    [joints.joint_2.uncertainty]       # standard deviation of each parameter
    Fc = 0.05
    [joints.joint_2.candidates.paper]  # other fitted models (optional)
    rms = 0.08
    r2 = 0.997
    aic = -41.3
    bic = -40.1
    [joints.joint_2.candidates.paper.params]
    a = 11.8
    b = 3.1
    c = 20.0
    d = 9.9
    [joints.joint_2.gravity_check]     # half-sum minus model g(q), N m (optional)
    rms = 0.4
    max_abs = 1.1
    mean_offset = 0.3

    [provenance]
    toolkit_version = "0.1.0"
    created = "2026-12-13T19:50:00Z"
    robot = { path = "configs/ar10.toml", sha256 = "..." }
    inputs = [ { path = "sweep_j2.mcap", sha256 = "..." } ]
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arcollide._fileio import check_format, read_toml, write_toml
from arcollide._serialize import toml_ready
from arcollide._storage import as_path
from arcollide.errors import FrictionError
from arcollide.friction.models import check_params, get_model

FORMAT = "arcollide-friction"
FORMAT_VERSION = 1
EVALUATION_ROWS = 16384
"""Samples per call of a friction model (:meth:`FrictionSet.torque`, :meth:`FrictionSet.presliding_torque`):
its temporaries (the design matrix is three columns) stay in cache. A caller that evaluates a log in parts
of a multiple of this many rows gives each call the rows the whole log's evaluation gives it."""


@dataclass
class JointFriction:
    """Identified friction of one joint.

    Attributes
    ----------
    joint : str
        Joint name (as in the robot model and the logs).
    model : str
        Key of :data:`arcollide.friction.MODELS`.
    params : dict
        Model parameters (units per model, see :mod:`arcollide.friction.models`).
    rms : float
        RMS residual of the fit over the speed levels, N m.
    r2 : float
        Coefficient of determination of the fit over the speed levels.
    n_plateaus : int
        Number of constant-speed passes (both directions) used.
    v_min, v_max : float
        Range of swept speeds, rad/s; outside it the model is extrapolated.
    uncertainty : dict
        Standard deviation of each parameter (same units as ``params``).
    n_levels : int
        Number of speed levels (fit points).
    criterion : str
        How the model was chosen: ``"aic"``, ``"bic"`` or ``"user"``.
    candidates : dict
        Other models fitted to the same points: ``name -> {"params", "rms",
        "r2", "aic", "bic"}``. Informational; ``model``/``params`` are used.
    gravity_check : dict
        ``rms``, ``max_abs``, ``mean_offset`` [N m] of the sweep's half-sum
        minus the robot model's gravity (empty without a robot model).
    """

    joint: str
    model: str
    params: dict[str, float]
    rms: float = float("nan")
    r2: float = float("nan")
    n_plateaus: int = 0
    v_min: float = float("nan")
    v_max: float = float("nan")
    uncertainty: dict[str, float] = field(default_factory=dict)
    n_levels: int = 0
    criterion: str = "user"
    candidates: dict[str, dict[str, Any]] = field(default_factory=dict)
    gravity_check: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.params = {k: float(v) for k, v in self.params.items()}
        check_params(self.model, self.params)

    def torque(self, v: np.ndarray) -> np.ndarray:
        """Friction torque [N m] at joint velocity ``v`` [rad/s] (any shape)."""
        return get_model(self.model).evaluate(self.params, v)

    def presliding_torque(self, v: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Friction torque [N m] with presliding state ``state`` in [-1, 1] at velocity ``v`` [rad/s].

        ``state * sliding_level(|v|) + viscous * v``: equal to :meth:`torque`
        once the state has settled at ``sign(v)`` (gross sliding), and a
        smooth, displacement-driven transition through reversals and stops.
        """
        model = get_model(self.model)
        v = np.asarray(v, dtype=np.float64)
        return np.asarray(state) * model.sliding_level(self.params, v) + self.params[model.viscous] * v

    @property
    def static_level(self) -> float:
        """Breakaway friction magnitude [N m], the bound used at standstill."""
        return get_model(self.model).static_level(self.params)


@dataclass
class FrictionSet:
    """Friction of several joints, with where it came from.

    Attributes
    ----------
    joints : dict
        ``joint name -> JointFriction``.
    provenance : dict
        ``toolkit_version``, ``created``, ``inputs`` (list of ``{path,
        sha256}``), optionally ``robot``.
    source : Path, optional
        File it was loaded from; named in errors.
    """

    joints: dict[str, JointFriction]
    provenance: dict[str, Any] = field(default_factory=dict)
    source: Path | None = None

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the joints that have friction, in file order."""
        return tuple(self.joints)

    def _where(self) -> str:
        return str(self.source) if self.source is not None else "<in-memory friction set>"

    def _select(self, joint_names: Sequence[str]) -> list[JointFriction]:
        missing = [j for j in joint_names if j not in self.joints]
        if missing:
            raise FrictionError(
                f"{self._where()}: no friction for joints {missing} "
                f"(file has {list(self.joints)})"
            )
        return [self.joints[j] for j in joint_names]

    def torque(self, joint_names: Sequence[str], v: np.ndarray) -> np.ndarray:
        """Friction torque of each named joint.

        Parameters
        ----------
        joint_names : sequence of str
            Names of the n columns of ``v`` (matched by name).
        v : ndarray, shape (N, n)
            Joint velocities in rad/s.

        Returns
        -------
        ndarray, shape (N, n)
            Friction torque in N m.

        Raises
        ------
        FrictionError
            A requested joint has no friction in this set (names the file and
            the joints).
        """
        v = np.asarray(v, dtype=np.float64)
        names = list(joint_names)
        if v.ndim != 2 or v.shape[1] != len(names):
            raise FrictionError(
                f"{self._where()}: velocity has shape {v.shape}, expected (N, {len(names)}) "
                f"for joints {names}"
            )
        return self._per_joint(names, lambda jf, rows: jf.torque(v[rows]), v)

    def presliding_torque(self, joint_names: Sequence[str], v: np.ndarray, state: np.ndarray) -> np.ndarray:
        """Friction torque [N m] (N, n) of each named joint from velocity [rad/s] and presliding state.

        Parameters
        ----------
        joint_names : sequence of str
            Names of the n columns.
        v : ndarray, shape (N, n)
            Joint velocities in rad/s.
        state : ndarray, shape (N, n)
            Presliding state in [-1, 1] (see
            :func:`arcollide.detect.filters.presliding_state` of :func:`arcollide.friction.standstill.presliding_travel`).
        """
        v = np.asarray(v, dtype=np.float64)
        state = np.asarray(state, dtype=np.float64)
        names = list(joint_names)
        if v.ndim != 2 or v.shape[1] != len(names) or state.shape != v.shape:
            raise FrictionError(
                f"{self._where()}: velocity {v.shape} and state {state.shape} must both be "
                f"(N, {len(names)}) for joints {names}"
            )
        return self._per_joint(names, lambda jf, rows: jf.presliding_torque(v[rows], state[rows]), v)

    def _per_joint(self, names: list[str], torque, v: np.ndarray) -> np.ndarray:
        """(N, n) of ``torque(joint friction, (row slice, column))`` per joint, in blocks of :data:`EVALUATION_ROWS`.

        The row blocks are the outer loop: every joint of a block is
        evaluated while its rows are in cache, so the log's columns are read
        and the result written in one pass over memory. Joint by joint over
        the whole log, each column's pass drew every row of the array through
        the cache again: an hour's presliding torque took 0.39 s that way and
        0.21 s this way, the plain torque 0.25 and 0.11 s (measured).
        """
        out = np.empty_like(v)
        joints = self._select(names)
        for s in range(0, v.shape[0], EVALUATION_ROWS):
            rows = slice(s, s + EVALUATION_ROWS)
            for i, jf in enumerate(joints):
                out[rows, i] = torque(jf, (rows, i))
        return out

    def static_levels(self, joint_names: Sequence[str]) -> np.ndarray:
        """Breakaway friction [N m] of each named joint, shape (n,)."""
        return np.array([jf.static_level for jf in self._select(list(joint_names))])



def friction_to_dict(fs: FrictionSet) -> dict[str, Any]:
    """The TOML document of ``fs`` as nested dicts (see module docstring)."""
    joints = {}
    for name, jf in fs.joints.items():
        joints[name] = {
            "model": jf.model,
            "v_min": jf.v_min,
            "v_max": jf.v_max,
            "params": dict(jf.params),
            "fit": {
                "rms": jf.rms,
                "r2": jf.r2,
                "n_plateaus": jf.n_plateaus,
                "n_levels": jf.n_levels,
                "criterion": jf.criterion,
            },
            "uncertainty": dict(jf.uncertainty),
            "candidates": {k: dict(v) for k, v in jf.candidates.items()},
            "gravity_check": dict(jf.gravity_check),
        }
    return toml_ready(
        {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "joints": joints,
            "provenance": dict(fs.provenance),
        }
    )


def write_friction(path: str | os.PathLike, fs: FrictionSet) -> Path:
    """Write ``fs`` as a friction TOML, atomically (no partial file on failure).

    Parameters
    ----------
    path : path-like
        Output file; parent directories are created.
    fs : FrictionSet
        Friction to write.

    Returns
    -------
    Path
        ``path``.
    """
    return write_toml(path, friction_to_dict(fs))


def _num(where: str, table: Mapping[str, Any], key: str, default: float | None = None) -> float:
    if key not in table:
        if default is not None:
            return default
        raise FrictionError(f"{where}: missing {key!r}")
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise FrictionError(f"{where}: {key!r} must be a number, got {value!r}")
    return float(value)


def load_friction(path: str | os.PathLike) -> FrictionSet:
    """Read a friction TOML written by :func:`write_friction` (or by hand).

    Only ``joints.<name>.model`` and ``joints.<name>.params`` are required;
    fit statistics, uncertainty, candidates and provenance are optional.

    Raises
    ------
    FrictionError
        One line naming the file: missing, not TOML, no joints, unknown model,
        missing or non-numeric parameter.
    """
    path = as_path(path)
    doc = read_toml(path, FrictionError, "friction file")
    check_format(doc, FORMAT, FORMAT_VERSION, FrictionError, str(path))
    joints_doc = doc.get("joints")
    if not isinstance(joints_doc, Mapping) or not joints_doc:
        raise FrictionError(f"{path}: no [joints.<name>] tables (not a friction file?)")
    joints: dict[str, JointFriction] = {}
    for name, table in joints_doc.items():
        where = f"{path}: joint {name}"
        if not isinstance(table, Mapping):
            raise FrictionError(f"{where}: expected a table, got {table!r}")
        model_name = table.get("model")
        if not isinstance(model_name, str):
            raise FrictionError(f"{where}: missing 'model'")
        try:
            model = get_model(model_name)
        except FrictionError as exc:
            raise FrictionError(f"{where}: {exc}") from None
        params_doc = table.get("params")
        if not isinstance(params_doc, Mapping):
            raise FrictionError(f"{where}: missing [joints.{name}.params]")
        params = {k: _num(f"{where} params", params_doc, k) for k in model.params}
        fit = table.get("fit", {}) or {}
        unc = table.get("uncertainty", {}) or {}
        nan = float("nan")
        try:
            joints[name] = JointFriction(
                joint=str(name),
                model=model_name,
                params=params,
                rms=_num(where, fit, "rms", nan),
                r2=_num(where, fit, "r2", nan),
                n_plateaus=int(_num(where, fit, "n_plateaus", 0)),
                n_levels=int(_num(where, fit, "n_levels", 0)),
                criterion=str(fit.get("criterion", "user")),
                v_min=_num(where, table, "v_min", nan),
                v_max=_num(where, table, "v_max", nan),
                uncertainty={k: _num(where, unc, k) for k in unc},
                candidates=dict(table.get("candidates", {}) or {}),
                gravity_check={k: _num(where, table.get("gravity_check", {}), k)
                               for k in (table.get("gravity_check", {}) or {})},
            )
        except FrictionError as exc:
            raise FrictionError(f"{where}: {exc}") from None
    provenance = doc.get("provenance", {})
    return FrictionSet(joints=joints, provenance=dict(provenance), source=path)
