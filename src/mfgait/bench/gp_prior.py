"""Objectives drawn from the multi-fidelity GP prior, as in Marco's mfES synthetic example.

mfES (``alonrot/mfES``) uses RQ kernels with lengthscale 0.2 and alpha 0.25 on [0, 1]^d, a total
signal std 1 split by ``fac = 0.6`` into std_sim = fac = 0.6 and std_err = sqrt(1 - fac^2) = 0.8
(the thesis's (5.13) with kappa = fac), constant mean 0, and draws the test functions from this prior
on a grid and interpolates. Here: f_sim ~ GP(0, k_sim) and eps ~ GP(0, k_err) are drawn jointly on a
regular grid (seeded) and f_real = f_sim + eps, i.e. a sample of the kernel (4.20); values between grid
nodes come from a cubic spline through the grid values (1-D) or a bicubic spline (2-D).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline, RectBivariateSpline

LENGTHSCALE = 0.2
ALPHA = 0.25
FAC = 0.6
STD_SIM = FAC
STD_ERR = float(np.sqrt(1.0 - FAC**2))


def rq(A: np.ndarray, B: np.ndarray, lengthscale: float, std: float, alpha: float) -> np.ndarray:
    """RQ kernel (4.15) ``std^2 (1 + r^2 / (2 alpha))^-alpha``, r = |a - b| / lengthscale."""
    r2 = ((A[:, None, :] - B[None, :, :]) ** 2).sum(-1) / lengthscale**2
    return std**2 * (1.0 + r2 / (2.0 * alpha)) ** (-alpha)


def _sample(nodes: np.ndarray, std: float, rng: np.random.Generator) -> np.ndarray:
    K = rq(nodes, nodes, LENGTHSCALE, std, ALPHA)
    z = rng.standard_normal(len(nodes))
    # the grid covariance is near-singular: Cholesky with the smallest jitter that works
    for jitter in (1e-10, 1e-9, 1e-8, 1e-7, 1e-6):
        try:
            L = np.linalg.cholesky(K + jitter * std**2 * np.eye(len(nodes)))
        except np.linalg.LinAlgError:
            continue
        return L @ z
    raise RuntimeError("GP prior grid covariance is not positive definite even with jitter 1e-6")


class GPPriorSample:
    """A seeded two-source function on [0, 1]^dim (dim 1 or 2) drawn from the MF-GP prior."""

    def __init__(self, dim: int, seed: int, grid: int | None = None) -> None:
        if dim not in (1, 2):
            raise ValueError(f"GP prior samples are built in 1 or 2 dimensions, got {dim}")
        self.dim = dim
        self.seed = seed
        n = grid or (201 if dim == 1 else 33)
        self.axis = np.linspace(0.0, 1.0, n)
        rng = np.random.default_rng([seed, dim, 2017])
        if dim == 1:
            nodes = self.axis[:, None]
        else:
            g1, g2 = np.meshgrid(self.axis, self.axis, indexing="ij")
            nodes = np.column_stack([g1.ravel(), g2.ravel()])
        sim = _sample(nodes, STD_SIM, rng)
        real = sim + _sample(nodes, STD_ERR, rng)
        if dim == 1:
            self._sim = CubicSpline(self.axis, sim)
            self._real = CubicSpline(self.axis, real)
        else:
            self._sim = RectBivariateSpline(self.axis, self.axis, sim.reshape(n, n), kx=3, ky=3)
            self._real = RectBivariateSpline(self.axis, self.axis, real.reshape(n, n), kx=3, ky=3)
        self.grid_values = {"sim": sim, "real": real}

    def _eval(self, spline: object, X: np.ndarray) -> np.ndarray:
        X = np.clip(np.asarray(X, dtype=float).reshape(-1, self.dim), 0.0, 1.0)
        if self.dim == 1:
            return np.asarray(spline(X[:, 0]), dtype=float)
        return np.asarray(spline.ev(X[:, 0], X[:, 1]), dtype=float)

    def real(self, X: np.ndarray) -> np.ndarray:
        return self._eval(self._real, X)

    def sim(self, X: np.ndarray) -> np.ndarray:
        return self._eval(self._sim, X)
