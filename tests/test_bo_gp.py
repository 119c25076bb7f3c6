"""Kernels and the multi-fidelity GP against scikit-learn and the explicit block-covariance formula."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, RationalQuadratic

from mfgait.bo import RQ, SE, ModelSpec, MultiFidelityGP
from mfgait.bo.kernels import Matern52, make_kernel


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def test_kernel_formulas_4_14_4_15() -> None:
    x, z = np.array([[0.3, -1.0]]), np.array([[1.1, 0.5]])
    ls, std, alpha = np.array([0.7, 2.0]), 1.7, 0.4
    r2 = np.sum(((x - z) / ls) ** 2)
    assert SE(ls, std)(x, z)[0, 0] == pytest.approx(std**2 * np.exp(-0.5 * r2), rel=1e-13)
    assert RQ(ls, std, alpha)(x, z)[0, 0] == pytest.approx(std**2 * (1 + r2 / (2 * alpha)) ** -alpha, rel=1e-13)


@pytest.mark.parametrize("source", [0, 1])
def test_rq_single_source_matches_sklearn(source: int) -> None:
    rng = np.random.default_rng(3)
    d, n = 3, 25
    X, Xs = rng.random((n, d)), rng.random((40, d))
    y = np.sin(6 * X).sum(1) + 0.1 * rng.standard_normal(n)
    ls, std, alpha, noise = 0.3, 1.3, 0.25, 0.05
    # single source: only sim data (k_sim) or only real data with a zero error kernel
    gp = MultiFidelityGP(RQ([ls] * d, std, alpha), RQ([ls] * d, 0.0, alpha), noise_sim=noise, noise_real=noise)
    gp.fit(X, np.full(n, source), y)
    m, v = gp.predict(Xs, np.full(len(Xs), source))
    _, c = gp.predict(Xs, np.full(len(Xs), source), full_cov=True)
    ker = ConstantKernel(std**2, "fixed") * RationalQuadratic(ls, alpha, "fixed", "fixed")
    sk = GaussianProcessRegressor(ker, alpha=noise**2, optimizer=None, normalize_y=False).fit(X, y)
    ms, ss = sk.predict(Xs, return_std=True)
    _, cs = sk.predict(Xs, return_cov=True)
    assert _rel(m, ms) < 1e-8
    assert _rel(v, ss**2) < 1e-8
    assert _rel(c, cs) < 1e-8


def test_se_anisotropic_matches_sklearn_rbf() -> None:
    rng = np.random.default_rng(4)
    X, Xs = rng.random((30, 4)), rng.random((20, 4))
    y = X @ np.array([1.0, -2.0, 0.5, 3.0]) + np.cos(5 * X[:, 0])
    ls, std, noise = np.array([0.2, 0.5, 1.0, 0.35]), 2.0, 0.1
    gp = MultiFidelityGP(SE(ls, std), SE(ls, 1.0), noise_sim=noise, noise_real=9.0).fit(X, np.zeros(30), y)
    m, v = gp.predict(Xs, np.zeros(20))
    sk = GaussianProcessRegressor(ConstantKernel(std**2, "fixed") * RBF(ls, "fixed"), alpha=noise**2, optimizer=None)
    ms, ss = sk.fit(X, y).predict(Xs, return_std=True)
    assert _rel(m, ms) < 1e-8
    assert _rel(v, ss**2) < 1e-8


def test_mf_posterior_equals_block_formula() -> None:
    rng = np.random.default_rng(5)
    d = 2
    Xs_tr, Xr_tr = rng.random((12, d)), rng.random((5, d))
    ys, yr = rng.standard_normal(12), rng.standard_normal(5) + 2.0
    ksim, kerr = RQ([0.3, 0.2], 1.5, 0.25), SE([0.4, 0.6], 0.8)
    mean_sim, mean_err, ns, nr = 0.7, -0.4, 0.05, 0.3
    gp = MultiFidelityGP(ksim, kerr, mean_sim, mean_err, noise_sim=ns, noise_real=nr)
    gp.fit(np.vstack([Xs_tr, Xr_tr]), np.r_[np.zeros(12), np.ones(5)], np.r_[ys, yr])
    T = rng.random((7, d))
    # explicit 2x2 block prior of (f_sim, f_real) at any inputs: Kss = ksim, Ksr = ksim, Krr = ksim + kerr
    A = [Xs_tr, Xr_tr, T, T]  # train sim, train real, test sim, test real
    src = ["s", "r", "s", "r"]

    def block(i: int, j: int) -> np.ndarray:
        K = ksim(A[i], A[j])
        return K + kerr(A[i], A[j]) if src[i] == "r" and src[j] == "r" else K

    P = np.block([[block(i, j) for j in range(4)] for i in range(4)])
    mr = mean_sim + mean_err
    mu = np.r_[np.full(12, mean_sim), np.full(5, mr), np.full(7, mean_sim), np.full(7, mr)]
    tr, te = np.arange(17), np.arange(17, 31)
    Ktt = P[np.ix_(tr, tr)] + np.diag(np.r_[np.full(12, ns**2), np.full(5, nr**2)])
    Kst = P[np.ix_(te, tr)]
    m_ref = mu[te] + Kst @ np.linalg.solve(Ktt, np.r_[ys, yr] - mu[tr])
    c_ref = P[np.ix_(te, te)] - Kst @ np.linalg.solve(Ktt, Kst.T)
    m, c = gp.predict(np.vstack([T, T]), np.r_[np.zeros(7), np.ones(7)], full_cov=True)
    assert _rel(m, m_ref) < 1e-9
    assert _rel(c, c_ref) < 1e-9
    # prior (no data): real mean is mean_sim + mean_err, real variance std_sim^2 + std_err^2
    gp0 = MultiFidelityGP(ksim, kerr, mean_sim, mean_err, noise_sim=ns, noise_real=nr)
    m0, v0 = gp0.predict(T[:2], np.ones(2))
    assert np.allclose(m0, mean_sim + mean_err) and np.allclose(v0, 1.5**2 + 0.8**2)


def test_robust_1000_points_duplicates_tiny_noise() -> None:
    rng = np.random.default_rng(6)
    X = rng.random((1000, 4))
    X[500:] = X[:500]  # every input twice
    delta = (rng.random(1000) < 0.5).astype(int)
    y = 50 + 10 * rng.standard_normal(1000)
    gp = ModelSpec(noise_sim=1e-6, noise_real=1e-6).build_gp(np.array([[0.0, 1.0]] * 4)).fit(X, delta, y)
    Q = np.vstack([X[:100], rng.random((100, 4))])
    for src in (0, 1):
        m, v = gp.predict(Q, np.full(200, src))
        assert np.all(np.isfinite(m)) and np.all(np.isfinite(v)) and np.all(v >= 0)
        m, c = gp.predict(Q, np.full(200, src), full_cov=True)
        assert np.all(np.isfinite(c)) and np.all(np.diag(c) >= 0)
    # at a real point observed twice, the posterior mean is close to the average of its two values
    i = int(np.flatnonzero((delta[:500] == 1) & (delta[500:] == 1))[0])
    m, _ = gp.predict(X[i : i + 1], np.ones(1))
    assert abs(m[0] - 0.5 * (y[i] + y[i + 500])) < 1e-2 * np.std(y)


def test_spec_thesis_defaults() -> None:
    spec = ModelSpec.from_thesis(10.0, 0.6)
    assert spec.std_sim == pytest.approx(6.0) and spec.std_err == pytest.approx(8.0)
    assert spec.alpha == 0.25
    ls = spec.resolved_lengthscales(np.array([[0.0, 4.0], [-1.0, 1.0]]))
    assert np.allclose(ls, [0.5, 0.25])
    assert ModelSpec.from_dict(spec.to_dict()) == spec


def test_matern52_against_scikit_learn() -> None:
    """Matern-5/2 (R&W eq. 4.17) equals scikit-learn's Matern(nu=2.5) with ARD lengthscales, Gram and cross."""
    rng = np.random.default_rng(3)
    A, B = rng.random((7, 3)), rng.random((5, 3))
    ls, std = np.array([0.3, 0.7, 1.4]), 1.7
    ref = ConstantKernel(std**2, "fixed") * Matern(length_scale=ls, length_scale_bounds="fixed", nu=2.5)
    k = make_kernel("matern52", ls, std)
    assert isinstance(k, Matern52)
    np.testing.assert_allclose(k(A, B), ref(A, B), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(k(A), ref(A), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(k.diag(A), np.full(7, std**2))
