"""Where the simulation is wrong about falls: the type-II MAP fit of the fall classifier's sim-to-real error
latent (opt-in: ``FallSpec(fit_err=True)``).

The classifier (:class:`mfgait.bo.fall_model.FallGP`) has the latent ``g(theta, delta) = g_sim(theta) +
delta g_err(theta)``. With fixed hyperparameters the error latent's amplitude ``std_err = 0.5`` lets the
robot's fall boundary differ from the simulation's by a latent shift of about one: a robot that falls where
the simulation reliably walks (g_sim about -2.5, P_sim(fall) < 0.01; docs/RESULTS.md (K): the pushed proxy
fell in 18 of 20 trials at such gains) is a 6-7 sigma event for that prior, so a real fall there barely
moves the predicted real fall risk around it. Here the amplitude ``s = std_err`` and the error latent's ARD
lengthscales ``l`` are chosen from the real outcomes by maximizing the Laplace approximation of the log
marginal likelihood (Rasmussen & Williams 2006, eq. 3.32, as ``FallGP.fit`` computes it) plus a log-normal
prior, in log space:

    maximize  log q(y | s, l) - (log s - log s_0)^2 / (2 S^2) - sum_j (log l_j - log c_j)^2 / (2 S^2)

over ``log s in [log s_0 - 2, log s_0 + 2]`` and ``log l`` in :func:`mfgait.bo.fall_fit.prior_bounds` of
``c``. The centre ``s_0`` is the fixed model's ``std_err`` (0.5: with no real data the fit changes nothing),
``c`` the sim latent's lengthscales (the cost model's, or the fitted ones), ``S = 1`` log unit. Why this
prior is wide enough: its upper bound ``s_0 e^2 = 3.7`` makes "the robot falls (P_real >= 0.9, g >= 1.3)
where the simulation walks (g_sim = -2.5)" a one-sigma shift of the error latent, and its 1.6-sigma point
``s = 2.5`` still a 1.5-sigma one; the log-normal keeps ``s`` away from 0, which would claim the simulation
predicts every real fall.

Only the real outcomes inform ``s`` and ``l`` (the error latent enters the covariance only between real
points), so without real data the fit returns the centre without evaluating anything.

Gradient: :func:`mfgait.bo.fall_fit.laplace_gradient` (R&W Alg. 5.1) with ``dK / d log s = 2 D o K_err``
and ``dK / d log l_j = D o (F_err o (x_j - x'_j)^2 / l_j^2)``, ``D = delta delta'`` and ``F_err`` the error
kernel's :meth:`lengthscale_factor`; checked against central finite differences in
tests/test_bo_fall_error_fit.py, and the fitted amplitude against the exact (quadrature) marginal
likelihood of draws with a known amplitude. L-BFGS-B (scipy) from the centre; the Newton mode of the first
evaluation starts at the prior mean and every later one at the previous evaluation's mode, so the fit is a
function of the data (the study's views reproduce it).

How an evaluation is computed (:class:`_Objective`; the same values as :func:`log_marginal_and_grad_error`
on a :class:`FallGP`, checked in tests/test_bo_fall_error_fit.py): the error latent enters the covariance
only between real points, so the sim latent's covariance of the data is built once per fit, and each
evaluation adds the error kernel on the real-real block only (from the real points' coordinate differences,
also computed once). The gradient needs, of ``R = W^1/2 B^-1 W^1/2``, only its real-real block (a triangular
solve with the real columns, not the full inverse), and its implicit part ``s2^T (C_j a - K R C_j a)`` is
``(s2 - R K s2)_r . (C_j a)_r`` with one solve for all hyperparameters.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.optimize import minimize

from mfgait.bo.fall_fit import laplace_gradient, prior_bounds, third_derivative
from mfgait.bo.fall_model import FallData, FallGP, FallSpec

PRIOR_STD = 1.0  # log units, for the amplitude and the lengthscales
SPAN = 2.0  # amplitude bounds s_0 e^-SPAN .. s_0 e^SPAN (log units)


@dataclass
class ErrorFit:
    """Result of :func:`fit_error_latent`: the fitted amplitude and lengthscales of the error latent, the
    prior's centre, the objective (log marginal + log prior) at the optimum and at the centre, the number of
    real outcomes, the optimizer's report, the number of fall outcomes the fit saw (``n_fitted``), and the
    Newton mode of its last evaluation (``mode``: ``K^-1 (f - m)`` on those outcomes; a start for the
    classifier at the fitted values, not part of :meth:`info`)."""

    std_err: float
    lengthscales_err: np.ndarray
    centre_std_err: float
    centre_lengthscales: np.ndarray
    objective: float
    objective_centre: float
    n_real: int
    evaluations: int
    success: bool
    n_fitted: int | None = None
    mode: np.ndarray | None = None

    def info(self) -> dict:
        return {"std_err": self.std_err, "lengthscales_err": self.lengthscales_err.tolist(),
                "centre_std_err": self.centre_std_err, "objective": self.objective,
                "objective_centre": self.objective_centre, "n_real": self.n_real,
                "evaluations": self.evaluations, "success": self.success, "n_fitted": self.n_fitted}


def log_marginal_and_grad_error(gp: FallGP) -> tuple[float, np.ndarray]:
    """The fitted ``gp``'s Laplace log marginal and its gradient in ``(log std_err, log l_err_1, ...)``."""
    d = gp.dim
    if gp.X.shape[0] == 0:
        return 0.0, np.zeros(d + 1)
    X, dl = gp.X, gp.delta
    K = gp.kernel(X, dl, X, dl)
    ke = gp.kernel.kernel_err
    Xs = X / ke.lengthscales
    diff2 = (Xs[:, None, :] - Xs[None, :, :]) ** 2
    Ke = ke(X, X)
    D = np.outer(dl, dl)
    F = D * ke.lengthscale_factor(Ke, diff2.sum(-1))
    dK = [2.0 * D * Ke] + [F * diff2[:, :, j] for j in range(d)]
    return gp.log_marginal, laplace_gradient(gp, K, dK)


