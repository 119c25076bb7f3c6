"""The belief p_min over the location of the minimum at N representer points (Hennig & Schuler 2012).

Given the joint Gaussian belief ``f ~ N(mu, Sigma)`` over the (real) cost at the representer points,
``p_min[k] = P(f_k < f_j for all j != k)``. Two estimators:

- :func:`joint_min` -- Expectation Propagation as in Hennig's reference ``joint_min``: for each k the
  N-1 step factors ``[f_j - f_k > 0]`` are replaced by Gaussian sites in the direction
  ``c = (e_j - e_k)/sqrt(2)``; ``log Z_k`` follows in closed form, with derivatives ``dlogZ/dmu``,
  ``dlogZ/dSigma`` and ``d2logZ/dmu2`` taken at fixed sites. Here all N problems run at once
  (vectorized over k), so one sweep costs N steps of O(N^3) numpy work.
- :func:`pmin_monte_carlo` -- argmin counts over joint samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import log_ndtr, logsumexp

_LOG_SQRT_2PI = 0.5 * np.log(2.0 * np.pi)
_SQRT2 = np.sqrt(2.0)


@dataclass
class JointMin:
    """Result of :func:`joint_min` (N representer points).

    ``logP`` (N,) normalized log p_min; ``logZ`` (N,) the unnormalized EP values.
    Derivatives of the *unnormalized* ``logZ_k`` (fixed EP sites):
    ``dlogZdMu`` (N, N) [k, i], ``d2logZdMu2`` (N, N, N) [k, i, j] (= -A_k), and
    ``dlogZdSigma`` (N, N, N) [k, i, j] = 1/2 (d2logZdMu2 + g g^T), the derivative with respect to the
    entries of Sigma (first-order change ``sum_ij G_ij dSigma_ij``).
    The normalized versions (derivatives of ``logP``) are :meth:`dlogPdMu`, :meth:`dlogPdSigma`,
    :meth:`d2logPdMu2`. ``sweeps`` is the number of EP sweeps run, ``converged`` whether they met tol.
    ``sites`` = (precisions, precision-means, log scales) [k, j] and ``r`` [k, i] = C_k mp_k are kept
    so that ``log Z_k`` can be re-evaluated exactly at fixed sites after a rank-one belief update.
    """

    logP: np.ndarray
    logZ: np.ndarray
    dlogZdMu: np.ndarray
    d2logZdMu2: np.ndarray
    sweeps: int
    converged: bool
    sites: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    r: np.ndarray | None = None

    @property
    def dlogZdSigma(self) -> np.ndarray:
        g = self.dlogZdMu
        return 0.5 * (self.d2logZdMu2 + g[:, :, None] * g[:, None, :])

    @property
    def p(self) -> np.ndarray:
        return np.exp(self.logP)

    def _gbar(self) -> np.ndarray:
        return self.p @ self.dlogZdMu

    def dlogPdMu(self) -> np.ndarray:
        return self.dlogZdMu - self._gbar()[None, :]

    def dlogPdSigma(self) -> np.ndarray:
        G = self.dlogZdSigma
        return G - np.einsum("k,kij->ij", self.p, G)[None]

    def d2logPdMu2(self) -> np.ndarray:
        g, H, p = self.dlogZdMu, self.d2logZdMu2, self.p
        gbar = self._gbar()
        second = np.einsum("k,kij->ij", p, H) + np.einsum("k,ki,kj->ij", p, g, g)
        return H - second[None] + np.outer(gbar, gbar)[None]


def _log_gauss_ratio(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``log Phi(z)`` and ``e = phi(z) / Phi(z)``, stable for all z."""
    lP = log_ndtr(z)
    e = np.exp(-0.5 * z * z - _LOG_SQRT_2PI - lP)
    return lP, e


def joint_min(mu: np.ndarray, Sigma: np.ndarray, max_sweeps: int = 50, tol: float = 1e-2) -> JointMin:
    """EP approximation of p_min for ``f ~ N(mu, Sigma)`` with derivatives (Hennig & Schuler 2012, Sec. 2.4).

    Runs EP for all N "k is the minimum" problems simultaneously. Sweeps stop when, over a whole
    sweep, no site changed by more than ``tol`` in scale-free units (``|dp| v + |dmp| sqrt(v)``, v the
    cavity variance of the site's direction), or at ``max_sweeps``. Problems whose EP breaks down
    numerically get ``logZ = -500`` and zero derivatives. One site update: :func:`_update_site`; the
    normalizers and their derivatives from the converged sites: :func:`_result`.
    """
    mu = np.asarray(mu, dtype=float).reshape(-1)
    Sigma = 0.5 * (np.asarray(Sigma, dtype=float) + np.asarray(Sigma, dtype=float).T)
    N = mu.size
    if N == 1:
        return JointMin(np.zeros(1), np.zeros(1), np.zeros((1, 1)), np.zeros((1, 1, 1)), 0, True)
    ar = np.arange(N)
    M = np.repeat(mu[None, :], N, axis=0)  # M[k]: EP posterior mean of problem k
    V = np.repeat(Sigma[None, :, :], N, axis=0)  # V[k]: EP posterior covariance of problem k
    P = np.zeros((N, N))  # site precisions P[k, j] (j = k unused)
    MP = np.zeros((N, N))  # site precision-means
    LS = np.zeros((N, N))  # site log scales
    converged = False
    sweeps = 0
    bad = np.zeros(N, dtype=bool)
    buf = np.empty_like(V)
    for _ in range(max_sweeps):
        sweeps += 1
        change = np.zeros(N)
        for j in range(N):
            change = np.maximum(change, _update_site(j, ar, M, V, P, MP, LS, bad, buf))
        bad |= ~np.all(np.isfinite(M), axis=1)
        if np.all((change < tol) | bad):
            converged = True
            break
    return _result(mu, Sigma, P, MP, LS, bad, sweeps, converged)


