"""The simulation's weight rho (f_real = rho f_sim + eps, Kennedy and O'Hagan 2000) and the choice between the
shared and the independent model (mfgait.bo.sim_coupling), against explicit formulas, finite differences,
brute-force leave-one-out refits and draws with a known weight."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mfgait.bo import ModelSpec
from mfgait.bo.hyperfit import _pack, fit_map, lml_and_gradient
from mfgait.bo.kernels import make_kernel
from mfgait.bo.methods import Models, MultiFidelityES, Problem
from mfgait.bo.sim_coupling import choose_coupling, loo_log_density

B = np.array([[0.0, 1.0], [0.0, 2.0]])


def _data(n=30, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (n, 2)) * [1.0, 2.0]
    delta = (rng.random(n) < 0.3).astype(float)
    return X, delta, rng.normal(size=n)


def _spec(**kw):
    base = dict(kernel="se", lengthscales=[0.3, 0.5], std_sim=1.2, std_err=0.4, noise_sim=0.1, noise_real=0.2,
                mean_sim=0.1, mean_err=0.3, fit=False)
    return ModelSpec(**{**base, **kw})


def test_kernel_with_rho_is_the_autoregressive_covariance():
    X, delta, _ = _data(12)
    spec = _spec(rho=0.6, lengthscales_err=[0.8, 0.4])
    K = spec.build_gp(B).kernel(X, delta, X, delta)
    ks = make_kernel("se", [0.3, 0.5], 1.2, 0.25)(X, X)
    ke = make_kernel("se", [0.8, 0.4], 0.4, 0.25)(X, X)
    a = np.where(delta == 1, 0.6, 1.0)
    np.testing.assert_allclose(K, np.outer(a, a) * ks + np.outer(delta, delta) * ke, rtol=1e-12)
    gp = spec.build_gp(B)
    np.testing.assert_allclose(gp.kernel.diag(X, delta), np.diag(K), rtol=1e-12)
    np.testing.assert_allclose(gp.prior_mean(delta), np.where(delta == 1, 0.6 * 0.1 + 0.3, 0.1))


def test_with_rho_zero_the_real_posterior_ignores_the_simulations():
    X, delta, y = _data(40)
    spec = _spec(rho=0.0)
    real = delta == 1
    P = np.random.default_rng(1).uniform(0, 1, (15, 2)) * [1.0, 2.0]
    m_all, v_all = spec.build_gp(B).fit(X, delta, y).predict(P, np.ones(15))
    m_r, v_r = spec.build_gp(B).fit(X[real], delta[real], y[real]).predict(P, np.ones(15))
    np.testing.assert_allclose(m_all, m_r, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(v_all, v_r, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("kernel", ["se", "matern52", "rq"])
@pytest.mark.parametrize("rho", [0.0, 0.7, 1.0, 1.8])
def test_gradient_in_rho_and_the_log_parameters_matches_finite_differences(kernel, rho):
    X, delta, y = _data()
    spec = _spec(kernel=kernel, rho=rho)
    lml, g = lml_and_gradient(spec, B, X, delta, y, with_rho=True)
    assert lml == pytest.approx(spec.build_gp(B).fit(X, delta, y).log_marginal_likelihood(), rel=1e-10)
    theta = _pack(spec, B, True)

    def at(t):  # the fit holds the real prior mean rho mean_sim + mean_err fixed while rho moves
        e = np.exp(t[:6])
        s = replace(spec, lengthscales=e[:2].tolist(), std_sim=e[2], std_err=e[3], noise_sim=e[4],
                    noise_real=e[5], rho=max(t[6], 0.0), mean_err=spec.mean_err + (spec.rho - max(t[6], 0.0))
                    * spec.mean_sim)
        return lml_and_gradient(s, B, X, delta, y, with_rho=True)[0]

    h = 1e-6
    for i in range(theta.size):
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        if i == 6 and rho == 0.0:  # one-sided at the bound
            num = (at(tp) - at(theta)) / h
            assert g[i] == pytest.approx(num, rel=1e-3, abs=1e-3)
            continue
        assert g[i] == pytest.approx((at(tp) - at(tm)) / (2 * h), rel=1e-5, abs=1e-6)


def test_leave_one_out_density_is_the_refit_without_the_point():
    X, delta, y = _data(25)
    spec = _spec(rho=0.8)
    gp = spec.build_gp(B).fit(X, delta, y)
    rows = np.flatnonzero(delta == 1)
    got = loo_log_density(gp, rows)
    for k, i in enumerate(rows):
        keep = np.arange(len(y)) != i
        m, v = spec.build_gp(B).fit(X[keep], delta[keep], y[keep]).predict(X[i:i + 1], delta[i:i + 1],
                                                                            include_noise=True)
        ref = -0.5 * (np.log(2 * np.pi * v[0]) + (y[i] - m[0]) ** 2 / v[0])
        assert got[k] == pytest.approx(ref, rel=1e-8)


def _draws(rho_true, seed, n_sim=40, n_real=15, eps_std=0.15):
    """A simulation drawn from a GP and a real cost rho_true * sim + a small independent error."""
    rng = np.random.default_rng(seed)
    Xs = rng.uniform(0, 1, (n_sim, 2)) * [1.0, 2.0]
    Xr = rng.uniform(0, 1, (n_real, 2)) * [1.0, 2.0]
    X = np.vstack([Xs, Xr])
    k = make_kernel("se", [0.4, 0.8], 1.0, 0.25)
    f = rng.multivariate_normal(np.zeros(len(X)), k(X, X) + 1e-9 * np.eye(len(X)))
    ke = make_kernel("se", [0.4, 0.8], eps_std, 0.25)
    e = rng.multivariate_normal(np.zeros(n_real), ke(Xr, Xr) + 1e-9 * np.eye(n_real))
    y = np.r_[f[:n_sim] + 0.01 * rng.standard_normal(n_sim), rho_true * f[n_sim:] + e]
    delta = np.r_[np.zeros(n_sim), np.ones(n_real)]
    return X, delta, y


@pytest.mark.parametrize("rho_true", [0.5, 1.0, 2.0])
def test_the_fit_recovers_a_known_weight(rho_true):
    fits = [fit_map(ModelSpec(kernel="se", coupling="fitted"), B, *_draws(rho_true, seed)).rho for seed in range(4)]
    assert np.median(fits) == pytest.approx(rho_true, abs=0.25 * max(rho_true, 1.0))


def test_an_unrelated_simulation_is_fitted_a_small_weight_or_the_independent_model():
    rng = np.random.default_rng(5)
    X, delta, y = _draws(1.0, 3)
    real = delta == 1
    y = y.copy()
    y[real] = rng.permutation(y[real])  # the real values no longer follow the simulation
    shared = fit_map(ModelSpec(kernel="se", coupling="fitted"), B, X, delta, y)
    alone = fit_map(ModelSpec(kernel="se", coupling="fitted"), B, X[real], delta[real], y[real])
    out = choose_coupling(shared, alone, B, X, delta, y)
    assert shared.rho < 0.5 or out.coupling_evidence["chosen"] == "independent"
    assert out.coupling_evidence["n_real"] == int(real.sum())


def test_the_default_is_the_thesis_coupling_with_rho_one():
    X, delta, y = _draws(2.0, 0)
    assert ModelSpec().coupling == "shared"
    fit = fit_map(ModelSpec(kernel="se"), B, X, delta, y)
    assert fit.rho == 1.0 and fit.coupling_evidence is None


def test_mfes_buys_no_simulation_under_the_independent_model():
    X, delta, y = _draws(1.0, 1, n_sim=20, n_real=6)
    spec = _spec(rho=0.0, lengthscales_err=[0.5, 0.9])
    pb = Problem(B, {"sim": 1.0, "real": 3.0}, spec, X, delta, y, np.random.default_rng(0), None, spec)
    prop = MultiFidelityES({"n_candidates": 64, "n_representers": 16, "n_w": 8, "n_local": 1}).propose(pb)
    assert prop.source == "real" and "independent model" in prop.info["source_rule"]["why"]
    assert Models(pb).spec.rho == 0.0
