"""Entropy Search on the belief about the minimum of the real cost (Hennig & Schuler 2012; thesis 4.18, 4.21).

One :class:`EntropySearch` object is built per proposal from a fitted :class:`MultiFidelityGP`:

1. representer points ``zb`` are drawn from the EI (or PI) measure of the *real* source and the
   log-density ``lmb = log EI(zb)`` (up to a constant) is kept for the base-measure correction;
2. ``p_min`` over them comes from EP (:func:`mfgait.bo.pmin.joint_min`) on the real posterior
   ``N(mu, Sigma)`` at ``zb``; its entropy relative to the base measure is
   ``H = -sum_k p_k (log p_k + lmb_k)``;
3. an observation ``y_i(x)`` from source i (noise ``sigma_i``) moves the belief at ``zb`` to
   ``N(mu + L w, Sigma - L L^T)``, ``w ~ N(0, 1)``, with the innovation
   ``L_i = Cov(f_real(zb), y_i(x)) / sqrt(Var f_i(x) + sigma_i^2)`` (the *noisy* predictive std of
   that source). The new ``log p_min`` is the EP ``log Z_k`` re-evaluated at the new belief with
   the EP sites held fixed (closed form, the default), or, as in the reference code, the
   second-order expansion ``log Z_k + g_k.L w + (w^2 - 1)/2 L^T H_k L - (g_k.L)^2 / 2`` in the EP
   derivatives (``-(g.L)^2/2 - L^T H L/2`` is ``tr(dlogZ/dSigma (-L L^T))``); renormalized per w.
   ``w`` runs over fixed nodes (Gauss-Hermite by default, or equally spaced quantiles as in the
   reference), the same for all candidates and both sources (common random numbers);
4. ``dH(x, i) = H - E_w[H_new]`` (positive = information gained) for many candidates at once.
"""

from __future__ import annotations

import numpy as np
from scipy.special import log_ndtr, ndtri

from mfgait.bo.choices import DH_METHODS, MEASURES, W_RULES
from mfgait.bo.gp import MultiFidelityGP
from mfgait.bo.pmin import JointMin, joint_min

_LOG_SQRT_2PI = 0.5 * np.log(2.0 * np.pi)


def log_expected_improvement(mean: np.ndarray, var: np.ndarray, eta: float) -> np.ndarray:
    """``log E[max(eta - f, 0)]`` for ``f ~ N(mean, var)`` (minimization), stable far in the tail."""
    s = np.sqrt(np.maximum(var, 1e-300))
    z = (eta - mean) / s
    out = np.empty_like(z)
    hi = z > -6.0
    # h(z) = z Phi(z) + phi(z)
    zh = z[hi]
    out[hi] = np.log(np.maximum(zh * np.exp(log_ndtr(zh)) + np.exp(-0.5 * zh * zh - _LOG_SQRT_2PI), 1e-300))
    zl = np.maximum(z[~hi], -1e6)
    # far tail: h(z) = phi(z) / z^2 (1 - 3/z^2 + 15/z^4 - ...)
    out[~hi] = -0.5 * zl * zl - _LOG_SQRT_2PI - 2.0 * np.log(-zl) + np.log1p(-3.0 / zl**2 + 15.0 / zl**4)
    return out + np.log(s)


def log_probability_of_improvement(mean: np.ndarray, var: np.ndarray, eta: float) -> np.ndarray:
    return log_ndtr((eta - mean) / np.sqrt(np.maximum(var, 1e-300)))


def incumbent_value(gp: MultiFidelityGP) -> float:
    """eta for EI/PI: the lowest real posterior mean at the observed inputs (real ones if any).

    Computed once per fitted GP (the mean only: :meth:`MultiFidelityGP.predict_mean` gives the same values
    as :meth:`MultiFidelityGP.predict`'s mean) and kept on it, since every representer draw asks for it."""
    cached = gp.cache.get("incumbent")
    if cached is not None:
        return cached
    if gp.n == 0:
        eta = float(gp.mean_sim + gp.mean_err)
    else:
        Xo = gp.X[gp.delta == 1] if np.any(gp.delta == 1) else gp.X
        eta = float(np.min(gp.predict_mean(Xo, np.ones(Xo.shape[0]))))
    gp.cache["incumbent"] = eta
    return eta


def log_measure(gp: MultiFidelityGP, Z: np.ndarray, measure: str, eta: float) -> np.ndarray:
    m, v = gp.predict(Z, np.ones(Z.shape[0]))
    if measure == "ei":
        return log_expected_improvement(m, v, eta)
    if measure == "pi":
        return log_probability_of_improvement(m, v, eta)
    raise ValueError(f"unknown representer measure {measure!r}; choose one of {', '.join(MEASURES)}")


