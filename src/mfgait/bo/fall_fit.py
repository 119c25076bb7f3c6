"""Type-II MAP fit of the fall classifier's ARD lengthscales (opt-in: ``FallSpec(fit=True)``).

The classifier (:class:`mfgait.bo.fall_model.FallGP`) otherwise takes the cost model's lengthscales. Here
they are chosen by maximizing the Laplace approximation of the log marginal likelihood (Rasmussen &
Williams 2006, eq. 3.32, as computed by ``FallGP.fit``) plus a log-normal prior, in log space:

    maximize  log q(y | X, l) - sum_j (log l_j - log c_j)^2 / (2 s^2)  over  log l in [log lo, log hi]

with centre ``c`` the cost model's lengthscales, ``s = 1`` log unit, and box bounds ``lo = c / e^2``,
``hi = max(c, min(c e^2, 2 box widths))``: the prior says the fall boundary lives on the scale of the same
dynamics as the cost, the data may move it by a factor of a few, and no lengthscale grows beyond twice the
box (beyond that the data cannot tell lengthscales apart, and a longer one would only extrapolate safety).

Gradient: analytic, R&W Algorithm 5.1 (eq. 5.22-5.24): the explicit part ``1/2 a^T C_j a - 1/2 tr(R C_j)``
with ``R = W^1/2 B^-1 W^1/2`` and ``C_j = dK/d log l_j``, plus the implicit part through the mode,
``s2^T (C_j grad - K R C_j grad)`` with ``s2 = d log q / d f_hat = -1/2 diag((K^-1 + W)^-1) dW/df``. Since
``W = -d2 log p``, that is ``+1/2 diag(...) d^3 log p`` (``d(-1/2 log|B|)/df_i``); the sign is the one
that matches central finite differences and scikit-learn's gradient (tests/test_bo_fall_fit.py). The binomial
counts keep the likelihood factorized, so ``d^3 log p`` is diagonal (formulas in :func:`third_derivative`).

L-BFGS-B (scipy) with that gradient, from the centre, with each evaluation's Newton mode started at the
prior mean: warm-starting Newton from the previous evaluation's mode needs ``K^-1 (f - m)`` (a least-squares
solve, measured slower than the 5-8 Newton steps it saves at n = 300 in 4-D). Across proposals the fit always
starts from the centre (no stored state), so a proposal stays a function of (history, cost lengthscales), and
the study's views, which rebuild the models from the stored history and ``fitted_spec``, reproduce its
``p_fall``.

Fixed, not fitted: the prior means (``mean_sim = -1.5``: an unexplored point must never look safe), the
signal stds. Whatever the lengthscales, a real point far from all data keeps the prior fall probability
``Phi(mean_sim / sqrt(1 + std_sim^2 + std_err^2))`` (0.16 with the default spec), because the lengthscales
change only correlations, not the prior mean or variance.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.optimize import minimize

from mfgait.bo.fall_model import FallData, FallGP, FallSpec, _log_ratio

PRIOR_STD = 1.0  # log units: the cost model's scale, give or take a factor e
SPAN = 2.0  # bounds c / e^SPAN .. c e^SPAN (log units)
MAX_WIDTHS = 2.0  # upper bound: at most this many box widths


@dataclass
class FallFit:
    """Result of :func:`fit_lengthscales`: the fitted lengthscales, the centre and bounds of the prior, the
    objective (log marginal + log prior) at the optimum and at the centre, and the optimizer's report."""

    lengthscales: np.ndarray
    centre: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    objective: float
    objective_centre: float
    evaluations: int
    success: bool

    def info(self) -> dict:
        return {"lengthscales": self.lengthscales.tolist(), "centre": self.centre.tolist(),
                "objective": self.objective, "objective_centre": self.objective_centre,
                "evaluations": self.evaluations, "success": self.success}