def _update_site(j: int, ar: np.ndarray, M: np.ndarray, V: np.ndarray, P: np.ndarray, MP: np.ndarray,
                 LS: np.ndarray, bad: np.ndarray, buf: np.ndarray) -> np.ndarray:
    """Update the site of direction j ("f_k < f_j") in every problem k at once, in place (M, V, P, MP, LS;
    ``buf`` is scratch of V's shape): cavity, moment matching of the Gaussian CDF factor, rank-one update
    of the posterior. Returns the scale-free site change per problem (0 where the update was skipped)."""
    eps = 1e-300
    active = ar != j
    Vkk = V[ar, ar, ar]
    Vjk = V[ar, j, ar]
    cVc = 0.5 * (V[:, j, j] - 2.0 * Vjk + Vkk)
    Vc = (V[:, :, j] - V[ar, :, ar]) / _SQRT2  # (k, N): V_k c
    cM = (M[:, j] - M[ar, ar]) / _SQRT2
    p, mp = P[:, j], MP[:, j]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        cVnic = np.maximum(cVc / (1.0 - p * cVc), 0.0)  # cavity variance
        cmni = cM + cVnic * (p * cM - mp)  # cavity mean
        sq = np.sqrt(cVnic)
        z = cmni / sq
        ok = active & np.isfinite(z) & (cVnic > 0) & ~bad
        z = np.where(ok, z, 0.0)
        lP, e = _log_gauss_ratio(z)
        alpha = e / sq
        beta = np.clip(e * (e + z), 1e-300, 1.0 - 1e-15)
        r = beta / (1.0 - beta)
        pnew = r / cVnic
        mpnew = r * (alpha + cmni / cVnic) + alpha
    ok &= np.isfinite(pnew) & np.isfinite(mpnew)
    dp = np.where(ok, np.maximum(pnew - p, -p + eps), 0.0)
    dmp = np.where(ok, np.maximum(mpnew - mp, -mp + eps), 0.0)
    denom = 1.0 + dp * cVc
    coef = np.where(ok, dp / denom, 0.0)
    np.multiply((coef[:, None] * Vc)[:, :, None], Vc[:, None, :], out=buf)
    V -= buf
    M += (np.where(ok, (dmp - cM * dp) / denom, 0.0))[:, None] * Vc
    P[:, j] = p + dp
    MP[:, j] = mp + dmp
    logS = lP - 0.5 * np.log1p(-beta) + 0.5 * e / (e + z)
    LS[:, j] = np.where(ok, logS, LS[:, j])
    # degenerate direction (f_j - f_k has zero variance, e.g. duplicated points): the factor is
    # the constant [cM > 0], with 1/2 for a tie; no site
    scale = 1e-12 * np.abs(V[:, j, j] + Vkk) + 1e-300
    degen = active & ~bad & (cVc <= scale) & (P[:, j] == 0.0)
    if np.any(degen):
        LS[degen, j] = log_ndtr(cM[degen] / np.sqrt(scale[degen]))
    # scale-free site change: precision in units of the cavity variance, precision-mean of its std
    with np.errstate(invalid="ignore"):
        rel = np.abs(dp) * cVnic + np.abs(dmp) * sq
    return np.where(ok, rel, 0.0)


def _result(mu: np.ndarray, Sigma: np.ndarray, P: np.ndarray, MP: np.ndarray, LS: np.ndarray, bad: np.ndarray,
            sweeps: int, converged: bool) -> JointMin:
    """The :class:`JointMin` of the final sites: normalizers, their derivatives and p_min; failed problems
    get ``logZ = -500`` and zero derivatives."""
    ar = np.arange(mu.size)
    P[ar, ar] = 0.0
    MP[ar, ar] = 0.0
    LS[ar, ar] = 0.0
    logZ, g, H, rvec = _ep_log_z(mu, Sigma, P, MP, LS)
    bad = bad | ~np.isfinite(logZ) | ~np.all(np.isfinite(g), axis=1)
    logZ[bad] = -500.0
    g[bad] = 0.0
    H[bad] = 0.0
    logZ = np.maximum(logZ, -500.0)
    logP = logZ - logsumexp(logZ)
    rvec[bad] = 0.0
    return JointMin(logP, logZ, g, H, sweeps, converged, (P, MP, LS), rvec)