class _Objective:
    """The Laplace log marginal of a :class:`FallGP` with ``spec`` on ``data`` and its gradient in
    ``t = (log std_err, log l_err_1, ...)``, with the parts that do not depend on ``t`` computed once (module
    docstring). Each call starts Newton at the previous call's mode."""

    def __init__(self, data: FallData, spec: FallSpec, lengthscales: np.ndarray) -> None:
        self.data = data
        self.gp = FallGP(spec, lengthscales)
        X = data.X.reshape(-1, self.gp.dim)
        self.r = np.flatnonzero(data.delta == 1)
        ks = self.gp.kernel.kernel_sim
        self.K_sim = ks(X, X)
        Xr = X[self.r]
        self.diff2 = (Xr[:, None, :] - Xr[None, :, :]) ** 2  # (n_r, n_r, d), unscaled
        self.a: np.ndarray | None = None

    def __call__(self, t: np.ndarray) -> tuple[float, np.ndarray]:
        gp, r = self.gp, self.r
        ke = gp.kernel.kernel_err
        ke.std, ke.lengthscales = float(np.exp(t[0])), np.exp(t[1:])
        r2 = self.diff2 @ (1.0 / ke.lengthscales**2)
        K_err = ke.variance * ke.profile(r2)
        K = self.K_sim.copy()
        K[np.ix_(r, r)] += K_err
        gp.fit_covariance(self.data, K, self.a)
        self.a = gp.grad  # at the mode, K^-1 (f - m) = grad log p
        F = ke.lengthscale_factor(K_err, r2)
        dK = [2.0 * K_err] + [F * (self.diff2[:, :, j] / ke.lengthscales[j] ** 2) for j in range(gp.dim)]
        return gp.log_marginal, self._gradient(K, dK)

    def _gradient(self, K: np.ndarray, dK_rr: list[np.ndarray]) -> np.ndarray:
        """:func:`mfgait.bo.fall_fit.laplace_gradient` for matrices ``dK`` that vanish outside the real-real
        block (``dK_rr``: that block)."""
        gp, r = self.gp, self.r
        sW, L, a = gp.sW, gp.L, gp.grad
        C = solve_triangular(L, sW[:, None] * K, lower=True, check_finite=False)
        s2 = 0.5 * (np.diag(K) - np.einsum("ij,ij->j", C, C)) * third_derivative(gp)
        E = np.zeros((K.shape[0], r.size))
        E[r, np.arange(r.size)] = sW[r]
        Z = solve_triangular(L, E, lower=True, check_finite=False)  # L^-1 W^1/2 E_r
        R_rr = Z.T @ Z  # W_r^1/2 (B^-1)_rr W_r^1/2, since B^-1 = L^-T L^-1
        q = (s2 - sW * cho_solve((L, True), sW * (K @ s2), check_finite=False))[r]  # (s2 - R K s2)_r
        a_r = a[r]
        g = []
        for Cj in dK_rr:
            b = Cj @ a_r
            g.append(0.5 * a_r @ b - 0.5 * np.sum(R_rr * Cj) + q @ b)
        return np.array(g, dtype=float)