def prior_bounds(centre: np.ndarray, widths: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """``[c / e^2, max(c, min(c e^2, 2 widths))]`` per dimension (``widths`` None: no cap)."""
    c = np.asarray(centre, dtype=float)
    hi = c * np.exp(SPAN)
    if widths is not None:
        hi = np.maximum(c, np.minimum(hi, MAX_WIDTHS * np.asarray(widths, dtype=float)))
    return c * np.exp(-SPAN), hi


def third_derivative(gp: FallGP) -> np.ndarray:
    """``d^3 log p(y | f) / df^3`` at the mode, per observation (binomial counts k of n).

    Probit: with ``r(z) = phi(z) / Phi(z)``, ``d^3 log Phi(z) / dz^3 = t(z) = r (z + r)(z + 2 r) - r``, and
    ``log p = k log Phi(f) + (n - k) log Phi(-f)`` gives ``k t(f) - (n - k) t(-f)``. Logit: ``log p = k f - n
    log(1 + e^f)`` gives ``-n s (1 - s)(1 - 2 s)`` with ``s = sigma(f)``."""
    f, k, n = gp.f, gp.k, gp.n
    if gp.spec.link == "probit":
        def t(z: np.ndarray) -> np.ndarray:
            r = _log_ratio(z)
            return r * (z + r) * (z + 2.0 * r) - r
        return k * t(f) - (n - k) * t(-f)
    s = 1.0 / (1.0 + np.exp(-f))
    return -n * s * (1.0 - s) * (1.0 - 2.0 * s)


def laplace_gradient(gp: FallGP, K: np.ndarray, dK: Iterable[np.ndarray]) -> np.ndarray:
    """The gradient of the fitted ``gp``'s Laplace log marginal (R&W 3.32) in hyperparameters t_j with
    ``dK / dt_j`` the matrices of ``dK`` (R&W Alg. 5.1, lines 5-11; ``K`` the prior covariance of the data;
    the prior mean is a constant, so ``f - m = K grad log p`` at the mode)."""
    sW, L, a = gp.sW, gp.L, gp.grad  # at the mode a = K^-1 (f - m) = grad log p
    # R = W^1/2 B^-1 W^1/2; C = L^-1 W^1/2 K; s2 = d log q / d f_hat = -1/2 diag(K - C^T C) dW/df, with
    # dW/df = -d3 log p
    R = sW[:, None] * cho_solve((L, True), np.diag(sW))
    C = solve_triangular(L, sW[:, None] * K, lower=True)
    s2 = 0.5 * (np.diag(K) - np.einsum("ij,ij->j", C, C)) * third_derivative(gp)
    g = []
    for Cj in dK:
        s1 = 0.5 * a @ Cj @ a - 0.5 * np.sum(R * Cj)
        b = Cj @ a
        s3 = b - K @ (R @ b)
        g.append(s1 + s2 @ s3)
    return np.array(g, dtype=float)


def log_marginal_and_grad(gp: FallGP) -> tuple[float, np.ndarray]:
    """The fitted ``gp``'s Laplace log marginal (R&W 3.32) and its gradient in its log lengthscales, shared by
    the sim and the error latent (:func:`laplace_gradient`)."""
    d = gp.dim
    m = gp.X.shape[0]
    if m == 0:
        return 0.0, np.zeros(d)
    if not np.array_equal(gp.kernel.kernel_sim.lengthscales, gp.kernel.kernel_err.lengthscales):
        raise ValueError("fall fit: the lengthscale fit needs one set of lengthscales for both latents")
    X, dl = gp.X, gp.delta
    K = gp.kernel(X, dl, X, dl)
    ls = gp.kernel.kernel_sim.lengthscales
    Xs = X / ls
    diff2 = (Xs[:, None, :] - Xs[None, :, :]) ** 2  # (m, m, d): D_j
    # dK / d log l_j = F o D_j, D_j = (x_j - x'_j)^2 / l_j^2 (both parts share the profile and lengthscales)
    F = gp.kernel.kernel_sim.lengthscale_factor(K, diff2.sum(-1))
    return gp.log_marginal, laplace_gradient(gp, K, (F * diff2[:, :, j] for j in range(d)))


def fit_lengthscales(data: FallData, spec: FallSpec, centre: np.ndarray, widths: np.ndarray | None = None,
                     prior_std: float | None = PRIOR_STD, lower: np.ndarray | None = None,
                     upper: np.ndarray | None = None) -> FallFit:
    """MAP lengthscales of a :class:`FallGP` with ``spec`` (its other hyperparameters fixed) on ``data``.

    ``centre``: the prior's centre and the start (the cost model's lengthscales); ``widths``: the box
    widths (cap of the upper bound, module docstring); ``prior_std`` None: a flat prior (type-II maximum
    likelihood) on the bounds; ``lower``/``upper`` replace the default bounds."""
    c = np.asarray(centre, dtype=float).reshape(-1)
    lo, hi = prior_bounds(c, widths)
    lo = lo if lower is None else np.broadcast_to(np.asarray(lower, dtype=float), c.shape)
    hi = hi if upper is None else np.broadcast_to(np.asarray(upper, dtype=float), c.shape)
    if np.any(lo <= 0) or np.any(hi < lo):
        raise ValueError(f"fall fit: bad lengthscale bounds {lo.tolist()} .. {hi.tolist()}")
    base = replace(spec, fit=False, lengthscales=None)
    state = {"n": 0}

    def negobj(t: np.ndarray) -> tuple[float, np.ndarray]:
        ls = np.exp(t)
        gp = FallGP(base, ls).fit(data)
        state["n"] += 1
        lml, g = log_marginal_and_grad(gp)
        if prior_std is not None:
            z = (t - np.log(c)) / prior_std
            lml -= 0.5 * float(z @ z)
            g = g - z / prior_std
        return -lml, -g

    t0 = np.clip(np.log(c), np.log(lo), np.log(hi))
    f_centre = -negobj(t0)[0]
    if len(data) == 0:
        return FallFit(np.clip(c, lo, hi), c, lo, hi, f_centre, f_centre, state["n"], True)
    res = minimize(negobj, t0, jac=True, method="L-BFGS-B", bounds=list(zip(np.log(lo), np.log(hi), strict=True)),
                   options={"maxiter": 100, "ftol": 1e-9, "gtol": 1e-6})
    t, val = (res.x, -float(res.fun)) if -float(res.fun) >= f_centre else (t0, f_centre)
    return FallFit(np.exp(t), c, lo, hi, val, f_centre, state["n"], bool(res.success))
