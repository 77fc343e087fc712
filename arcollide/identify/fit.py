"""Identify payload, reflected rotor inertia and link corrections from ordinary logs.

Method (the integral, or momentum, form: no acceleration is ever needed):
over a window ``[t1, t2]`` of collision-free motion,

    p(t2) - p(t1) - integral (C^T q' - g) dt  =  integral (tau_m - tau_F) dt

and the left side is linear in the inertial parameters theta
(:mod:`arcollide.identify.regressor`). Windows are cut from the collision-free
time of every log (outside label windows, with a margin), one row per window
and joint. A joint's row is dropped where that joint stands still inside the
window, because friction at standstill is not a function of velocity and
would bias the fit.

The parameters are solved with cvxpy as a regularized least-squares problem
(Huber loss with ``robust=True``):

* links: ``theta_link = theta_nominal + delta``, ``delta`` pulled toward zero
  with a weight relative to each parameter's physical scale, so that
  directions the data cannot see stay nominal;
* payload at the flange: free (a weak pull toward no payload);
* reflected rotor inertia: weakly pulled toward the nominal value;
* physical consistency: every body's 4x4 pseudo-inertia matrix positive
  semidefinite (Wensing, Kim and Slotine 2017), which also makes masses
  non-negative; rotor inertia non-negative.

Rows are weighted per joint by that joint's noise floor (the misfit of a
barely regularized least-squares fit), so every joint counts by its precision.

What the data determine: some parameter directions change no joint torque on
any motion (a rotor and the link inertia its joint turns the same way; a
payload and the last link without logs of the arm without it), so only
combinations, the base parameters of :func:`arcollide.identify.regressor.structure`,
are identifiable. Each parameter is reported either as identified on its own,
with the least-squares standard error, or as the group (a determined
combination) it belongs to, with that group's standard error. The standard
error of a determined combination ``c @ theta`` is that of the least-squares
estimate on the weighted equations restricted to the determined directions,
``sqrt(c^T G^-1 Omega G^-1 c)`` with ``G = A_w^T A_w`` and Omega from the
residuals (errors may differ between rows and be shared by windows up to
:data:`NEIGHBOUR_LAGS` apart, see :func:`base_covariance`). A bias that every window
shares (a friction model that is off) is not in it. A parameter, or group,
counts as determined when its standard error is below half the prior
(regularization) standard deviation.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from arcollide.errors import ArcollideWarning, IdentificationError
from arcollide.identify.regressor import (
    ParameterGroup,
    Structure,
    n_parameters,
    nominal_parameters,
    parameter_labels,
    regressors,
    structure,
)
from arcollide.logs.jointlog import JointLog
from arcollide.robot.model import Inertial, RobotModel
from arcollide.robot.parameters import PARAMS_PER_BODY, inertial_from_parameters


@dataclass
class WindowData:
    """Momentum-form equations ``A theta = b`` of one or more logs.

    Attributes
    ----------
    a : ndarray, shape (R, P)
        One row per (window, joint), in kg m^2/s.
    b : ndarray, shape (R,)
        Integral of ``tau_m - tau_F`` over the window, in N m s.
    joint : ndarray, shape (R,)
        Joint index of each row.
    duration_s : float
        Collision-free time the windows cover.
    unloaded : ndarray, shape (R,), bool, optional
        Rows of logs of the arm without its payload (their payload columns
        are zero); none when not given.
    segment : ndarray, shape (R,), int, optional
        Collision-free stretch each row comes from (unique over the logs).
    window : ndarray, shape (R,), int, optional
        Position of the row's window in its stretch (consecutive windows
        are consecutive integers): the standard errors allow for errors
        that neighbouring windows share.
    """

    a: np.ndarray
    b: np.ndarray
    joint: np.ndarray
    duration_s: float
    unloaded: np.ndarray | None = None
    segment: np.ndarray | None = None
    window: np.ndarray | None = None

    def without_payload(self) -> WindowData:
        """The same equations as those of the arm without its payload: the same link and rotor
        parameters, no payload term."""
        a = self.a.copy()
        n = (a.shape[1] - PARAMS_PER_BODY) // (PARAMS_PER_BODY + 1)
        a[:, PARAMS_PER_BODY * n : PARAMS_PER_BODY * (n + 1)] = 0.0
        return WindowData(a, self.b, self.joint, self.duration_s, np.ones(a.shape[0], dtype=bool),
                          self.segment, self.window)

    def unloaded_rows(self) -> np.ndarray:
        """Boolean per row: a row of the arm without its payload."""
        return np.zeros(self.a.shape[0], dtype=bool) if self.unloaded is None else self.unloaded

    def window_ids(self) -> tuple[np.ndarray, np.ndarray]:
        """(segment, window) per row; without them every row is a stretch of its own."""
        rows = self.a.shape[0]
        if self.segment is None or self.window is None:
            return np.arange(rows), np.zeros(rows, dtype=int)
        return self.segment, self.window

    @staticmethod
    def concatenate(parts: Sequence[WindowData]) -> WindowData:
        n_par = parts[0].a.shape[1] if parts else 0
        segments, offset = [], 0
        for p in parts:
            seg, _ = p.window_ids()
            segments.append(seg + offset)
            offset += int(seg.max()) + 1 if seg.size else 0
        return WindowData(
            a=np.concatenate([p.a for p in parts]) if parts else np.zeros((0, n_par)),
            b=np.concatenate([p.b for p in parts]) if parts else np.zeros(0),
            joint=np.concatenate([p.joint for p in parts]) if parts else np.zeros(0, int),
            duration_s=float(sum(p.duration_s for p in parts)),
            unloaded=np.concatenate([p.unloaded_rows() for p in parts]) if parts else np.zeros(0, bool),
            segment=np.concatenate(segments) if parts else np.zeros(0, int),
            window=np.concatenate([p.window_ids()[1] for p in parts]) if parts else np.zeros(0, int),
        )


MIN_DURATION_S = 5.0
"""Least collision-free moving time the identification accepts, s: twenty windows of 0.25 s, 120 equations on
a six-joint arm, more than its 76 parameters when every joint moves."""


def free_segments(log: JointLog, windows: np.ndarray | None, margin_s: float) -> list[slice]:
    """Index ranges of the log outside label windows (widened by ``margin_s`` seconds)."""
    keep = np.ones(log.n_samples, dtype=bool)
    if windows is not None:
        for start, end in np.atleast_2d(windows):
            keep &= ~((log.t >= start - margin_s) & (log.t <= end + margin_s))
    edges = np.flatnonzero(np.diff(np.concatenate(([0], keep.astype(np.int8), [0]))))
    return [slice(s, e) for s, e in zip(edges[::2], edges[1::2])]


def window_equations(
    model: RobotModel,
    log: JointLog,
    friction_torque: np.ndarray,
    label_windows: np.ndarray | None = None,
    window_s: float = 0.25,
    margin_s: float = 0.5,
    standstill: float = 0.005,
    regressor_step: int = 5,
) -> WindowData:
    """Momentum-form equations of one log.

    Parameters
    ----------
    model : RobotModel
        Nominal model (its joint order is the log's column order).
    log : JointLog
        Log with columns in the model's joint order.
    friction_torque : ndarray, shape (N, n)
        Friction torque tau_F at every sample, N m.
    label_windows : ndarray, shape (K, 2), optional
        Collision windows (start, end) in seconds to leave out.
    window_s : float
        Window length in seconds.
    margin_s : float
        Time in seconds left out before and after every label window.
    standstill : float
        |q'| in rad/s below which a joint counts as standing still; its row
        is dropped for windows where that happens.
    regressor_step : int
        The regressor is integrated on every ``regressor_step``-th sample
        (trapezoid on the actual times, window ends always included): it is
        a smooth function of the motion, so 1 kHz logs lose nothing at
        200 Hz, while the measured torque is integrated at the full rate.
    """
    n = model.n
    rows_a, rows_b, rows_j, rows_seg, rows_win = [], [], [], [], []
    covered = 0.0
    u = log.tau - friction_torque
    for seg in free_segments(log, label_windows, margin_s):
        t = log.t[seg]
        if t.size < 3 or t[-1] - t[0] < window_s:
            continue
        # Window boundaries at multiples of window_s from the segment start.
        n_win = int((t[-1] - t[0]) // window_s)
        bounds = np.searchsorted(t, t[0] + window_s * np.arange(n_win + 1))
        bounds[-1] = min(bounds[-1], t.size - 1)
        q, dq = log.q[seg], log.dq[seg]
        dt = np.diff(t)
        # Regressor on a coarse grid that contains every window boundary.
        grid = np.union1d(np.arange(0, t.size, max(1, regressor_step)), bounds)
        y_p, y_b = regressors(model, q[grid], dq[grid])
        dt_grid = np.diff(t[grid])
        cum_yb = np.concatenate(
            (np.zeros((1,) + y_b.shape[1:]),
             np.cumsum(0.5 * (y_b[1:] + y_b[:-1]) * dt_grid[:, None, None], axis=0))
        )
        at = np.searchsorted(grid, bounds)  # boundary positions on the grid
        cum_u = np.concatenate((np.zeros((1, n)), np.cumsum(0.5 * (u[seg][1:] + u[seg][:-1]) * dt[:, None], axis=0)))
        moving = np.abs(dq) >= standstill
        cum_still = np.concatenate((np.zeros((1, n), int), np.cumsum(~moving, axis=0)))
        s, e = bounds[:-1], bounds[1:]
        gs, ge = at[:-1], at[1:]
        valid = e > s
        s, e, gs, ge = s[valid], e[valid], gs[valid], ge[valid]
        a = y_p[ge] - y_p[gs] - (cum_yb[ge] - cum_yb[gs])  # (W, n, P)
        b = cum_u[e] - cum_u[s]  # (W, n)
        still = (cum_still[e + 1] - cum_still[s]) > 0
        ok = ~still
        rows_a.append(a[ok])
        rows_b.append(b[ok])
        rows_j.append(np.broadcast_to(np.arange(n), ok.shape)[ok])
        rows_win.append(np.broadcast_to(np.arange(ok.shape[0])[:, None], ok.shape)[ok])
        rows_seg.append(np.full(int(ok.sum()), len(rows_seg)))
        covered += float(np.sum(t[e] - t[s]))
    if not rows_a:
        return WindowData(np.zeros((0, n_parameters(model))), np.zeros(0), np.zeros(0, int), 0.0)
    return WindowData(np.concatenate(rows_a), np.concatenate(rows_b), np.concatenate(rows_j), covered,
                      segment=np.concatenate(rows_seg), window=np.concatenate(rows_win))


def _prior_scale(model: RobotModel) -> np.ndarray:
    """Standard deviation of the prior on each parameter (regularization scale).

    Links: 20 % of the mass, 20 % of mass times a link-length scale for the
    first moments, 20 % of the largest rotational inertia (plus a floor) for
    the inertia entries. Payload: 10 kg-class bounds (weak). Rotor: 100 %
    of the nominal reflected inertia, and never less than 0.005 kg m^2 per
    N m of torque limit (the order of a harmonic-drive joint's ``J_m G^2``),
    so that a model without rotor inertia (most URDFs) is free to gain it.
    """
    scale = []
    for j in model.joints:
        m = max(j.link.mass, 0.05)
        length = max(np.linalg.norm(j.link.com), 0.05)
        inertia = max(np.abs(j.link.inertia).max() + m * length**2, 1e-4)
        scale += [0.2 * m] + [0.2 * m * length] * 3 + [0.2 * inertia] * 6
    scale += [10.0] + [1.0] * 3 + [0.5] * 6
    tau_max = np.where(np.isfinite(model.tau_max), model.tau_max, 10.0)
    scale += list(np.maximum(model.reflected_inertia, np.maximum(0.005 * tau_max, 0.01)))
    return np.asarray(scale, dtype=float)


@dataclass
class KeyParameter:
    """One parameter fit-model reports, and what the data determine about it.

    Attributes
    ----------
    name : str
        What it is, for people ("rotor inertia of joint_2").
    label : str
        Its label in theta (:func:`arcollide.identify.regressor.parameter_labels`).
    index : int
        Its index in theta.
    unit : str
    value, nominal : float
        Identified and nominal value. Where the parameter is only determined
        in a group, ``value`` is the fit's split of the group (pulled toward
        the nominal model), not a measurement.
    standard_error : float
        Least-squares standard error; inf where the parameter is not
        determined on its own.
    status : str
        ``identified`` (determined on its own), ``grouped`` (only its group is
        determined), ``not excited`` (determined in principle, on its own or
        as a group, but not by these logs), ``no effect`` (changes no joint
        torque on any motion).
    group : ParameterGroup or None
        The shortest determined combination holding it (None where it is
        determined on its own or has no effect).
    group_text : str
        That combination written out, "" without one.
    group_value, group_nominal, group_standard_error : float
        Its identified value, nominal value and standard error (NaN without one).
    group_text_labels : tuple of str
        Labels of the group's members, in its order.
    """

    name: str
    label: str
    index: int
    unit: str
    value: float
    nominal: float
    standard_error: float
    status: str
    group: ParameterGroup | None = None
    group_text: str = ""
    group_value: float = float("nan")
    group_nominal: float = float("nan")
    group_standard_error: float = float("nan")
    group_text_labels: tuple[str, ...] = ()

    @property
    def identified(self) -> bool:
        """Determined on its own by these logs."""
        return self.status == "identified"

    def group_terms(self) -> dict[str, float]:
        """``label -> coefficient`` of the group (empty without one); labels as in theta."""
        if self.group is None:
            return {}
        labels = self.group_text_labels
        return {labels[i]: float(c) for i, c in enumerate(self.group.coefficients)}

    def as_dict(self) -> dict:
        """Plain dict (JSON and TOML safe: no None, no infinity)."""
        out = {"status": self.status, "value": float(self.value), "nominal": float(self.nominal),
               "unit": self.unit}
        if np.isfinite(self.standard_error):
            out["standard_error"] = float(self.standard_error)
        if self.group is not None:
            out["group"] = self.group_text
            out["group_terms"] = self.group_terms()
            out["group_value"] = float(self.group_value)
            out["group_nominal"] = float(self.group_nominal)
            if np.isfinite(self.group_standard_error):
                out["group_standard_error"] = float(self.group_standard_error)
        return out

    def describe(self, digits: int = 4) -> str:
        """One line: the value with its standard error, or the group it is determined in."""
        if self.status == "no effect":
            return f"{self.name}: changes no joint torque on any motion, so no log can identify it"
        if self.group is None:
            spread = f" +/- {self.standard_error:.2g}" if np.isfinite(self.standard_error) else ""
            tail = "" if self.identified else ", not identified: these logs do not excite it"
            return (f"{self.name}: {self.value:.{digits}g}{spread} {self.unit} "
                    f"(nominal {self.nominal:.{digits}g}){tail}")
        text = (f"{self.name}: not identified on its own; the logs determine {self.group_text} = "
                f"{self.group_value:.{digits}g} +/- {self.group_standard_error:.2g} {self.unit} "
                f"(nominal {self.group_nominal:.{digits}g})")
        return text + ("" if self.status == "grouped" else ", and not even that well: these logs do not excite it")


@dataclass
class IdentificationResult:
    """Identified model and what the data could see.

    Attributes
    ----------
    model : RobotModel
        The nominal model with identified link parameters, payload merged
        into the last link, and identified rotor inertia.
    links : list of Inertial
        Identified link parameters without the payload, link frames.
    theta : ndarray, shape (P,)
        Identified parameter vector (see :mod:`arcollide.identify.regressor`).
    theta_nominal : ndarray, shape (P,)
    prior_std : ndarray, shape (P,)
        Regularization scale of each parameter.
    labels : list of str
    payload : Inertial
        Identified payload (flange frame).
    rotor_inertia : ndarray, shape (n,)
        Identified motor-side rotor inertia in kg m^2.
    condition : float
        Condition number of the column-scaled, weighted data matrix.
    rows : int
        Equations used (windows x joints).
    duration_s : float
        Collision-free time used, seconds.
    joint_weights : ndarray, shape (n,)
        Row weight of each joint (1 / its noise floor, 1/(N m s)).
    standard_error : ndarray, shape (P,)
        Least-squares standard error of each parameter (same units); inf
        where a parameter is not determined on its own by any motion.
    structure : Structure or None
        The base-parameter structure of the regressor (what any motion determines).
    key_parameters : list of KeyParameter
        Reflected rotor inertias, payload mass and link masses with what the
        data determine about each.
    residual_std : float
        Weighted residual standard deviation of the least-squares fit
        (dimensionless: rows are weighted by their joint's noise floor).
    """

    model: RobotModel
    links: list[Inertial]
    theta: np.ndarray
    theta_nominal: np.ndarray
    prior_std: np.ndarray
    labels: list[str]
    payload: Inertial
    rotor_inertia: np.ndarray
    condition: float
    rows: int
    duration_s: float
    joint_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    standard_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    structure: Structure | None = None
    key_parameters: list[KeyParameter] = field(default_factory=list)
    residual_std: float = float("nan")

    def identified(self) -> np.ndarray:
        """Boolean per parameter: determined on its own, with a standard error below half the prior's."""
        return self.standard_error < 0.5 * self.prior_std

    def key_parameter(self, label: str) -> KeyParameter:
        """The key parameter with this theta label (``"joint_2.rotor"``, ``"payload.m"``, ``"link_3.m"``)."""
        for kp in self.key_parameters:
            if kp.label == label:
                return kp
        raise KeyError(label)


def _pseudo_inertia_expr(pi):
    import cvxpy as cp

    ixx, ixy, ixz, iyy, iyz, izz = pi[4], pi[5], pi[6], pi[7], pi[8], pi[9]
    half_trace = 0.5 * (ixx + iyy + izz)
    return cp.bmat(
        [
            [half_trace - ixx, -ixy, -ixz, pi[1]],
            [-ixy, half_trace - iyy, -iyz, pi[2]],
            [-ixz, -iyz, half_trace - izz, pi[3]],
            [pi[1], pi[2], pi[3], pi[0]],
        ]
    )


def identify(
    model: RobotModel,
    data: WindowData,
    robust: bool = False,
    regularization: float = 3.0,
    min_duration_s: float = MIN_DURATION_S,
    source: str | None = None,
) -> IdentificationResult:
    """Solve the momentum-form equations for payload, rotor inertia and link corrections.

    Parameters
    ----------
    model : RobotModel
        Nominal model (its own payload, if any, is already in its last link).
    data : WindowData
        Equations from :func:`window_equations`, usually of several logs.
    robust : bool
        Huber loss instead of squares (outlier windows from unlabelled
        contacts or friction spikes count less).
    regularization : float
        Multiplies the pull toward the nominal model.
    min_duration_s : float
        Least collision-free moving time, seconds.
    source : str, optional
        What the equations come from (the logs' names), for the messages about
        the data; default "the logs".

    Raises
    ------
    IdentificationError
        Too little data or motion, a nominal model that is not physically
        consistent, or a solver failure; the message says which.
    """
    import cvxpy as cp

    from arcollide.robot.parameters import pseudo_inertia

    where = model.where
    source = source or "the logs"
    n = model.n
    theta_nom = nominal_parameters(model)
    for k, joint in enumerate(model.joints):
        pi = theta_nom[PARAMS_PER_BODY * k : PARAMS_PER_BODY * (k + 1)]
        if np.linalg.eigvalsh(pseudo_inertia(pi)).min() < -1e-9:
            raise IdentificationError(
                f"{where}: link {joint.link_name or joint.name} of the nominal model is not physically "
                "consistent (pseudo-inertia not positive semidefinite: the inertia violates the "
                "triangle inequality or the mass is negative); fix it before fitting"
            )
    if data.duration_s < min_duration_s:
        raise IdentificationError(
            f"{source}: only {data.duration_s:.1f} s of collision-free moving time in the logs; "
            f"fit-model needs at least {min_duration_s:.0f} s of motion with every joint moving"
        )
    if data.a.shape[0] < n_parameters(model):
        raise IdentificationError(
            f"{source}: only {data.a.shape[0]} window equations for {n_parameters(model)} parameters "
            "(joints stand still in most windows); record longer logs in which every joint moves"
        )
    prior = _prior_scale(model)
    ref = theta_nom.copy()
    payload_cols = slice(PARAMS_PER_BODY * n, PARAMS_PER_BODY * (n + 1))
    ref[payload_cols] = 0.0
    # Unknowns are x = (theta - ref) / prior. Rows are weighted per joint by the
    # noise floor of that joint (misfit of a barely regularized fit), so a
    # precise wrist joint counts as much as its precision warrants.
    a_u = data.a * prior[None, :]
    b_u = data.b - data.a @ ref
    ridge = 1e-3 * np.eye(a_u.shape[1])
    x_ls, *_ = np.linalg.lstsq(np.vstack([a_u, ridge]), np.concatenate([b_u, np.zeros(a_u.shape[1])]), rcond=None)
    floor = a_u @ x_ls - b_u
    weights = np.ones(n)
    for i in range(n):
        sel = data.joint == i
        if sel.any():
            weights[i] = 1.0 / max(float(np.sqrt(np.mean(floor[sel] ** 2))), 1e-9)
    w = weights[data.joint]
    a_s = a_u * w[:, None]
    b_s = b_u * w
    sigma = max(float(np.sqrt(np.mean((floor * w) ** 2))), 1e-9)
    lam = regularization * sigma**2

    x = cp.Variable(a_s.shape[1])
    theta = ref + cp.multiply(prior, x)
    if robust:
        loss = cp.sum(cp.huber((a_s @ x - b_s) / sigma, 2.0)) * sigma**2
    else:
        # Same objective through a QR factor: P unknowns instead of R rows.
        q_fac, r_fac = np.linalg.qr(a_s)
        loss = cp.sum_squares(r_fac @ x - q_fac.T @ b_s)
    objective = loss + lam * cp.sum_squares(x)
    constraints = []
    for k in range(n + 1):
        pi = theta[PARAMS_PER_BODY * k : PARAMS_PER_BODY * (k + 1)]
        m = _pseudo_inertia_expr(pi)
        constraints.append((m + m.T) / 2 >> 0)
    rotor = theta[PARAMS_PER_BODY * (n + 1) :]
    constraints.append(rotor >= 0)
    problem = cp.Problem(cp.Minimize(objective), constraints)
    try:
        with warnings.catch_warnings():
            # cvxpy's own "Solution may be inaccurate" names its source line; the status says it, below
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as err:
        raise IdentificationError(f"{source}: the identification solver failed: {err}") from None
    if problem.status not in ("optimal", "optimal_inaccurate") or x.value is None:
        raise IdentificationError(
            f"{source}: identification problem is {problem.status}: no physically consistent "
            "parameters (pseudo-inertia PSD per body, rotor inertia >= 0) fit the data"
        )
    if problem.status == "optimal_inaccurate":
        warnings.warn(f"{source}: the identification solver stopped short of its tolerances (status "
                      "optimal_inaccurate); compare the held-apart residuals fit-model prints with the "
                      "nominal model's",
                      ArcollideWarning, stacklevel=2)
    theta_hat = ref + prior * x.value

    # standard errors are the base parameters' (base_covariance, below), not a per-parameter posterior
    prior_std = prior * np.sqrt(sigma**2 / lam)
    svals = np.linalg.svd(a_s, compute_uv=False)
    condition = float(svals[0] / max(svals[-1], 1e-300))
    struct = structure(model, prior, unloaded=bool(data.unloaded_rows().any()))
    cov_base, residual_std = base_covariance(a_s, floor * w, struct, *data.window_ids())
    standard_error = _standard_errors(struct, cov_base)

    links = []
    for k, joint in enumerate(model.joints):
        pi = theta_hat[PARAMS_PER_BODY * k : PARAMS_PER_BODY * (k + 1)]
        links.append(inertial_from_parameters(pi) if pi[0] > 1e-9 else joint.link)
    pi_payload = theta_hat[payload_cols]
    if pi_payload[0] > 1e-6:
        payload = inertial_from_parameters(pi_payload)
    else:
        payload = Inertial(0.0, np.zeros(3), np.zeros((3, 3)))
    reflected = theta_hat[PARAMS_PER_BODY * (n + 1) :]
    rotor_inertia = reflected / model.gear_ratio**2
    fitted = model.with_links(links).with_rotor_inertia(rotor_inertia)
    if payload.mass > 0:
        fitted = fitted.with_payload(payload)
    return IdentificationResult(
        model=fitted, links=links, theta=theta_hat, theta_nominal=theta_nom, prior_std=prior_std,
        labels=parameter_labels(model), payload=payload, rotor_inertia=rotor_inertia,
        condition=condition, rows=int(data.a.shape[0]), duration_s=data.duration_s,
        joint_weights=weights, standard_error=standard_error, structure=struct,
        key_parameters=_key_parameters(model, theta_hat, theta_nom, prior_std, struct, cov_base, standard_error),
        residual_std=residual_std,
    )


NEIGHBOUR_LAGS = 4
"""Neighbouring windows whose errors the standard errors allow to be shared: on the bundled logs the
residuals of windows 0.25 s apart correlate 0.4-0.7, three apart 0.1-0.2, four (1 s) apart near zero."""


def base_covariance(a_scaled: np.ndarray, residual: np.ndarray, struct: Structure,
                     segment: np.ndarray, window: np.ndarray) -> tuple[np.ndarray, float]:
    """Covariance of the least-squares estimate of the base coordinates ``row_basis^T x``.

    The sandwich ``G^-1 Omega G^-1`` with ``G = A_b^T A_b`` and Omega the sum
    of the products of the window scores ``sum_rows r_i a_i`` with their own
    and with those of the windows up to :data:`NEIGHBOUR_LAGS` apart in the
    same stretch (Hansen and Hodrick's truncated kernel; Newey and West's
    Bartlett weights would count the correlation of a short-memory error
    only in part, a standard error 10-20 % too small; Omega's negative
    eigenvalues, which the truncation can leave, are clipped): errors may
    differ between rows and be shared by neighbouring windows, not beyond.

    Parameters
    ----------
    a_scaled : ndarray, shape (R, P)
        Weighted equations in scaled unknowns ``x``.
    residual : ndarray, shape (R,)
        Weighted residual of the least-squares fit.
    struct : Structure
        Its :attr:`Structure.row_basis` spans the directions any motion determines.
    segment, window : ndarray, shape (R,), int
        Stretch and window position of each row (:meth:`WindowData.window_ids`).

    Returns
    -------
    cov : ndarray, shape (rank, rank)
    residual_std : float
        Weighted residual standard deviation (residual sum of squares over rows minus base parameters).
    """
    a_base = a_scaled @ struct.row_basis
    rows, rank = a_base.shape
    dof = max(rows - rank, 1)
    residual_std = float(np.sqrt(np.sum(residual**2) / dof))
    span = int(window.max()) + NEIGHBOUR_LAGS + 2 if rows else 1
    code = segment.astype(np.int64) * span + window
    keys, which = np.unique(code, return_inverse=True)
    score = np.zeros((keys.size, rank))
    np.add.at(score, which, a_base * residual[:, None])
    omega = score.T @ score
    for lag in range(1, NEIGHBOUR_LAGS + 1):
        at = np.searchsorted(keys, keys + lag)
        at = np.minimum(at, keys.size - 1)
        pair = keys[at] == keys + lag
        cross = score[pair].T @ score[at[pair]]
        omega += cross + cross.T
    w_evals, w_evecs = np.linalg.eigh(omega)
    omega = (w_evecs * np.maximum(w_evals, 0.0)) @ w_evecs.T
    evals, evecs = np.linalg.eigh(a_base.T @ a_base)
    # A base direction these logs do not excite gets a vast variance, not a division by zero.
    evals = np.maximum(evals, max(float(evals[-1]), 1e-300) * 1e-15)
    g_inv = (evecs / evals) @ evecs.T
    return g_inv @ omega @ g_inv * (rows / dof), residual_std


def combination_standard_error(combination: np.ndarray, struct: Structure, cov_base: np.ndarray) -> float:
    """Standard error of ``combination @ theta`` (physical units); inf where no motion determines it."""
    if not struct.determined(combination):
        return float("inf")
    u = struct.row_basis.T @ (np.asarray(combination, dtype=float) * struct.scale)
    return float(np.sqrt(max(float(u @ cov_base @ u), 0.0)))


def _standard_errors(struct: Structure, cov_base: np.ndarray) -> np.ndarray:
    n_par = struct.scale.size
    return np.array([combination_standard_error(np.eye(n_par)[k], struct, cov_base) for k in range(n_par)])


def key_parameter_indices(model: RobotModel) -> list[int]:
    """theta indices of the parameters fit-model reports: rotors, payload mass, link masses."""
    n = model.n
    return ([PARAMS_PER_BODY * (n + 1) + i for i in range(n)] + [PARAMS_PER_BODY * n]
            + [PARAMS_PER_BODY * k for k in range(n)])


def _key_parameters(model, theta_hat, theta_nom, prior_std, struct, cov_base, standard_error) -> list[KeyParameter]:
    labels = parameter_labels(model)
    keys = key_parameter_indices(model)
    n = model.n
    out = []
    for k in keys:
        if k >= PARAMS_PER_BODY * (n + 1):
            joint = model.joints[k - PARAMS_PER_BODY * (n + 1)]
            name, unit = f"reflected rotor inertia of {joint.name}", "kg m^2"
        elif k == PARAMS_PER_BODY * n:
            name, unit = "payload mass", "kg"
        else:
            joint = model.joints[k // PARAMS_PER_BODY]
            name, unit = f"mass of {joint.link_name or joint.name}", "kg"
        kp = KeyParameter(name=name, label=labels[k], index=k, unit=unit, value=float(theta_hat[k]),
                          nominal=float(theta_nom[k]), standard_error=float(standard_error[k]), status="")
        group = struct.group(k, preferred=keys)
        if group is None:
            kp.status = "no effect"
        elif group.alone:
            kp.status = "identified" if standard_error[k] < 0.5 * prior_std[k] else "not excited"
        else:
            vec = group.vector(theta_hat.size)
            kp.group = group
            kp.group_text = group.describe(labels)
            kp.group_text_labels = tuple(labels[m] for m in group.members)
            kp.group_value = float(vec @ theta_hat)
            kp.group_nominal = float(vec @ theta_nom)
            kp.group_standard_error = combination_standard_error(vec, struct, cov_base)
            group_prior = float(np.sqrt(np.sum((vec * prior_std) ** 2)))
            kp.status = "grouped" if kp.group_standard_error < 0.5 * group_prior else "not excited"
        out.append(kp)
    return out
