"""Fitting friction models to measured (speed, friction) points.

Each model is linear in most of its parameters once the nonlinear ones are
fixed (:mod:`arcollide.friction.models`). The fit is a variable projection:

* inner problem, convex: for fixed nonlinear parameters, minimise the loss of
  ``B theta - f`` over the linear parameters ``theta`` subject to the model's
  sign constraints ``A theta >= 0`` (non-negative Coulomb, static and viscous
  levels). Solved with cvxpy (Clarabel). For the plain least-squares loss the
  unconstrained least-squares solution is computed first and used when it is
  already feasible -- then it *is* the constrained optimum (convex problem),
  and skipping the solver makes the outer search ~50x cheaper; cvxpy solves
  every case where a constraint is active, and every robust (Huber) fit.
* outer problem: a grid over the nonlinear parameters (log-spaced where the
  model says so), then a local refinement (bounded scalar search in 1-D,
  Nelder-Mead in 2-D) from the best grid point.

The static level (breakaway friction) lies below the lowest swept speed and is
extrapolated. To keep that extrapolation tied to the data, the Stribeck
excess must still hold at least ``MIN_SHAPE_AT_VMIN`` (30 %) of its static
value at the lowest measured speed; otherwise a very small Stribeck velocity
with a huge static level fits a few noisy points as well as a flat curve.

Model choice: the Bayesian information criterion
``BIC = n ln(RSS/n) + k ln n`` over the speed levels (n points, k parameters
of the model, nonlinear ones included) by default, or the Akaike criterion
``AIC = n ln(RSS/n) + 2k``. Models with fewer than ``k + 1`` points are not
candidates. BIC penalises extra parameters more at the ~10 levels of a sweep,
so a Stribeck term is chosen only when the data show a dip.

Uncertainty: standard deviation of each parameter from the linearised
covariance ``s^2 (J^T J)^-1`` of the (unweighted) fit, ``J`` the Jacobian of
the model at the speed levels with respect to all parameters and
``s^2 = RSS / (n - k)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arcollide.errors import FrictionError
from arcollide.friction.models import MODELS, FrictionModel, get_model

# Huber threshold in units of the robust residual scale (95 % efficiency).
HUBER_K = 1.345
CRITERIA = ("bic", "aic")
MIN_SHAPE_AT_VMIN = 0.3


@dataclass
class ModelFit:
    """One model fitted to the speed levels of one joint.

    Attributes
    ----------
    model : str
        Model name.
    params : dict
        Fitted parameters (units per model).
    rms : float
        RMS residual over the points, N m.
    r2 : float
        Coefficient of determination over the points.
    aic, bic : float
        Information criteria (see module notes).
    n_points, n_params : int
        Points fitted and parameters of the model.
    uncertainty : dict
        Standard deviation of each parameter (NaN where not identifiable).
    robust : bool
        Whether the Huber loss was used.
    """

    model: str
    params: dict[str, float]
    rms: float
    r2: float
    aic: float
    bic: float
    n_points: int
    n_params: int
    uncertainty: dict[str, float] = field(default_factory=dict)
    robust: bool = False

    def torque(self, v: np.ndarray) -> np.ndarray:
        """Fitted friction [N m] at velocity ``v`` [rad/s]."""
        return get_model(self.model).evaluate(self.params, v)

    def criterion(self, name: str) -> float:
        """Value of the information criterion ``name`` (``"aic"`` or ``"bic"``)."""
        return self.aic if name == "aic" else self.bic

    def summary(self) -> dict[str, Any]:
        """Plain dict for friction files and JSON (``params, rms, r2, aic, bic``)."""
        return {"params": dict(self.params), "rms": self.rms, "r2": self.r2,
                "aic": self.aic, "bic": self.bic}


class _InnerSolver:
    """Linear parameters for fixed nonlinear ones: min loss(B theta - f), A theta >= 0."""

    def __init__(self, model: FrictionModel, n: int, robust: bool):
        self.model = model
        self.robust = robust
        self.n = n
        self.A = model.constraint_matrix
        self.problem = None  # the convex problem, built when a fit first needs it

    def _build(self, cp) -> None:
        k = len(self.model.linear)
        self.B = cp.Parameter((self.n, k))
        self.f = cp.Parameter(self.n)
        self.theta = cp.Variable(k)
        r = self.B @ self.theta - self.f
        loss = cp.sum(cp.huber(r, HUBER_K)) if self.robust else cp.sum_squares(r)
        cons = [self.A @ self.theta >= 0] if self.A.size else []
        self.problem = cp.Problem(cp.Minimize(loss), cons)

    def loss(self, r: np.ndarray) -> float:
        if self.robust:
            a = np.abs(r)
            return float(np.sum(np.where(a <= HUBER_K, a**2, 2 * HUBER_K * a - HUBER_K**2)))
        return float(r @ r)

    def solve(self, B: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, float]:
        """Best ``theta`` and its loss; ``B`` and ``f`` already scaled."""
        if not self.robust:
            theta, *_ = np.linalg.lstsq(B, f, rcond=None)
            if not self.A.size or np.all(self.A @ theta >= -1e-10):
                return theta, self.loss(B @ theta - f)
        import cvxpy as cp  # here, not at module level: importing cvxpy takes about a second

        if self.problem is None:
            self._build(cp)
        self.B.value = B
        self.f.value = f
        try:
            self.problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError:
            return np.full(B.shape[1], np.nan), np.inf
        if self.theta.value is None:
            return np.full(B.shape[1], np.nan), np.inf
        theta = np.asarray(self.theta.value, dtype=float)
        # The interior-point solver stops a hair outside the boundary; put
        # parameters constrained to be non-negative back on it.
        for row in self.A:
            if np.count_nonzero(row) == 1:
                i = int(np.flatnonzero(row)[0])
                theta[i] = max(theta[i], 0.0)
        return theta, self.loss(B @ theta - f)


def _to_unit(model: FrictionModel, values: np.ndarray) -> np.ndarray:
    out = []
    for name, x in zip(model.nonlinear, values):
        lo, hi, log = model.nonlinear_bounds[name]
        out.append((np.log(x) - np.log(lo)) / (np.log(hi) - np.log(lo)) if log else (x - lo) / (hi - lo))
    return np.array(out)


def _from_unit(model: FrictionModel, u: np.ndarray) -> np.ndarray:
    out = []
    for name, x in zip(model.nonlinear, np.clip(u, 0.0, 1.0)):
        lo, hi, log = model.nonlinear_bounds[name]
        out.append(float(np.exp(np.log(lo) + x * (np.log(hi) - np.log(lo)))) if log else lo + x * (hi - lo))
    return np.array(out)


def _stats(model: FrictionModel, params: dict[str, float], v: np.ndarray, f: np.ndarray):
    resid = model.evaluate(params, v) - f
    n = v.size
    k = len(model.params)
    rss = float(resid @ resid)
    tss = float(np.sum((f - f.mean()) ** 2))
    rss_floor = max(rss, 1e-300 + 1e-24 * float(f @ f))
    aic = n * np.log(rss_floor / n) + 2 * k
    bic = n * np.log(rss_floor / n) + k * np.log(n)
    r2 = 1.0 - rss / tss if tss > 0 else float("nan")
    return float(np.sqrt(rss / n)), float(r2), float(aic), float(bic), rss


def _uncertainty(model: FrictionModel, params: dict[str, float], v: np.ndarray, rss: float):
    n, k = v.size, len(model.params)
    if n <= k:
        return {p: float("nan") for p in model.params}
    cols = []
    for name in model.params:
        x = params[name]
        h = 1e-6 * max(abs(x), 1e-3)
        up, dn = dict(params), dict(params)
        up[name] = x + h
        dn[name] = x - h
        if name in model.nonlinear and dn[name] <= 0:
            dn[name] = x
            cols.append((model.evaluate(up, v) - model.evaluate(dn, v)) / h)
        else:
            cols.append((model.evaluate(up, v) - model.evaluate(dn, v)) / (2 * h))
    J = np.column_stack(cols)
    s2 = rss / (n - k)
    cov = s2 * np.linalg.pinv(J.T @ J)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return {p: float(s) for p, s in zip(model.params, std)}


def min_points(model_name: str) -> int:
    """Fewest speed levels a model can be fitted to: parameters + 1."""
    return len(get_model(model_name).params) + 1


def fit_model(
    model_name: str,
    v: np.ndarray,
    f: np.ndarray,
    robust: bool = False,
    grid: int = 24,
) -> ModelFit:
    """Fit one model to measured friction points.

    Parameters
    ----------
    model_name : str
        A key of :data:`MODELS`.
    v : ndarray, shape (m,)
        Positive speeds in rad/s.
    f : ndarray, shape (m,)
        Measured friction at those speeds in N m.
    robust : bool
        Huber loss (threshold ``1.345`` robust residual scales, the scale from
        a least-squares fit's median absolute residual) instead of squares.
    grid : int
        Grid points per nonlinear parameter of the outer search.

    Returns
    -------
    ModelFit

    Raises
    ------
    FrictionError
        Fewer points than :func:`min_points`.
    """
    model = get_model(model_name)
    v = np.asarray(v, dtype=float)
    f = np.asarray(f, dtype=float)
    if v.size < min_points(model_name):
        raise FrictionError(
            f"model {model_name!r} needs at least {min_points(model_name)} speed levels, got {v.size}"
        )
    scale = float(np.max(np.abs(f))) or 1.0
    if robust:
        base = fit_model(model_name, v, f, robust=False, grid=grid)
        resid = base.torque(v) - f
        sigma = 1.4826 * float(np.median(np.abs(resid - np.median(resid))))
        scale = max(sigma, 1e-3 * scale)
    fs = f / scale
    solver = _InnerSolver(model, v.size, robust)

    v_low = float(np.min(np.abs(v)))

    def inner(values: np.ndarray) -> tuple[np.ndarray, float]:
        nl = dict(zip(model.nonlinear, values))
        if model.stribeck_shape is not None:
            shape = float(model.stribeck_shape(nl, np.array([v_low]))[0])
            if shape < MIN_SHAPE_AT_VMIN:
                # Distance past the limit keeps the local search moving back.
                return np.full(len(model.linear), np.nan), 1e6 * (1.0 + MIN_SHAPE_AT_VMIN - shape)
        return solver.solve(model.basis(nl, v), fs)

    if not model.nonlinear:
        best_nl = np.array([])
    else:
        from scipy import optimize  # here: only the models with nonlinear parameters need it

        axes = [np.linspace(0.0, 1.0, grid if len(model.nonlinear) == 1 else max(6, grid // 2 if i else grid))
                for i in range(len(model.nonlinear))]
        mesh = np.meshgrid(*axes, indexing="ij")
        units = np.column_stack([m.ravel() for m in mesh])
        losses = np.array([inner(_from_unit(model, u))[1] for u in units])
        u0 = units[int(np.argmin(losses))]
        if len(model.nonlinear) == 1:
            step = 1.0 / (grid - 1)
            res = optimize.minimize_scalar(
                lambda x: inner(_from_unit(model, np.array([x])))[1],
                bounds=(max(0.0, u0[0] - step), min(1.0, u0[0] + step)),
                method="bounded", options={"xatol": 1e-4},
            )
            u_best = np.array([res.x]) if res.fun <= losses.min() else u0
        else:
            res = optimize.minimize(
                lambda u: inner(_from_unit(model, u))[1] + 1e3 * np.sum(np.clip(np.abs(u - 0.5) - 0.5, 0, None)),
                u0, method="Nelder-Mead",
                options={"xatol": 1e-4, "fatol": 1e-10, "maxiter": 400,
                         "initial_simplex": np.vstack([u0, u0 + np.diag(np.full(u0.size, 0.04))])},
            )
            u_best = np.clip(res.x, 0.0, 1.0) if res.fun <= losses.min() else u0
        best_nl = _from_unit(model, u_best)
    theta, _ = inner(best_nl)
    if not np.all(np.isfinite(theta)):
        raise FrictionError(f"model {model_name!r}: the fit did not converge")
    params = dict(zip(model.nonlinear, (float(x) for x in best_nl)))
    for name, value in zip(model.linear, theta * scale):
        params[name] = float(value)
    params = {p: params[p] for p in model.params}
    rms, r2, aic, bic, rss = _stats(model, params, v, f)
    return ModelFit(
        model=model_name, params=params, rms=rms, r2=r2, aic=aic, bic=bic,
        n_points=int(v.size), n_params=len(model.params),
        uncertainty=_uncertainty(model, params, v, rss), robust=robust,
    )


def fit_candidates(
    v: np.ndarray,
    f: np.ndarray,
    models: Sequence[str] | None = None,
    robust: bool = False,
    criterion: str = "bic",
) -> tuple[dict[str, ModelFit], str]:
    """Fit several models and pick one by an information criterion.

    Parameters
    ----------
    v, f : ndarray, shape (m,)
        Speeds [rad/s] and measured friction [N m].
    models : sequence of str, optional
        Candidates (default every model). Those needing more points than given
        are skipped.
    robust : bool
        Huber loss.
    criterion : {"bic", "aic"}
        Information criterion for the choice.

    Returns
    -------
    fits : dict
        ``name -> ModelFit`` of every model that could be fitted.
    chosen : str
        Name of the model with the lowest criterion.
    """
    if criterion not in CRITERIA:
        raise FrictionError(f"unknown information criterion {criterion!r} (use one of {CRITERIA})")
    names = list(models) if models is not None else list(MODELS)
    fits = {}
    for name in names:
        if np.asarray(v).size >= min_points(name):
            fits[name] = fit_model(name, v, f, robust=robust)
    if not fits:
        need = min(min_points(n) for n in names)
        raise FrictionError(f"needs at least {need} speed levels, got {np.asarray(v).size}")
    chosen = min(fits, key=lambda n: fits[n].criterion(criterion))
    return fits, chosen
