"""p_min by EP against Monte Carlo and closed forms; EP derivatives against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

from mfgait.bo import RQ, MultiFidelityGP
from mfgait.bo.entropy_search import sample_representers
from mfgait.bo.pmin import joint_min, pmin_monte_carlo


def _posterior(n_rep: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    d = 2
    gp = MultiFidelityGP(RQ([0.2] * d, 1.0, 0.25), RQ([0.2] * d, 0.6, 0.25), noise_sim=0.05, noise_real=0.1)
    X = rng.random((12, d))
    delta = (np.arange(12) % 3 == 0).astype(int)
    gp.fit(X, delta, np.sin(6 * X[:, 0]) + np.cos(4 * X[:, 1]) + 0.3 * delta)
    zb, _ = sample_representers(gp, np.array([[0.0, 1.0]] * d), n_rep, rng)
    return gp.predict(zb, np.ones(n_rep), full_cov=True)


def test_two_points_exact() -> None:
    mu, S = np.array([0.3, -0.2]), np.array([[1.0, 0.4], [0.4, 0.5]])
    p0 = norm.cdf((mu[1] - mu[0]) / np.sqrt(S[0, 0] + S[1, 1] - 2 * S[0, 1]))
    jm = joint_min(mu, S)
    assert jm.p == pytest.approx([p0, 1 - p0], abs=1e-10)
    pmc = pmin_monte_carlo(mu, S, 200_000, np.random.default_rng(0))
    assert pmc == pytest.approx([p0, 1 - p0], abs=5e-3)


@pytest.mark.parametrize("n_rep,seed", [(30, 1), (50, 2)])
def test_ep_pmin_matches_brute_force_samples(n_rep: int, seed: int) -> None:
    mu, S = _posterior(n_rep, seed)
    p_ep = joint_min(mu, S).p
    p_mc = pmin_monte_carlo(mu, S, 100_000, np.random.default_rng(seed))
    assert np.isclose(p_ep.sum(), 1.0)
    tv = 0.5 * np.abs(p_ep - p_mc).sum()
    assert tv < 0.02, tv
    assert p_ep.max() > 2.0 / n_rep  # a non-trivial (peaked) belief, so the check has teeth


def test_ep_derivatives_match_finite_differences() -> None:
    mu, S = _posterior(8, 3)
    kw = dict(tol=1e-11, max_sweeps=400)
    jm = joint_min(mu, S, **kw)
    h = 1e-5
    for i in range(8):
        e = np.zeros(8)
        e[i] = h
        fd = (joint_min(mu + e, S, **kw).logZ - joint_min(mu - e, S, **kw).logZ) / (2 * h)
        assert np.allclose(fd, jm.dlogZdMu[:, i], rtol=1e-5, atol=1e-6)
        E = np.zeros((8, 8))
        E[i, (i + 3) % 8] = E[(i + 3) % 8, i] = h  # symmetric perturbation of one off-diagonal pair
        fd = (joint_min(mu, S + E, **kw).logZ - joint_min(mu, S - E, **kw).logZ) / (2 * h)
        G = jm.dlogZdSigma
        assert np.allclose(fd, 2 * G[:, i, (i + 3) % 8], rtol=1e-4, atol=1e-5)
    # normalized derivatives: logP = logZ - logsumexp(logZ)
    e = np.zeros(8)
    e[2] = h
    fd = (joint_min(mu + e, S, **kw).logP - joint_min(mu - e, S, **kw).logP) / (2 * h)
    assert np.allclose(fd, jm.dlogPdMu()[:, 2], rtol=1e-5, atol=1e-6)


def test_duplicated_point_is_continuous_with_near_duplicate() -> None:
    # f_0 and f_1 identical (zero-variance difference): the tie factor is 1/2, as for a near-duplicate
    mu = np.array([0.0, 0.0, 0.5])
    S = np.array([[1.0, 1.0, 0.3], [1.0, 1.0, 0.3], [0.3, 0.3, 1.0]])
    p_dup = joint_min(mu, S).p
    p_near = joint_min(mu, S + np.diag([1e-8, 1e-8, 0.0])).p
    assert np.allclose(p_dup, p_near, atol=1e-4)
    assert p_dup[0] == pytest.approx(p_dup[1])
    p_mc = pmin_monte_carlo(mu, S + 1e-9 * np.eye(3), 100_000, np.random.default_rng(0))
    assert 0.5 * np.abs(p_dup - p_mc).sum() < 0.05