def _cholesky_unit_floor(B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched Cholesky of ``B_k = I + S_k G_k S_k`` with a fallback for rounding; returns ``(L, ok)``.

    In exact arithmetic G_k = C_k^T Sigma C_k is positive semi-definite, so every eigenvalue of B_k is
    at least 1. With nearby representer points Sigma is numerically indefinite and a factorization can
    fail; for those k only, B_k is replaced by its projection with eigenvalues floored at 1. Where even
    that fails (EP sites with runaway precision), ``ok[k]`` is False and the caller treats problem k as
    diverged (log Z_k = -500, as the reference implementation does for non-finite values).
    """
    try:
        L = np.linalg.cholesky(B)
        return L, np.isfinite(L).all(axis=(1, 2))
    except np.linalg.LinAlgError:
        pass
    ok = np.ones(B.shape[0], dtype=bool)
    L = np.empty_like(B)
    eye = np.eye(B.shape[1])
    for k in range(B.shape[0]):
        try:
            L[k] = np.linalg.cholesky(B[k])
            continue
        except np.linalg.LinAlgError:
            pass
        try:
            w, V = np.linalg.eigh(0.5 * (B[k] + B[k].T))
            L[k] = np.linalg.cholesky((V * np.maximum(w, 1.0)) @ V.T)
        except np.linalg.LinAlgError:
            L[k] = eye
            ok[k] = False
    return L, ok & np.isfinite(L).all(axis=(1, 2))


def _ep_log_z(
    mu: np.ndarray, Sigma: np.ndarray, P: np.ndarray, MP: np.ndarray, LS: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``log Z_k`` of the EP approximation with fixed sites, its gradient and Hessian in mu (all k).

    With ``R = C diag(sqrt(p))``, ``r = C mp`` (C the constraint directions of problem k),
    ``A = R (I + R^T Sigma R)^-1 R^T`` and ``b = mu + Sigma r``:
    ``log Z = 1/2 (r^T Sigma r - b^T A b - log|I + R^T Sigma R|) + mu^T r + sum log S - 1/2 sum mp^2/p``,
    ``dlogZ/dmu = r - A b``, ``d2logZ/dmu2 = -A``. Returns ``(logZ, dlogZ/dmu, d2logZ/dmu2, r)``.
    """
    N = mu.size
    ar = np.arange(N)
    # C_k^T Sigma C_k [i, j] = (S_ij - S_ik - S_kj + S_kk) / 2 (row and column k vanish)
    Sk = Sigma[:, ar].T  # Sk[k, i] = Sigma[i, k]
    G = 0.5 * (Sigma[None] - Sk[:, :, None] - Sk[:, None, :] + Sigma[ar, ar][:, None, None])
    sp = np.sqrt(np.maximum(P, 0.0))
    B = np.eye(N)[None] + sp[:, :, None] * G * sp[:, None, :]
    Lb, chol_ok = _cholesky_unit_floor(B)
    logdet = 2.0 * np.log(np.diagonal(Lb, axis1=1, axis2=2)).sum(1)
    # R_k = C_k diag(sp_k): R_k[i, j] = sp_kj (delta_ij - delta_ik) / sqrt2
    I = np.eye(N)
    R = (I[None] * sp[:, None, :] - np.einsum("ki,kj->kij", I, sp)) / _SQRT2
    r = (MP - np.einsum("ki,k->ki", I, MP.sum(1))) / _SQRT2
    # A = R B^-1 R^T = W^T W with W = Lb^-1 R^T
    W = np.linalg.solve(Lb, np.transpose(R, (0, 2, 1)))
    A = np.einsum("kai,kaj->kij", W, W)
    b = mu[None] + r @ Sigma
    Ab = np.einsum("kij,kj->ki", A, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        mpm = np.where(P > 0, MP * MP / np.where(P > 0, P, 1.0), 0.0).sum(1)
    rSr = np.einsum("ki,ij,kj->k", r, Sigma, r)
    logZ = 0.5 * (rSr - np.einsum("ki,ki->k", b, Ab) - logdet) + r @ mu + LS.sum(1) - 0.5 * mpm
    logZ = np.where(chol_ok, logZ, np.nan)
    return logZ, r - Ab, -A, r


def pmin_monte_carlo(
    mu: np.ndarray, Sigma: np.ndarray, n_samples: int, rng: np.random.Generator, chunk: int = 20000
) -> np.ndarray:
    """p_min by argmin counts over ``n_samples`` joint samples of ``N(mu, Sigma)``."""
    from mfgait.bo.gp import robust_cholesky

    mu = np.asarray(mu, dtype=float).reshape(-1)
    L, _ = robust_cholesky(np.asarray(Sigma, dtype=float))
    counts = np.zeros(mu.size)
    done = 0
    while done < n_samples:
        m = min(chunk, n_samples - done)
        f = mu[None, :] + rng.standard_normal((m, mu.size)) @ L.T
        counts += np.bincount(np.argmin(f, axis=1), minlength=mu.size)
        done += m
    return counts / n_samples
