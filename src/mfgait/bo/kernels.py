"""Stationary covariance functions and the multi-fidelity kernel (thesis Sec. 4.2, 4.4).

The thesis's kernels are SE (4.14) and RQ (4.15); Matern-5/2 (Rasmussen & Williams 2006, eq. 4.17 with
nu = 5/2) is the usual default of general-purpose Bayesian optimization (Snoek, Larochelle and Adams,
"Practical Bayesian optimization of machine learning algorithms", NeurIPS 2012: twice differentiable, less
smooth than SE). All kernels use one lengthscale per input dimension (ARD): the scaled squared distance is
``r2 = sum_j ((x_j - x'_j) / l_j)^2``, i.e. the matrix ``l^-1`` of (4.14)/(4.15) is read as
``diag(l)^-2`` (the usual GPML / scikit-learn convention, so ``l`` is in the units of the input).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mfgait.bo.choices import KERNELS


def _as_2d(X: np.ndarray, d: int) -> np.ndarray:
    return np.asarray(X, dtype=float).reshape(-1, d)


@dataclass
class StationaryKernel:
    """Base of SE and RQ: per-dimension lengthscales and a signal std (``std**2`` is sigma^2)."""

    lengthscales: np.ndarray
    std: float

    def __post_init__(self) -> None:
        self.lengthscales = np.atleast_1d(np.asarray(self.lengthscales, dtype=float)).copy()
        self.std = float(self.std)
        if not np.all(np.isfinite(self.lengthscales)) or np.any(self.lengthscales <= 0):
            raise ValueError(f"kernel lengthscales must be finite and > 0, got {self.lengthscales.tolist()}")
        if not (np.isfinite(self.std) and self.std >= 0):
            raise ValueError(f"kernel std must be finite and >= 0, got {self.std}")

    @property
    def dim(self) -> int:
        return int(self.lengthscales.size)

    @property
    def variance(self) -> float:
        return self.std**2

    def sqdist(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """Scaled squared distances r2 (n_a, n_b), clipped at 0 against round-off."""
        same = B is A
        A = _as_2d(A, self.dim) / self.lengthscales
        B = A if same else _as_2d(B, self.dim) / self.lengthscales
        # exact differences for Gram matrices and small blocks (duplicates give exactly 0), else BLAS
        if (same and A.shape[0] ** 2 * A.shape[1] <= 8_000_000) or A.shape[0] * B.shape[0] <= 2_000:
            diff = A[:, None, :] - B[None, :, :]
            return np.einsum("ijk,ijk->ij", diff, diff)
        # (a + b) - 2 A B^T in place: (2 A) @ B^T is exactly 2 (A @ B^T), so the values are those of the
        # expression without its temporaries
        r2 = (A * A).sum(1)[:, None] + (B * B).sum(1)[None, :]
        G = A @ B.T
        G *= 2.0
        r2 -= G
        return np.maximum(r2, 0.0, out=r2)

    def profile(self, r2: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def same_profile(self, other: StationaryKernel) -> bool:
        """Whether ``other.profile`` is this kernel's (same class and shape parameters; std may differ)."""
        return type(other) is type(self)

    def lengthscale_factor(self, K: np.ndarray, r2: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        """``K o (-2 P'(r2) / P(r2))`` for a covariance ``K`` of this profile at distances ``r2``: then
        ``dK / d log l_j = lengthscale_factor(K, r2) o (x_j - x'_j)^2 / l_j^2``."""
        raise NotImplementedError

    def __call__(self, A: np.ndarray, B: np.ndarray | None = None) -> np.ndarray:
        """Covariance matrix k(A, B) of shape (n_a, n_b)."""
        B = A if B is None else B
        return self.variance * self.profile(self.sqdist(A, B))

    def diag(self, A: np.ndarray) -> np.ndarray:
        """k(a, a) for each row of A (stationary: sigma^2)."""
        return np.full(_as_2d(A, self.dim).shape[0], self.variance)


@dataclass
class SE(StationaryKernel):
    """Squared exponential kernel (4.14): ``sigma^2 exp(-r2 / 2)``."""

    def profile(self, r2: np.ndarray) -> np.ndarray:
        return np.exp(-0.5 * r2)

    def lengthscale_factor(self, K: np.ndarray, r2: np.ndarray) -> np.ndarray:
        return K


@dataclass
class Matern52(StationaryKernel):
    """Matern-5/2 kernel (R&W eq. 4.17, nu = 5/2): ``sigma^2 (1 + s + s^2 / 3) exp(-s)``, ``s = sqrt(5 r2)``."""

    def profile(self, r2: np.ndarray) -> np.ndarray:
        s = np.sqrt(5.0 * r2)
        return (1.0 + s + s * s / 3.0) * np.exp(-s)

    def lengthscale_factor(self, K: np.ndarray, r2: np.ndarray) -> np.ndarray:
        s = np.sqrt(5.0 * r2)
        return K * (5.0 / 3.0) * (1.0 + s) / (1.0 + s + s * s / 3.0)


@dataclass
class RQ(StationaryKernel):
    """Rational quadratic kernel (4.15): ``sigma^2 (1 + r2 / (2 alpha))^-alpha``."""

    alpha: float = 0.25

    def __post_init__(self) -> None:
        super().__post_init__()
        self.alpha = float(self.alpha)
        if not (np.isfinite(self.alpha) and self.alpha > 0):
            raise ValueError(f"RQ alpha must be finite and > 0, got {self.alpha}")

    def profile(self, r2: np.ndarray) -> np.ndarray:
        return np.power(1.0 + r2 / (2.0 * self.alpha), -self.alpha)

    def same_profile(self, other: StationaryKernel) -> bool:
        return type(other) is type(self) and other.alpha == self.alpha

    def lengthscale_factor(self, K: np.ndarray, r2: np.ndarray) -> np.ndarray:
        return K / (1.0 + r2 / (2.0 * self.alpha))


def make_kernel(name: str, lengthscales: np.ndarray, std: float, alpha: float = 0.25) -> StationaryKernel:
    """Kernel by name: ``"se"``, ``"rq"`` or ``"matern52"``."""
    key = name.lower()
    if key == "se":
        return SE(lengthscales, std)
    if key == "matern52":
        return Matern52(lengthscales, std)
    if key == "rq":
        return RQ(lengthscales, std, alpha)
    raise ValueError(f"unknown kernel {name!r}; choose one of {', '.join(KERNELS)}")


@dataclass
class MultiFidelityKernel:
    """The MF-ES kernel (4.20): ``k((t,d),(t',d')) = k_sim(t,t') + d d' k_eps(t,t')``, d = 1 real, 0 sim.

    ``rho`` generalizes it to the autoregressive model of Kennedy and O'Hagan ("Predicting the output from a
    complex computer code when fast approximations are available", Biometrika 2000): ``f_real = rho f_sim +
    eps``, i.e. ``k = a(d) a(d') k_sim + d d' k_eps`` with ``a(d) = 1 + d (rho - 1)``. ``rho = 1`` is (4.20);
    ``rho = 0`` makes the real cost independent of the simulation (:mod:`mfgait.bo.sim_coupling`)."""

    kernel_sim: StationaryKernel
    kernel_err: StationaryKernel
    rho: float = 1.0

    def _weights(self, d: np.ndarray) -> np.ndarray:
        return 1.0 + d * (self.rho - 1.0)

    def __call__(self, A: np.ndarray, da: np.ndarray, B: np.ndarray, db: np.ndarray) -> np.ndarray:
        da = np.asarray(da, dtype=float).reshape(-1)
        db = np.asarray(db, dtype=float).reshape(-1)
        if self.rho != 1.0:
            K = self.kernel_sim(A, B) * np.outer(self._weights(da), self._weights(db))
            if np.any(da) and np.any(db):
                K += np.outer(da, db) * self.kernel_err(A, B)
            return K
        ks, ke = self.kernel_sim, self.kernel_err
        both = bool(np.any(da) and np.any(db))
        if both and np.array_equal(ks.lengthscales, ke.lengthscales):  # one distance matrix for both parts
            r2 = ks.sqdist(A, A if B is A else B)
            P = ks.profile(r2)
            # the same profile for both parts when they differ only in their std (one pass over r2)
            Pe = P if ks.same_profile(ke) else ke.profile(r2)
            # s_sim^2 P + (da db^T) o (s_eps^2 Pe), in place; da, db are 0/1, so scaling the rows by da and
            # the columns by db is exactly the product with the outer product
            E = ke.variance * Pe
            E *= da[:, None]
            E *= db[None, :]
            K = np.multiply(ks.variance, P, out=P)  # P is this call's own array, E no longer needs it
            K += E
            return K
        K = ks(A, B)
        if both:
            K = K + np.outer(da, db) * ke(A, B)
        return K

    def diag(self, A: np.ndarray, da: np.ndarray) -> np.ndarray:
        da = np.asarray(da, dtype=float).reshape(-1)
        return self._weights(da) ** 2 * self.kernel_sim.diag(A) + da * da * self.kernel_err.diag(A)