def sample_representers(
    gp: MultiFidelityGP,
    bounds: np.ndarray,
    n: int,
    rng: np.random.Generator,
    measure: str = "ei",
    pool: int = 2000,
    mcmc_steps: int = 20,
    step: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` representer points from the EI (or PI) measure of the real source, and their log-density.

    Sampling-importance-resampling without replacement (Gumbel top-n) from a uniform pool, then
    ``mcmc_steps`` random-walk Metropolis steps per point (step ``step`` x width, proposals outside the
    box rejected) so the points follow the measure. Returns ``(zb (n, d), lmb (n,))`` with
    ``lmb = log EI(zb)`` up to an additive constant; with no data the measure is uniform.
    """
    bounds = np.asarray(bounds, dtype=float)
    lo, width = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
    d = bounds.shape[0]
    if gp.n == 0:
        zb = lo + rng.random((n, d)) * width
        return zb, np.full(n, -float(np.sum(np.log(width))))
    eta = incumbent_value(gp)
    P = lo + rng.random((max(pool, 4 * n), d)) * width
    lw = log_measure(gp, P, measure, eta)
    keys = np.where(np.isfinite(lw), lw, -np.inf) + rng.gumbel(size=lw.size)
    idx = np.argsort(-keys)[:n]
    z, lz = P[idx].copy(), lw[idx].copy()
    for _ in range(mcmc_steps):
        prop = z + step * width * rng.standard_normal(z.shape)
        inside = np.all((prop >= lo) & (prop <= lo + width), axis=1)
        lp = np.full(n, -np.inf)
        if np.any(inside):
            lp[inside] = log_measure(gp, prop[inside], measure, eta)
        accept = np.log(rng.random(n)) < lp - lz
        z[accept], lz[accept] = prop[accept], lp[accept]
    return z, lz


def entropy(logP: np.ndarray, lmb: np.ndarray) -> np.ndarray:
    """Entropy of p_min relative to the base measure, ``-sum p (log p + lmb)`` over the last axis."""
    return -np.sum(np.exp(logP) * (logP + lmb), axis=-1)


def normal_quantiles(T: int) -> np.ndarray:
    """``T`` equally spaced standard-normal quantiles (deterministic common random numbers)."""
    return ndtri(np.linspace(1.0 / (T + 1), T / (T + 1), T))


def normal_nodes(T: int, rule: str = "gauss-hermite") -> tuple[np.ndarray, np.ndarray]:
    """Fixed nodes and weights for ``E[h(w)]``, ``w ~ N(0, 1)``.

    ``"gauss-hermite"`` (default): probabilists' Gauss-Hermite rule, exact for polynomials of degree
    < 2T; on the entropy integrand 32 nodes are ~100x more accurate than 64 equal-weight quantiles.
    ``"quantiles"``: T equally spaced quantiles with equal weights (reference ES / emukit).
    """
    if T < 1:
        raise ValueError(f"number of w nodes must be >= 1, got {T}")
    if rule == "gauss-hermite":
        x, w = np.polynomial.hermite_e.hermegauss(T)
        return x, w / w.sum()
    if rule == "quantiles":
        return normal_quantiles(T), np.full(T, 1.0 / T)
    raise ValueError(f"unknown w rule {rule!r}; choose one of {', '.join(W_RULES)}")


class EntropySearch:
    """Expected entropy change of p_min (real source) for observations from either source.

    Build once per proposal; :meth:`dH` is vectorized over candidates and shares the representer
    points, EP result and the w nodes ``W`` with weights ``W_weights`` (common random numbers) across
    all candidates.
    """

    def __init__(
        self,
        gp: MultiFidelityGP,
        zb: np.ndarray,
        lmb: np.ndarray,
        n_w: int = 32,
        ep_result: JointMin | None = None,
        method: str = "fixed_sites",
        w_rule: str = "gauss-hermite",
    ) -> None:
        if method not in DH_METHODS:
            raise ValueError(f"unknown dH method {method!r}; choose one of {', '.join(DH_METHODS)}")
        self.method = method
        self.gp = gp
        self.zb = np.asarray(zb, dtype=float)
        self.lmb = np.asarray(lmb, dtype=float)
        N = self.zb.shape[0]
        self.ones = np.ones(N)
        self.mu, self.Sigma = gp.predict(self.zb, self.ones, full_cov=True)
        self.ep = ep_result if ep_result is not None else joint_min(self.mu, self.Sigma)
        self.H = float(entropy(self.ep.logP, self.lmb))
        self.W, self.W_weights = normal_nodes(n_w, w_rule)
        self.Vz = gp.cross_factor(self.zb, self.ones)  # L^-1 k(X, zb)
        # Hessian as a matrix (i, k*j) for one BLAS call per chunk of candidates
        H = self.ep.d2logZdMu2
        self._Hmat = np.ascontiguousarray(np.transpose(H, (1, 0, 2)).reshape(N, N * N))

    @property
    def pmin(self) -> np.ndarray:
        return self.ep.p

    def innovation(self, Xc: np.ndarray, delta: float | np.ndarray) -> np.ndarray:
        """``L`` (C, N): Cov(f_real(zb), y_i(x)) / sqrt(Var f_i(x) + sigma_i^2) for each candidate."""
        gp = self.gp
        Xc = np.asarray(Xc, dtype=float).reshape(-1, gp.dim)
        dc = np.broadcast_to(np.asarray(delta, dtype=float), (Xc.shape[0],))
        prior_cross = gp.kernel(self.zb, self.ones, Xc, dc)  # (N, C)
        prior_var = gp.kernel.diag(Xc, dc)
        var = prior_var + gp.noise_var(dc)
        if gp.n:
            Vx = gp.cross_factor(Xc, dc)
            prior_cross = prior_cross - self.Vz.T @ Vx
            var = var - np.einsum("ij,ij->j", Vx, Vx)
        var = np.maximum(var, gp.noise_var(dc) + 1e-12 * prior_var + 1e-300)
        return (prior_cross / np.sqrt(var)).T

    def dH_from_innovation(self, L: np.ndarray, chunk: int = 128) -> np.ndarray:
        """Expected entropy reduction ``H - E_w[H(p_min | y)]`` for innovations L (C, N).

        With ``a_k = g_k . L`` (g = dlogZ/dmu) and ``kap_k = L^T A_k L`` (A_k = -d2logZ/dmu2):

        - ``method="fixed_sites"`` (default): the EP ``log Z_k`` re-evaluated in closed form at the
          updated belief ``N(mu + L w, Sigma - L L^T)`` with the EP sites held fixed (a rank-one update
          of ``B_k = I + R_k^T Sigma R_k``), which simplifies to
          ``log Z_k' = log Z_k - 1/2 log(1 - kap) + (a w - a^2/2 - kap w^2/2) / (1 - kap)``;
        - ``method="taylor"``: the reference second-order expansion in the EP derivatives,
          ``log Z_k + a w - a^2/2 + kap/2 - kap w^2/2``.

        Both agree to second order in L; the closed form is the more accurate against exact re-runs.
        Each is renormalized over k per node w, and the entropies are averaged with the node weights.
        """
        L = np.atleast_2d(L)
        C, N = L.shape
        out = np.empty(C)
        W = self.W[None, :, None]
        W2 = W * W
        logZ, g = self.ep.logZ, self.ep.dlogZdMu
        lmb = self.lmb
        for s in range(0, C, chunk):
            Lc = L[s : s + chunk]
            a = Lc @ g.T  # (c, k)
            # L^T A_k L = -L^T H_k L, via one (c, N) x (N, N*N) product
            kap = -np.einsum("ckj,cj->ck", (Lc @ self._Hmat).reshape(-1, N, N), Lc)
            if self.method == "taylor":
                c0 = logZ[None, :] - 0.5 * a * a + 0.5 * kap
                c1, c2 = a, -0.5 * kap
            else:
                kap = np.clip(kap, 0.0, 1.0 - 1e-12)
                inv = 1.0 / (1.0 - kap)
                c0 = logZ[None, :] - 0.5 * np.log1p(-kap) - 0.5 * a * a * inv
                c1, c2 = a * inv, -0.5 * kap * inv
            lp = c0[:, None, :] + W * c1[:, None, :] + W2 * c2[:, None, :]  # (c, T, k)
            np.maximum(lp, -500.0, out=lp)
            m = lp.max(axis=2, keepdims=True)
            e = np.exp(lp - m)
            S = e.sum(axis=2)
            # H_new = -sum p (log p + lmb) with log p = lp - m - log S
            Hn = np.log(S) + m[:, :, 0] - np.einsum("ctk,ctk->ct", e, lp + lmb) / S
            out[s : s + chunk] = self.H - Hn @ self.W_weights
        return out

    def dH(self, Xc: np.ndarray, delta: float | np.ndarray) -> np.ndarray:
        """Expected entropy reduction for an observation at each candidate from source ``delta``."""
        return self.dH_from_innovation(self.innovation(Xc, delta))
