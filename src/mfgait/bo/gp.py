"""Exact Gaussian-process regression over two information sources (thesis Sec. 4.1, 4.4).

The latent real cost is ``f_real = f_sim + eps`` with independent GP priors on ``f_sim`` (kernel
``k_sim``, constant mean ``mean_sim``) and on the simulator error ``eps`` (kernel ``k_eps``, constant
mean ``mean_err``), so the joint prior is the MF kernel (4.20). Observations carry Gaussian noise with
one std per source. Posterior mean and covariance are (4.12)/(4.13) in kernel form.

Numerical robustness: the Gram matrix is factorized by :func:`robust_cholesky`, which adds the
smallest diagonal jitter (growing by factors of 10) that makes the factorization succeed; posterior
variances are clamped at zero. The noise variance on the Gram diagonal is floored at
``noise_floor_rel`` (1e-8) times the mean prior variance, which bounds the condition number when inputs
repeat with (near) zero noise; noise above the floor is used exactly. This handles duplicate inputs
and (near) zero noise with >= 1000 points.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_solve, solve_triangular

from mfgait.bo.kernels import MultiFidelityKernel, StationaryKernel


def robust_cholesky(K: np.ndarray, max_tries: int = 12) -> tuple[np.ndarray, float]:
    """Lower Cholesky factor of the symmetric matrix K, with adaptive jitter.

    Tries the plain factorization first; on failure adds ``jitter * I`` with ``jitter`` starting at
    1e-10 times the mean diagonal and growing tenfold. Returns ``(L, jitter_used)``.
    """
    K = 0.5 * (K + K.T)
    n = K.shape[0]
    if n == 0:
        return np.zeros((0, 0)), 0.0
    try:
        return np.linalg.cholesky(K), 0.0
    except np.linalg.LinAlgError:
        pass
    scale = float(np.mean(np.abs(np.diag(K))))
    jitter = 1e-10 * (scale if scale > 0 else 1.0)
    eye = np.eye(n)
    for _ in range(max_tries):
        try:
            return np.linalg.cholesky(K + jitter * eye), jitter
        except np.linalg.LinAlgError:
            jitter *= 10.0
    raise np.linalg.LinAlgError(f"matrix not positive definite even with jitter {jitter / 10:.3g}")


class MultiFidelityGP:
    """GP over (theta, delta) with kernel (4.20); ``delta = 1`` is the real source, ``0`` the simulation.

    Parameters
    ----------
    kernel_sim, kernel_err: stationary kernels (SE or RQ) of the sim part and of the error part.
    Class attribute ``noise_floor_rel``: minimum Gram-diagonal noise relative to the mean prior variance.
    mean_sim, mean_err: constant prior means; the real prior mean is ``rho mean_sim + mean_err``.
    noise_sim, noise_real: observation noise std of each source.
    rho: the simulation's weight in the real cost (:class:`mfgait.bo.kernels.MultiFidelityKernel`; 1: (4.20)).
    """

    noise_floor_rel = 1e-8

    def __init__(
        self,
        kernel_sim: StationaryKernel,
        kernel_err: StationaryKernel,
        mean_sim: float = 0.0,
        mean_err: float = 0.0,
        noise_sim: float = 0.1,
        noise_real: float = 1.0,
        rho: float = 1.0,
    ) -> None:
        if kernel_sim.dim != kernel_err.dim:
            raise ValueError(f"kernel dimensions differ: sim {kernel_sim.dim}, err {kernel_err.dim}")
        for name, v in (("noise_sim", noise_sim), ("noise_real", noise_real)):
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")
        if not (np.isfinite(rho) and rho >= 0):
            raise ValueError(f"rho must be finite and >= 0, got {rho}")
        self.kernel = MultiFidelityKernel(kernel_sim, kernel_err, float(rho))
        self.rho = float(rho)
        self.mean_sim = float(mean_sim)
        self.mean_err = float(mean_err)
        self.noise_sim = float(noise_sim)
        self.noise_real = float(noise_real)
        self.dim = kernel_sim.dim
        self.fit(np.zeros((0, self.dim)), np.zeros(0), np.zeros(0))

    # ------------------------------------------------------------------ prior pieces
    def prior_mean(self, delta: np.ndarray) -> np.ndarray:
        """``mean_sim`` (sim) and ``rho mean_sim + mean_err`` (real)."""
        d = np.asarray(delta, dtype=float)
        return (1.0 + d * (self.rho - 1.0)) * self.mean_sim + d * self.mean_err

    def noise_var(self, delta: np.ndarray) -> np.ndarray:
        """Observation noise variance of each source flag (sigma_sim^2 or sigma_real^2)."""
        delta = np.asarray(delta, dtype=float)
        return np.where(delta > 0.5, self.noise_real**2, self.noise_sim**2)

    def _check(self, X: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        X = np.asarray(X, dtype=float).reshape(-1, self.dim)
        delta = np.asarray(delta, dtype=float).reshape(-1)
        if delta.size == 1 and X.shape[0] > 1:
            delta = np.full(X.shape[0], float(delta[0]))
        if delta.shape[0] != X.shape[0]:
            raise ValueError(f"delta has {delta.shape[0]} entries for {X.shape[0]} points")
        if not np.all((delta == 0) | (delta == 1)):
            raise ValueError("delta must be 0 (sim) or 1 (real)")
        return X, delta

    # ------------------------------------------------------------------ fit / predict
    def fit(self, X: np.ndarray, delta: np.ndarray, y: np.ndarray, noise_cov: np.ndarray | None = None
            ) -> MultiFidelityGP:
        """Condition on observations y at (X, delta); X (n, d), delta (n,) in {0, 1}, y (n,).

        ``noise_cov`` (optional, (n, n) positive semi-definite): a covariance of the observations beyond the
        sources' noise, absent at the points predicted (correlated observation noise, e.g. the disturbance
        classes of :mod:`mfgait.bo.covariate_offsets`); it enters the Gram matrix only."""
        X, delta = self._check(X, delta)
        y = np.asarray(y, dtype=float).reshape(-1)
        if y.shape[0] != X.shape[0]:
            raise ValueError(f"y has {y.shape[0]} entries for {X.shape[0]} points")
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
            raise ValueError("X and y must be finite")
        self.X, self.delta, self.y = X, delta, y
        self.cache: dict = {}  # values derived from this fit only (e.g. the EI incumbent), dropped by a refit
        K = self.kernel(X, delta, X, delta)
        floor = self.noise_floor_rel * (float(np.mean(np.diag(K))) if X.shape[0] else 0.0)
        K[np.diag_indices_from(K)] += np.maximum(self.noise_var(delta), floor)
        if noise_cov is not None:
            noise_cov = np.asarray(noise_cov, dtype=float)
            if noise_cov.shape != K.shape or not np.all(np.isfinite(noise_cov)):
                raise ValueError(f"noise_cov must be a finite {K.shape} matrix, got shape {noise_cov.shape}")
            K += noise_cov
        self.L, self.jitter = robust_cholesky(K)
        self.resid = y - self.prior_mean(delta)
        self.alpha = cho_solve((self.L, True), self.resid) if X.shape[0] else np.zeros(0)
        return self

    @property
    def n(self) -> int:
        return int(self.X.shape[0])

    def cross_factor(self, Xs: np.ndarray, ds: np.ndarray) -> np.ndarray:
        """``L^-1 k(X, Xs)`` (n, m): the whitened cross covariance used by every posterior quantity."""
        Xs, ds = self._check(Xs, ds)
        if self.n == 0:
            return np.zeros((0, Xs.shape[0]))
        Kx = self.kernel(self.X, self.delta, Xs, ds)
        return solve_triangular(self.L, Kx, lower=True, check_finite=False)

    def predict(
        self, Xs: np.ndarray, delta_s: np.ndarray, full_cov: bool = False, include_noise: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """Posterior of the latent cost at (Xs, delta_s): ``(mean, var)`` or ``(mean, cov)``.

        ``include_noise`` adds the source's observation noise variance (predictive of y, not f).
        Variances are clamped at 0.
        """
        Xs, ds = self._check(Xs, delta_s)
        if self.n:
            Kx = self.kernel(self.X, self.delta, Xs, ds)
            V = solve_triangular(self.L, Kx, lower=True, check_finite=False)
        else:
            Kx = V = np.zeros((0, Xs.shape[0]))
        mean = self.prior_mean(ds) + Kx.T @ self.alpha
        if full_cov:
            cov = self.kernel(Xs, ds, Xs, ds) - V.T @ V
            cov = 0.5 * (cov + cov.T)
            if include_noise:
                cov = cov + np.diag(self.noise_var(ds))
            idx = np.diag_indices_from(cov)
            cov[idx] = np.maximum(cov[idx], 0.0)
            return mean, cov
        var = self.kernel.diag(Xs, ds) - np.einsum("ij,ij->j", V, V)
        if include_noise:
            var = var + self.noise_var(ds)
        return mean, np.maximum(var, 0.0)

    def predict_mean(self, Xs: np.ndarray, delta_s: np.ndarray) -> np.ndarray:
        """Posterior mean only (cheaper: no triangular solve)."""
        Xs, ds = self._check(Xs, delta_s)
        if self.n == 0:
            return self.prior_mean(ds)
        return self.prior_mean(ds) + self.kernel(self.X, self.delta, Xs, ds).T @ self.alpha

    def log_marginal_likelihood(self) -> float:
        """log p(y | X, delta, hyperparameters)."""
        if self.n == 0:
            return 0.0
        return float(
            -0.5 * self.resid @ self.alpha - np.log(np.diag(self.L)).sum() - 0.5 * self.n * np.log(2.0 * np.pi)
        )