def _spec_at(spec: FallSpec, t: np.ndarray) -> FallSpec:
    """``spec`` with the error latent at ``t = (log std_err, log l_err_1, ...)``, no fits."""
    return replace(spec, std_err=float(np.exp(t[0])), lengthscales_err=np.exp(t[1:]).tolist(), fit=False,
                   fit_err=False)


def fit_error_latent(data: FallData, spec: FallSpec, lengthscales: np.ndarray, widths: np.ndarray | None = None,
                     fit_lengthscales: bool = True, prior_std: float | None = PRIOR_STD) -> ErrorFit:
    """MAP amplitude (and, with ``fit_lengthscales``, ARD lengthscales) of the error latent of a
    :class:`FallGP` with ``spec`` and sim-latent ``lengthscales`` on ``data`` (module docstring).

    ``widths``: the box widths (cap of the lengthscales' upper bound); ``prior_std`` None: a flat prior on the
    bounds (type-II maximum likelihood)."""
    ls = np.asarray(spec.lengthscales if spec.lengthscales is not None else lengthscales, dtype=float).reshape(-1)
    c_ls = ls if spec.lengthscales_err is None else np.asarray(spec.lengthscales_err, dtype=float).reshape(-1)
    s0 = float(spec.std_err)
    if not (np.isfinite(s0) and s0 > 0):
        raise ValueError(f"fall error fit: std_err must be > 0, got {spec.std_err!r}")
    n_real = int(np.sum(data.delta == 1))
    centre = np.concatenate([[np.log(s0)], np.log(c_ls)])
    lo_l, hi_l = prior_bounds(c_ls, widths)
    lo = np.concatenate([[np.log(s0) - SPAN], np.log(lo_l)])
    hi = np.concatenate([[np.log(s0) + SPAN], np.log(hi_l)])
    if not fit_lengthscales:
        centre, lo, hi = centre[:1], lo[:1], hi[:1]
    base = replace(spec, lengthscales=ls.tolist())
    if n_real == 0:
        return ErrorFit(s0, c_ls.copy(), s0, c_ls.copy(), 0.0, 0.0, 0, 0, True, len(data))
    state = {"n": 0}
    objective = _Objective(data, _spec_at(base, np.concatenate([[np.log(s0)], np.log(c_ls)])), ls)

    def negobj(t: np.ndarray) -> tuple[float, np.ndarray]:
        full = np.concatenate([t, np.log(c_ls)]) if not fit_lengthscales else t
        state["n"] += 1
        lml, g = objective(full)
        g = g[: t.size]
        if prior_std is not None:
            z = (t - centre) / prior_std
            lml -= 0.5 * float(z @ z)
            g = g - z / prior_std
        return -lml, -g

    f_centre = -negobj(centre)[0]
    res = minimize(negobj, centre, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True)),
                   options={"maxiter": 100, "ftol": 1e-10, "gtol": 1e-6})
    t, val = (res.x, -float(res.fun)) if -float(res.fun) >= f_centre else (centre, f_centre)
    l_err = np.exp(t[1:]) if fit_lengthscales else c_ls.copy()
    return ErrorFit(float(np.exp(t[0])), l_err, s0, c_ls.copy(), val, f_centre, n_real, state["n"], bool(res.success),
                    len(data), None if objective.a is None else objective.a.copy())
