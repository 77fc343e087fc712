"""Joint friction models: named, odd in velocity, linear in most parameters.

Every model maps joint velocity ``v`` [rad/s] to friction torque [N m] at the
joint output and is odd, ``tau_F(-v) = -tau_F(v)``, with ``tau_F(0) = 0``.
Each model is *linear* in some parameters once the others (the *nonlinear*
ones: a decay rate, a Stribeck velocity, a shape exponent) are fixed, so the
fit is a convex problem in the linear parameters inside a small search over the
nonlinear ones (see :mod:`arcollide.friction.fit`).

Models
------
``paper``
    ``sign(v) (a + b exp(-c |v|)) + d v`` -- the paper's eq. 10 read with odd
    symmetry (docs/method.md, Friction models). ``a`` [N m] Coulomb level, ``b`` [N m] Stribeck
    excess (positive: a dip after breakaway; negative allowed so that a joint
    whose friction rises faster at low speed is still described), ``c``
    [s/rad] decay rate, ``d`` [N m s/rad] viscous coefficient.
``coulomb_viscous``
    ``Fc sign(v) + sigma2 v``.
``stribeck``
    ``sign(v) (Fc + (Fs - Fc) exp(-(|v|/vs)^delta)) + sigma2 v`` -- also the
    steady-state curve of the LuGre model. ``Fc`` [N m] Coulomb, ``Fs`` [N m]
    static (breakaway), ``vs`` [rad/s] Stribeck velocity, ``delta`` [-] shape
    exponent, ``sigma2`` [N m s/rad] viscous.
``sigmoid``
    ``Fc tanh(v / vt) + sigma2 v`` -- continuous through zero, for users that
    need a friction estimate without the sign discontinuity at standstill (the
    torque ramps up over ``|v| < ~2 vt``). ``vt`` [rad/s] transition speed.
    It has no Stribeck hump: where a joint has one, the information criterion
    prefers ``stribeck`` or ``paper``.

The *sliding level* at speed ``w >= 0`` is the model's friction magnitude
without the viscous term, ``|tau_F(w)| - viscous w``, taken as ``w -> 0+``
at ``w = 0``; for ``sigmoid`` it is ``Fc`` at every speed (its ``tanh``
smoothing stands in for a presliding state, which the presliding friction
of the detectors supplies itself). It scales the presliding state
``s in [-1, 1]``: ``tau_F = s * level(|v|) + viscous v``.

The *static level* of a model is the breakaway torque, the friction magnitude
just after motion starts: ``lim |tau_F(v)|`` as ``v -> 0+`` for the three
discontinuous models (``a + b``, ``Fc``, ``Fs``), and ``Fc`` for ``sigmoid``
(its plateau level past the smooth transition). Detectors use it as the bound
of friction at standstill.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from arcollide.errors import FrictionError

Basis = Callable[[Mapping[str, float], np.ndarray], np.ndarray]


@dataclass(frozen=True)
class FrictionModel:
    """One named friction model.

    Attributes
    ----------
    name : str
        Registry key, written to friction files.
    params : tuple of str
        Every parameter name, in display order.
    linear : tuple of str
        Parameters that enter linearly once ``nonlinear`` ones are fixed; the
        columns of :meth:`basis` are in this order.
    nonlinear : tuple of str
        Parameters searched over in the outer loop of a fit.
    nonlinear_bounds : dict
        ``name -> (low, high, log_scale)`` search range of each nonlinear
        parameter; velocities in rad/s, rates in s/rad.
    formula : str
        The expression, for documentation and reports.
    viscous : str
        Name of the viscous coefficient (N m s/rad).
    """

    name: str
    params: tuple[str, ...]
    linear: tuple[str, ...]
    nonlinear: tuple[str, ...]
    nonlinear_bounds: dict[str, tuple[float, float, bool]]
    formula: str
    viscous: str
    _basis: Basis
    _static: Callable[[Mapping[str, float]], float]
    # Linear inequality constraints A @ theta >= 0 on the linear parameters,
    # rows over `linear`: friction that dissipates energy at every speed.
    constraint_rows: tuple[tuple[float, ...], ...] = ()
    # Decay of the Stribeck excess, shape(nonlinear, v) in [0, 1] (1 at v=0),
    # for models that have one: limits how far the static level is
    # extrapolated below the lowest measured speed (see fit.py).
    stribeck_shape: Callable[[Mapping[str, float], np.ndarray], np.ndarray] | None = None

    def basis(self, nonlinear_params: Mapping[str, float], v: np.ndarray) -> np.ndarray:
        """Design matrix of the linear parameters at fixed nonlinear ones.

        Parameters
        ----------
        nonlinear_params : mapping
            Values of :attr:`nonlinear` (units per the model).
        v : ndarray, shape (N,)
            Joint velocity in rad/s.

        Returns
        -------
        ndarray, shape (N, len(linear))
            ``tau_F(v) = basis @ theta`` in N m for linear parameters ``theta``.
        """
        v = np.asarray(v, dtype=np.float64)
        return self._basis(nonlinear_params, v)

    def evaluate(self, params: Mapping[str, float], v: np.ndarray) -> np.ndarray:
        """Friction torque [N m] at velocity ``v`` [rad/s] (any shape)."""
        check_params(self.name, params)
        v = np.asarray(v, dtype=np.float64)
        flat = v.reshape(-1)
        theta = np.array([float(params[k]) for k in self.linear])
        return (self.basis(params, flat) @ theta).reshape(v.shape)

    def sliding_level(self, params: Mapping[str, float], speed: np.ndarray) -> np.ndarray:
        """Friction magnitude without the viscous term [N m] at ``speed`` >= 0 [rad/s] (module notes)."""
        check_params(self.name, params)
        speed = np.abs(np.asarray(speed, dtype=np.float64))
        if self.name == "sigmoid":
            return np.full(speed.shape, float(params["Fc"]))
        # The discontinuous models are sign(v) times a level; just above 0 is the limit 0+.
        w = np.maximum(speed, np.finfo(np.float64).tiny)
        return self.evaluate(params, w) - float(params[self.viscous]) * w

    def static_level(self, params: Mapping[str, float]) -> float:
        """Breakaway friction magnitude [N m] (see module notes)."""
        check_params(self.name, params)
        return float(self._static(params))

    @property
    def constraint_matrix(self) -> np.ndarray:
        """``A`` with ``A @ theta >= 0`` for admissible linear parameters."""
        if not self.constraint_rows:
            return np.zeros((0, len(self.linear)))
        return np.array(self.constraint_rows, dtype=np.float64)


def _paper_basis(p: Mapping[str, float], v: np.ndarray) -> np.ndarray:
    s = np.sign(v)
    return np.column_stack([s, s * np.exp(-float(p["c"]) * np.abs(v)), v])


def _cv_basis(p: Mapping[str, float], v: np.ndarray) -> np.ndarray:
    return np.column_stack([np.sign(v), v])


def _stribeck_shape(p: Mapping[str, float], v: np.ndarray) -> np.ndarray:
    return np.exp(-((np.abs(v) / float(p["vs"])) ** float(p["delta"])))


def _stribeck_basis(p: Mapping[str, float], v: np.ndarray) -> np.ndarray:
    s = np.sign(v)
    e = _stribeck_shape(p, v)
    # Linear in (Fc, Fs, sigma2): Fc (1 - e) + Fs e.
    return np.column_stack([s * (1.0 - e), s * e, v])


def _sigmoid_basis(p: Mapping[str, float], v: np.ndarray) -> np.ndarray:
    return np.column_stack([np.tanh(v / float(p["vt"])), v])


MODELS: dict[str, FrictionModel] = {
    "paper": FrictionModel(
        name="paper",
        params=("a", "b", "c", "d"),
        linear=("a", "b", "d"),
        nonlinear=("c",),
        nonlinear_bounds={"c": (0.1, 500.0, True)},
        formula="sign(v) (a + b exp(-c |v|)) + d v",
        viscous="d",
        _basis=_paper_basis,
        _static=lambda p: float(p["a"]) + float(p["b"]),
        # a >= 0, a + b >= 0 (breakaway), d >= 0.
        constraint_rows=((1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
        stribeck_shape=lambda p, v: np.exp(-float(p["c"]) * np.abs(v)),
    ),
    "coulomb_viscous": FrictionModel(
        name="coulomb_viscous",
        params=("Fc", "sigma2"),
        linear=("Fc", "sigma2"),
        nonlinear=(),
        nonlinear_bounds={},
        formula="Fc sign(v) + sigma2 v",
        viscous="sigma2",
        _basis=_cv_basis,
        _static=lambda p: float(p["Fc"]),
        constraint_rows=((1.0, 0.0), (0.0, 1.0)),
    ),
    "stribeck": FrictionModel(
        name="stribeck",
        params=("Fc", "Fs", "vs", "delta", "sigma2"),
        linear=("Fc", "Fs", "sigma2"),
        nonlinear=("vs", "delta"),
        nonlinear_bounds={"vs": (0.002, 2.0, True), "delta": (0.5, 3.0, False)},
        formula="sign(v) (Fc + (Fs - Fc) exp(-(|v|/vs)^delta)) + sigma2 v",
        viscous="sigma2",
        _basis=_stribeck_basis,
        _static=lambda p: float(p["Fs"]),
        constraint_rows=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
        stribeck_shape=_stribeck_shape,
    ),
    "sigmoid": FrictionModel(
        name="sigmoid",
        params=("Fc", "vt", "sigma2"),
        linear=("Fc", "sigma2"),
        nonlinear=("vt",),
        nonlinear_bounds={"vt": (1e-4, 0.5, True)},
        formula="Fc tanh(v / vt) + sigma2 v",
        viscous="sigma2",
        _basis=_sigmoid_basis,
        _static=lambda p: float(p["Fc"]),
        constraint_rows=((1.0, 0.0), (0.0, 1.0)),
    ),
}


def get_model(name: str) -> FrictionModel:
    """The model called ``name``; :class:`FrictionError` listing the known ones."""
    try:
        return MODELS[name]
    except KeyError:
        raise FrictionError(
            f"unknown friction model {name!r} (known: {', '.join(MODELS)})"
        ) from None


def check_params(model_name: str, params: Mapping[str, float]) -> None:
    """Raise :class:`FrictionError` if ``params`` lacks a parameter of the model."""
    model = get_model(model_name)
    missing = [k for k in model.params if k not in params]
    if missing:
        raise FrictionError(
            f"friction model {model_name!r} needs parameters {list(model.params)}, "
            f"missing {missing}"
        )
    bad = [k for k in model.params if not np.isfinite(float(params[k]))]
    if bad:
        raise FrictionError(f"friction model {model_name!r}: parameters {bad} are not finite")
    for k in model.nonlinear:
        if float(params[k]) <= 0.0:
            raise FrictionError(
                f"friction model {model_name!r}: parameter {k} must be positive, got {params[k]}"
            )


def evaluate(model_name: str, params: Mapping[str, float], v: np.ndarray) -> np.ndarray:
    """Friction torque of a named model.

    Parameters
    ----------
    model_name : str
        A key of :data:`MODELS`.
    params : mapping
        Every parameter of the model (units in the module notes).
    v : ndarray
        Joint velocity in rad/s, any shape.

    Returns
    -------
    ndarray
        Friction torque in N m, same shape as ``v``; odd in ``v``, zero at 0.
    """
    return get_model(model_name).evaluate(params, v)


def static_level(model_name: str, params: Mapping[str, float]) -> float:
    """Breakaway friction magnitude [N m] of a named model (module notes)."""
    return get_model(model_name).static_level(params)
