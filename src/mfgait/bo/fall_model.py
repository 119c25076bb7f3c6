"""A multi-fidelity GP classifier of the fall probability P(fall | theta, source).

Structure (the same as the cost model, thesis (4.20)): a latent ``g(theta, delta) = g_sim(theta) +
delta * g_err(theta)`` with independent GP priors, so the prior covariance is
``k_sim(theta, theta') + delta delta' k_err(theta, theta')`` and the prior mean ``mean_sim + delta mean_err``.
An evaluation at (theta, delta) of ``N`` trials of which ``k`` fell has the binomial likelihood
``Phi(g)^k (1 - Phi(g))^(N - k)`` (probit link; ``link="logit"`` uses the logistic sigma instead); a
simulation batch of N runs is one observation with its N, a real trial is N = 1.

Posterior: the Laplace approximation (Rasmussen & Williams 2006, Alg. 3.1 for the mode by Newton's
method with ``B = I + W^1/2 K W^1/2``, Alg. 3.2 for predictions), generalised from Bernoulli labels to
binomial counts: with ``r(z) = phi(z) / Phi(z)``, ``d log p / dg = k r(g) - (N - k) r(-g)`` and
``W = -d2 log p / dg2 = k r(g) (g + r(g)) + (N - k) r(-g) (r(-g) - g) >= 0`` (log-concave, so the mode is
unique and Newton with step halving converges). A prior mean m enters as ``f - m`` in the Newton step.
Predictive latent at x*: ``mu* = m* + k*^T grad log p(y | f_hat)``, ``var* = k** - v^T v`` with
``v = L^-1 W^1/2 k*``; the fall probability is ``Phi(mu* / sqrt(1 + var*))`` for the probit link (exact
under the Gaussian approximation) and ``E[sigma(g)]`` by 32-node Gauss-Hermite quadrature for the logit.

Hyperparameters (:class:`FallSpec`), not fitted (binary outcomes carry little information about them):

- ``mean_sim = -1.5`` with ``std_sim = 1`` and ``std_err = 0.5``: an unexplored point has the prior fall
  probability ``Phi(-1.5 / sqrt(1 + 1 + 0.25)) = 0.16``, "moderately risky": the box is chosen around gains
  that walk, so most of it should walk, but one point in six falling is far above any sensible
  ``p_fall_real``; an unexplored point is therefore never safe for the robot and safety has to be earned
  by fall-free trials nearby. ``mean_err = 0``: no systematic claim that the robot falls more or less often
  than the simulation; ``std_err = std_sim / 2``: the robot's fall boundary is the simulator's up to a
  latent shift of about one (two stds). These values were chosen after seeing a synthetic MF-ES loop
  (``tests/test_bo_safety.py``, sim falls in a corner): the first choice, (mean 0, std 2, err 1), never
  allowed a real query in 45 iterations, because with a probit link a fall-free trial at an already
  unlikely fall carries little information (W ~ phi(g) g), so the latent variance stays near its prior and
  the predictive P_real = Phi(mu / sqrt(1 + var)) cannot drop below 0.05; smaller latent stds and a prior
  on the walking side let the safe set form after about 35 simulated batches there.
- SE kernel with the cost model's lengthscales (fitted ones when the cost model is fitted): the fall
  boundary is a feature of the same dynamics at the same scale; the SE kernel (not the cost model's
  heavy-tailed RQ) keeps the evidence of safety local, so safety observed near the default gains is not
  extrapolated across the box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.special import expit, log_ndtr, ndtr

from mfgait.bo.choices import FALL_LINKS as LINKS
from mfgait.bo.fall_spec import FallSpec
from mfgait.bo.kernels import MultiFidelityKernel, make_kernel

__all__ = ["LINKS", "FallData", "FallGP", "FallSpec"]

_LOG_SQRT_2PI = 0.5 * np.log(2.0 * np.pi)


@dataclass
class FallData:
    """Fall outcomes: at ``X[i]`` from source ``delta[i]`` (1 real, 0 sim), ``k[i]`` of ``n[i]`` trials fell.

    ``probe``: the outcomes of the simulation's robustness probes (runs under a disturbance, all ``delta``
    0), or None; they train a classifier of their own (:class:`mfgait.bo.safety.Safety`), never this one."""

    X: np.ndarray
    delta: np.ndarray
    k: np.ndarray
    n: np.ndarray
    probe: FallData | None = None

    def __post_init__(self) -> None:
        self.X = np.atleast_2d(np.asarray(self.X, dtype=float))
        m = self.X.shape[0]
        self.delta = np.asarray(self.delta, dtype=int).reshape(-1)
        self.k = np.asarray(self.k, dtype=float).reshape(-1)
        self.n = np.asarray(self.n, dtype=float).reshape(-1)
        if not (self.delta.size == self.k.size == self.n.size == m):
            raise ValueError(f"fall data lengths differ: X {m}, delta {self.delta.size}, k {self.k.size}, "
                             f"n {self.n.size}")
        if not np.all((self.delta == 0) | (self.delta == 1)):
            raise ValueError("fall data: delta must be 0 (sim) or 1 (real)")
        if not (np.all(np.isfinite(self.X)) and np.all(self.n >= 1) and np.all(self.k >= 0)
                and np.all(self.k <= self.n) and np.all(self.k == np.round(self.k))
                and np.all(self.n == np.round(self.n))):
            raise ValueError("fall data: need finite X and integer counts 0 <= k <= n with n >= 1")
        if self.probe is not None:
            if not isinstance(self.probe, FallData) or self.probe.probe is not None:
                raise ValueError("fall data: probe must be a FallData without a probe of its own")
            if len(self.probe) and (self.probe.X.shape[1] != self.X.shape[1] or np.any(self.probe.delta != 0)):
                raise ValueError("fall data: probe outcomes need the same parameters and delta 0 (simulation)")

    @classmethod
    def empty(cls, d: int) -> FallData:
        return cls(np.zeros((0, d)), np.zeros(0), np.zeros(0), np.zeros(0))

    def __len__(self) -> int:
        return int(self.X.shape[0])


def _log_ratio(z: np.ndarray) -> np.ndarray:
    """``phi(z) / Phi(z)``, stable for all z."""
    return np.exp(-0.5 * z * z - _LOG_SQRT_2PI - log_ndtr(z))


def _b_matrix(K: np.ndarray, sW: np.ndarray) -> np.ndarray:
    """``B = I + W^1/2 K W^1/2`` (R&W Alg. 3.1), built in place: the same values as the expression, without
    its three temporaries."""
    B = sW[:, None] * K
    B *= sW[None, :]
    B[np.diag_indices_from(B)] += 1.0
    return B


class FallGP:
    """Laplace-approximate GP classifier of falls over (theta, delta) with binomial counts.

    ``fit(data)`` finds the posterior mode; ``predict_latent`` and ``p_fall`` give the predictive latent
    and the fall probability. ``f0`` warm-starts Newton (e.g. the previous mode extended by the prior
    mean for new points).
    """

    def __init__(self, spec: FallSpec, lengthscales: np.ndarray, tol: float = 1e-10, max_iter: int = 100) -> None:
        if spec.link not in LINKS:
            raise ValueError(f"unknown fall-model link {spec.link!r}; choose one of {', '.join(LINKS)}")
        ls = np.asarray(spec.lengthscales if spec.lengthscales is not None else lengthscales, dtype=float)
        ls_err = ls if spec.lengthscales_err is None else np.asarray(spec.lengthscales_err, dtype=float)
        if ls_err.shape != ls.shape:
            raise ValueError(f"fall model: {ls_err.size} error-latent lengthscales for {ls.size} parameters")
        self.spec = spec
        self.kernel = MultiFidelityKernel(make_kernel(spec.kernel, ls, spec.std_sim, spec.alpha),
                                          make_kernel(spec.kernel, ls_err, spec.std_err, spec.alpha))
        self.dim = int(ls.size)
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.fall_fit = None  # set by fit_fall_model with FallSpec(fit=True): the lengthscale fit (bo.fall_fit)
        self.error_fit = None  # set by fit_fall_model with FallSpec(fit_err=True): bo.fall_error_fit
        self.fit(FallData.empty(self.dim))

    def prior_mean(self, delta: np.ndarray) -> np.ndarray:
        return self.spec.mean_sim + np.asarray(delta, dtype=float) * self.spec.mean_err

    # ------------------------------------------------------------------ likelihood
    def _loglik(self, f: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """Binomial log likelihood (without the binomial coefficient), its gradient and W = -Hessian."""
        k, nk = self.k, self.n - self.k
        if self.spec.link == "probit":
            ll = float(np.sum(k * log_ndtr(f) + nk * log_ndtr(-f)))
            rp, rm = _log_ratio(f), _log_ratio(-f)
            grad = k * rp - nk * rm
            W = k * rp * (f + rp) + nk * rm * (rm - f)
        else:
            ll = float(np.sum(-k * np.logaddexp(0.0, -f) - nk * np.logaddexp(0.0, f)))
            s = expit(f)
            grad = k - self.n * s
            W = self.n * s * (1.0 - s)
        return ll, grad, np.maximum(W, 0.0)

    # ------------------------------------------------------------------ fit
    def fit(self, data: FallData, f0: np.ndarray | None = None, a0: np.ndarray | None = None) -> FallGP:
        """Posterior mode by Newton's method (R&W Alg. 3.1, binomial counts, prior mean, step halving).

        Newton starts at the prior mean, or at ``f0`` (solved for ``K^-1 (f0 - m)``), or at ``m + K a0``
        (:meth:`fit_covariance`)."""
        if self._set_data(data):
            return self
        K = self.kernel(self.X, self.delta, self.X, self.delta)
        if a0 is not None:
            return self.fit_covariance(data, K, a0)
        m = self.X.shape[0]
        mu = self.prior_mean(self.delta)
        f = mu.copy() if f0 is None else np.asarray(f0, dtype=float).reshape(-1).copy()
        # psi(f) = log p(y|f) - 1/2 (f - m)^T K^-1 (f - m), tracked through a = K^-1 (f - m)
        a = np.zeros(m)
        if f0 is not None:
            try:
                a = np.linalg.lstsq(K + 1e-10 * np.eye(m), f - mu, rcond=None)[0]
                f = mu + K @ a
            except np.linalg.LinAlgError:
                f, a = mu.copy(), np.zeros(m)
        return self._newton(K, mu, f, a)

    def fit_covariance(self, data: FallData, K: np.ndarray, a0: np.ndarray | None = None) -> FallGP:
        """:meth:`fit` with the prior covariance ``K`` of the data given (the caller's, e.g. a hyperparameter
        fit that builds it from cached parts) and Newton started at ``f = m + K a0`` (``a0``: ``K^-1 (f - m)``
        of a start, e.g. the previous mode's ``grad``; default 0, the prior mean). Newton's mode is unique, so
        the start changes the result only within the convergence tolerance."""
        if self._set_data(data):
            return self
        mu = self.prior_mean(self.delta)
        a = np.zeros(self.X.shape[0]) if a0 is None else np.asarray(a0, dtype=float).reshape(-1).copy()
        return self._newton(K, mu, mu + K @ a if a0 is not None else mu.copy(), a)

    def _set_data(self, data: FallData) -> bool:
        """Store ``data``; True (and the empty fit) when there is none."""
        self.X, self.delta = data.X.reshape(-1, self.dim), data.delta.astype(float)
        self.k, self.n = data.k, data.n
        self.iterations = 0
        self.converged = True
        if self.X.shape[0]:
            return False
        self.f = np.zeros(0)
        self.grad = np.zeros(0)
        self.sW = np.zeros(0)
        self.L = np.zeros((0, 0))
        self.log_marginal = 0.0
        return True

    def _newton(self, K: np.ndarray, mu: np.ndarray, f: np.ndarray, a: np.ndarray) -> FallGP:
        """R&W Alg. 3.1 from ``f = mu + K a`` (step halving on the concave objective), then the Laplace log
        marginal (R&W 3.32)."""
        ll, grad, W = self._loglik(f)
        psi = ll - 0.5 * a @ (f - mu)
        self.converged = False
        for it in range(self.max_iter):
            self.iterations = it + 1
            sW = np.sqrt(W)
            L = np.linalg.cholesky(_b_matrix(K, sW))
            b = W * (f - mu) + grad
            a_new = b - sW * cho_solve((L, True), sW * (K @ b))
            da = a_new - a
            step = 1.0
            while True:  # step halving on the (concave) objective
                a_try = a + step * da
                f_try = mu + K @ a_try
                ll_t, grad_t, W_t = self._loglik(f_try)
                psi_t = ll_t - 0.5 * a_try @ (f_try - mu)
                if psi_t >= psi - 1e-12 * abs(psi) or step < 1e-6:
                    break
                step *= 0.5
            gain = psi_t - psi
            a, f, ll, grad, W, psi = a_try, f_try, ll_t, grad_t, W_t, psi_t
            if abs(gain) < self.tol * max(1.0, abs(psi)):
                self.converged = True
                break
        sW = np.sqrt(W)
        self.L = np.linalg.cholesky(_b_matrix(K, sW))
        self.f, self.grad, self.sW = f, grad, sW
        # Laplace log marginal likelihood (R&W 3.32), binomial coefficients omitted
        self.log_marginal = float(psi - np.log(np.diag(self.L)).sum())
        return self

    # ------------------------------------------------------------------ predict
    def predict_latent(self, Xs: np.ndarray, delta_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Predictive mean and variance of the latent g at (Xs, delta_s) (R&W Alg. 3.2, lines 4-6)."""
        Xs = np.asarray(Xs, dtype=float).reshape(-1, self.dim)
        ds = np.broadcast_to(np.asarray(delta_s, dtype=float), (Xs.shape[0],)).astype(float)
        mean = self.prior_mean(ds)
        var = self.kernel.diag(Xs, ds)
        if self.X.shape[0]:
            Ks = self.kernel(self.X, self.delta, Xs, ds)
            mean = mean + Ks.T @ self.grad
            Ks *= self.sW[:, None]  # W^1/2 k*, in place (Ks is this call's own array)
            v = solve_triangular(self.L, Ks, lower=True, check_finite=False)
            var = var - np.einsum("ij,ij->j", v, v)
        return mean, np.maximum(var, 0.0)

    def p_fall(self, Xs: np.ndarray, delta_s: np.ndarray | float = 1.0) -> np.ndarray:
        """Predictive fall probability: ``Phi(mu / sqrt(1 + var))`` (probit) or ``E[sigma(g)]`` (logit)."""
        mean, var = self.predict_latent(Xs, delta_s)
        if self.spec.link == "probit":
            return ndtr(mean / np.sqrt(1.0 + var))
        x, w = np.polynomial.hermite_e.hermegauss(32)
        g = mean[:, None] + np.sqrt(var)[:, None] * x[None, :]
        return expit(g) @ (w / w.sum())
