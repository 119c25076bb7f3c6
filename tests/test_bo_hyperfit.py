"""MAP hyperparameter fit (the default model): analytic gradient, recovery from GP-prior draws, sklearn's
log marginal likelihood, the data-scaled prior, warm starts and the refit cadence, the study's default."""

from __future__ import annotations

import contextlib
from dataclasses import replace

import numpy as np
import pytest

from mfgait.bo import SE, ModelSpec, MultiFidelityGP, propose
from mfgait.bo import hyperfit as hf
from mfgait.bo.hyperfit import data_prior, fit_map, lml_and_gradient, log_posterior, needs_refit

B2 = np.array([[0.0, 1.0], [0.0, 1.0]])


def _one_blas_thread():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover
        return contextlib.nullcontext()
    return threadpool_limits(1, "blas")


def _mf_data(seed: int, n: int = 40, d: int = 3):
    rng = np.random.default_rng(seed)
    X = rng.random((n, d))
    delta = (rng.random(n) < 0.4).astype(int)
    y = np.sin(3 * X).sum(1) + 0.3 * delta * X[:, 0] + 0.05 * rng.standard_normal(n)
    return X, delta, y


def _finite_difference(spec: ModelSpec, bounds, X, delta, y, h: float = 1e-6) -> np.ndarray:
    d = bounds.shape[0]
    theta = np.log(np.r_[spec.resolved_lengthscales(bounds), spec.std_sim, spec.std_err, spec.noise_sim,
                         spec.noise_real])
    out = []
    for i in range(theta.size):
        e = np.zeros_like(theta)
        e[i] = h
        up, dn = (hf._unpack(spec, theta + s * e, d, len(y)) for s in (1.0, -1.0))
        out.append((log_posterior(up, bounds, X, delta, y) - log_posterior(dn, bounds, X, delta, y)) / (2 * h))
    return np.array(out)


@pytest.mark.parametrize("kernel", ["se", "rq", "matern52"])
@pytest.mark.parametrize("sources", ["both", "sim-only", "real-only"])
def test_analytic_gradient_matches_finite_differences(kernel: str, sources: str) -> None:
    X, delta, y = _mf_data(0)
    delta = {"both": delta, "sim-only": np.zeros_like(delta), "real-only": np.ones_like(delta)}[sources]
    b = np.array([[0.0, 1.0]] * 3)
    spec = ModelSpec(kernel=kernel, lengthscales=[0.3, 0.5, 0.2], alpha=0.7, std_sim=1.2, std_err=0.4,
                     noise_sim=0.05, noise_real=0.1, mean_sim=0.3, mean_err=0.1, fit=False)
    lml, grad = lml_and_gradient(spec, b, X, delta, y)
    assert lml == pytest.approx(log_posterior(spec, b, X, delta, y), rel=1e-12, abs=1e-10)
    fd = _finite_difference(spec, b, X, delta, y)
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6)
    if sources == "sim-only":  # the error part and the real noise are not seen: exactly zero
        assert grad[4] == 0.0 and grad[6] == 0.0


def test_gradient_with_the_noise_floor_active() -> None:
    # (near) zero noise: the Gram diagonal uses the floor 1e-8 * mean prior variance, which depends on the stds
    X, delta, y = _mf_data(1, n=25, d=2)
    spec = ModelSpec(kernel="se", lengthscales=[0.4, 0.6], std_sim=1.0, std_err=0.5, noise_sim=1e-7,
                     noise_real=0.2, fit=False)
    lml, grad = lml_and_gradient(spec, B2, X, delta, y)
    fd = _finite_difference(spec, B2, X, delta, y, h=1e-5)
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-4)
    assert grad[4] == 0.0  # the floored sim noise has no effect


def _draw_mf_prior(true: ModelSpec, seed: int, n: int = 200):
    rng = np.random.default_rng(seed)
    X = rng.random((n, 2))
    delta = (rng.random(n) < 0.4).astype(int)
    gp = true.build_gp(B2)
    K = gp.kernel(X, delta, X, delta) + np.diag(gp.noise_var(delta))
    y = true.mean_sim + delta * true.mean_err + np.linalg.cholesky(K) @ rng.standard_normal(n)
    return X, delta, y


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_map_fit_recovers_the_hyperparameters_of_gp_prior_draws(seed: int) -> None:
    """200 points in 2-D drawn from the MF GP prior (40% real). Tolerances, in log units: ARD lengthscales
    and noises within 0.3 (a factor 1.35), signal stds within 0.5 (a factor 1.65; a 2-D unit box holds
    only a few lengthscales, so the signal variance is the least identified). Measured on seeds 0-5:
    at most 0.17 and 0.35."""
    true = ModelSpec(kernel="se", lengthscales=[0.15, 0.4], std_sim=1.0, std_err=0.5, noise_sim=0.05,
                     noise_real=0.1, mean_sim=2.0, mean_err=0.5, fit=False)
    X, delta, y = _draw_mf_prior(true, seed)
    with _one_blas_thread():
        f = fit_map(ModelSpec(kernel="se"), B2, X, delta, y)  # the default data prior, no hint of the truth
    err = np.log(np.r_[f.lengthscales, f.noise_sim, f.noise_real] / np.r_[true.lengthscales, 0.05, 0.1])
    assert np.max(np.abs(err)) < 0.3, err
    err_s = np.log(np.r_[f.std_sim, f.std_err] / np.r_[1.0, 0.5])
    assert np.max(np.abs(err_s)) < 0.5, err_s
    assert f.fit is False and f.fitted_on == 200 and f.fit_start is None


def test_fitted_lml_matches_scikit_learn_single_source() -> None:
    """Simulations only (delta = 0): k = s^2 SE_ARD + noise^2, so sklearn's GPR with ConstantKernel * RBF
    (ARD) + WhiteKernel is the same model. Its log marginal likelihood (and gradient) at our MAP values must
    match ours, and with a flat prior (prior std 1e3 log units) our MAP is sklearn's ML optimum."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    true = ModelSpec(kernel="se", lengthscales=[0.2, 0.5], std_sim=1.5, std_err=0.5, noise_sim=0.1,
                     noise_real=0.1, mean_sim=0.0, fit=False)
    X, _, y = _draw_mf_prior(true, 7, n=120)
    delta = np.zeros(len(y), dtype=int)
    with _one_blas_thread():
        f = fit_map(ModelSpec(kernel="se"), B2, X, delta, y, prior_log_std=1e3, box=8.0)
    ours = f.build_gp(B2).fit(X, delta, y).log_marginal_likelihood()
    kern = ConstantKernel(f.std_sim**2, "fixed") * RBF(f.lengthscales, "fixed") + WhiteKernel(f.noise_sim**2, "fixed")
    gpr = GaussianProcessRegressor(kern, optimizer=None).fit(X, y - f.mean_sim)
    assert ours == pytest.approx(gpr.log_marginal_likelihood_value_, rel=1e-10)
    free = ConstantKernel(1.0, (1e-4, 1e4)) * RBF([0.3, 0.3], (1e-3, 1e2)) + WhiteKernel(0.01, (1e-8, 1e1))
    sk = GaussianProcessRegressor(free, n_restarts_optimizer=3, random_state=0).fit(X, y - f.mean_sim)
    assert ours >= sk.log_marginal_likelihood_value_ - 1e-3  # our MAP (flat prior) is at least sklearn's ML
    assert ours == pytest.approx(sk.log_marginal_likelihood_value_, abs=1e-2)
    k_ = sk.kernel_
    np.testing.assert_allclose(f.lengthscales, k_.k1.k2.length_scale, rtol=0.02)
    assert f.noise_sim == pytest.approx(np.sqrt(k_.k2.noise_level), rel=0.02)
    # our gradient against sklearn's (its theta: log variance, log lengthscales, log noise variance)
    theta_sk = np.log([f.std_sim**2, *f.lengthscales, f.noise_sim**2])
    lml_sk, g_sk = sk.log_marginal_likelihood(theta_sk, eval_gradient=True)
    assert lml_sk == pytest.approx(ours, rel=1e-10)
    _, g = lml_and_gradient(f, B2, X, delta, y)
    np.testing.assert_allclose([g[2], g[0], g[1], g[4]], [2 * g_sk[0], g_sk[1], g_sk[2], 2 * g_sk[3]], atol=1e-6)


def test_data_prior_is_scaled_by_the_history() -> None:
    rng = np.random.default_rng(3)
    X = rng.random((30, 2))
    delta = (np.arange(30) % 3 == 0).astype(int)
    base = 100.0 + 20.0 * np.sin(4 * X[:, 0]) + 5.0 * X[:, 1]
    y = base + delta * (7.0 + 2.0 * X[:, 1])
    c = data_prior(ModelSpec(), B2, X, delta, y)
    sim = delta == 0
    assert c.mean_sim == pytest.approx(np.mean(y[sim])) and c.std_sim == pytest.approx(np.std(y[sim], ddof=1))
    assert c.mean_err == pytest.approx(7.0 + 2.0 * np.mean(X[delta == 1, 1]), abs=1.5)  # real minus predicted sim
    assert 0.05 * c.std_sim <= c.std_err < 0.5 * c.std_sim
    assert c.noise_sim == pytest.approx(0.1 * c.std_sim)
    assert c.noise_real == pytest.approx(0.1 * np.hypot(c.std_sim, c.std_err))
    assert c.lengthscales == pytest.approx([0.25, 0.25])
    # a scaled history gives the scaled centre (units do not matter)
    c2 = data_prior(ModelSpec(), B2, X, delta, 1e-3 * y)
    assert c2.std_sim == pytest.approx(1e-3 * c.std_sim) and c2.mean_err == pytest.approx(1e-3 * c.mean_err)
    # given lengthscales are the centre; the "spec" prior is the spec itself
    assert data_prior(ModelSpec(lengthscales=[0.1, 0.2]), B2, X, delta, y).lengthscales == [0.1, 0.2]
    own = ModelSpec(prior="spec", std_sim=3.0)
    assert hf.prior_centre(own, B2, X, delta, y) is own


def test_map_fit_beats_the_prior_centre_and_scales_with_the_data() -> None:
    X, delta, y = _mf_data(2, n=60, d=2)
    f = fit_map(ModelSpec(), B2, X, delta, y)
    c = data_prior(ModelSpec(), B2, X, delta, y)
    assert log_posterior(f, B2, X, delta, y) > log_posterior(replace(c, fit=False), B2, X, delta, y) + 5
    f2 = fit_map(ModelSpec(), B2, X, delta, 1000.0 * y + 5.0)
    assert f2.std_sim == pytest.approx(1000.0 * f.std_sim, rel=1e-3)
    assert f2.lengthscales == pytest.approx(f.lengthscales, rel=1e-3)


def test_warm_start_reaches_the_cold_optimum_and_cadence() -> None:
    X, delta, y = _mf_data(4, n=50, d=2)
    cold = fit_map(ModelSpec(), B2, X, delta, y)
    # warm start from a fit on the first 45 points: the same optimum on all 50
    first = fit_map(ModelSpec(), B2, X[:45], delta[:45], y[:45])
    warm = fit_map(replace(ModelSpec(), fit_start=first.to_dict()), B2, X, delta, y)
    assert warm.fitted_on == 50
    np.testing.assert_allclose(np.log(warm.lengthscales), np.log(cold.lengthscales), atol=1e-3)
    assert log_posterior(warm, B2, X, delta, y) == pytest.approx(log_posterior(cold, B2, X, delta, y), abs=1e-4)
    # cadence: always up to REFIT_ALWAYS_UNTIL, then after REFIT_GROWTH growth
    m = hf.REFIT_ALWAYS_UNTIL
    assert needs_refit(None, 10) and needs_refit(replace(first, fitted_on=m), m)
    big = replace(first, fitted_on=1000)
    assert not needs_refit(big, 1001) and not needs_refit(big, 1049) and needs_refit(big, 1050)
    assert needs_refit(big, 999)  # fewer points than the fit saw: another history
    # a reused fit is returned as it was (fitted_on stays 1000): no optimization at all
    n = 1010
    rng = np.random.default_rng(0)
    Xb = rng.random((n, 2))
    again = fit_map(replace(ModelSpec(), fit_start=big.to_dict()), B2, Xb, np.zeros(n), np.zeros(n))
    assert again.fitted_on == 1000 and again.lengthscales == big.lengthscales
    # an unusable warm start (other dimension or kernel) falls back to a cold fit
    other = replace(first, lengthscales=[0.1, 0.2, 0.3])
    assert fit_map(replace(ModelSpec(), fit_start=other.to_dict()), B2, X, delta, y).lengthscales == pytest.approx(
        cold.lengthscales, rel=1e-3)


def test_fitted_with_few_points_is_the_data_centre() -> None:
    X = np.array([[0.2, 0.3], [0.7, 0.1]])
    y = np.array([5.0, 9.0])
    f = hf.fitted(ModelSpec(), B2, X, np.zeros(2), y)
    assert f.fit is False and f.mean_sim == pytest.approx(7.0) and f.std_sim == pytest.approx(np.std(y, ddof=1))
    assert hf.fitted(ModelSpec(), B2, np.zeros((0, 2)), np.zeros(0), np.zeros(0)).fit is False


def test_old_map_fit_from_a_poor_start_still_moves_towards_the_truth() -> None:
    rng = np.random.default_rng(0)
    n = 80
    X = rng.random((n, 1))
    true_ls, true_std, true_noise = 0.3, 1.0, 0.1
    K = SE([true_ls], true_std)(X) + true_noise**2 * np.eye(n)
    y = np.linalg.cholesky(K) @ rng.standard_normal(n)
    bounds = np.array([[0.0, 1.0]])
    start = ModelSpec(kernel="se", lengthscales=[0.05], std_sim=1.0, std_err=0.5, noise_sim=0.5, noise_real=0.5,
                      prior="spec")
    delta = np.zeros(n, dtype=int)
    fitted = fit_map(start, bounds, X, delta, y)
    assert abs(np.log(fitted.lengthscales[0] / true_ls)) < abs(np.log(0.05 / true_ls)) / 2
    assert abs(np.log(fitted.noise_sim / true_noise)) < 0.5
    assert log_posterior(fitted, bounds, X, delta, y) > log_posterior(start, bounds, X, delta, y) + 10
    assert fitted.fit is False


def test_propose_with_fit_reports_fitted_spec() -> None:
    rng = np.random.default_rng(1)
    X = rng.random((12, 2))
    delta = (np.arange(12) % 2).astype(int)
    y = np.sin(4 * X[:, 0]) + X[:, 1] + 0.2 * delta
    spec = ModelSpec(lengthscales=[0.3, 0.3], std_sim=1.0, std_err=0.3, noise_sim=0.05, noise_real=0.05, fit=True)
    opts = {"n_representers": 20, "n_candidates": 128, "n_local": 1}
    p = propose("mfes", B2, {"sim": 1, "real": 3}, spec, X, delta, y, np.random.default_rng(0), opts)
    fs = ModelSpec.from_dict(p.info["fitted_spec"])
    assert fs.lengthscales != spec.lengthscales and fs.fitted_on == 12
    assert isinstance(fs.build_gp(B2), MultiFidelityGP)


def test_study_default_model_fits_warm_starts_and_recommends_with_the_fit(tmp_path, monkeypatch) -> None:
    from mfgait.study import Study

    starts = []
    real_fit = hf.fit_map
    monkeypatch.setattr(hf, "fit_map", lambda spec, *a, **k: starts.append(spec.fit_start) or real_fit(spec, *a, **k))
    s = Study.create(tmp_path / "fit.db", {"x": (0.0, 1.0)}, {"sim": 1.0, "real": 3.0}, method="mfes", seed=3,
                     options={"n_representers": 20, "n_candidates": 128, "n_local": 1})
    assert s.model.fit is True and s.model.prior == "data"  # no model given: the data-scaled MAP fit
    for i, x in enumerate([0.1, 0.4, 0.7, 0.9]):
        s.enqueue({"x": x}, "real" if i % 2 else "sim")
        t = s.ask()
        s.tell(t, float(100 + 10 * np.sin(5 * x) + (i % 2)))
    t = s.ask()
    assert len(starts) == 1 and starts[0] is None  # one MAP fit per proposal, the first one cold
    fitted = ModelSpec.from_dict(t.info["fitted_spec"])
    assert fitted.fit is False and fitted.fitted_on == 4 and 1.0 < fitted.std_sim < 100.0  # the data's scale
    s.tell(t, 105.0)
    t2 = s.ask()
    assert len(starts) == 2 and starts[1] == t.info["fitted_spec"]  # warm start from the previous proposal
    rec = t2.info["recommendation"]
    again = s.recommend()  # warm-started at the proposal's optimum: the same hyperparameters, the same answer
    np.testing.assert_allclose(rec["x"], again["x"], atol=1e-5)
    assert rec["mean"] == pytest.approx(again["mean"], abs=1e-5)
    assert s.fitted_model().to_dict() == t2.info["fitted_spec"]
    s.close()
    # a fixed model stays fixed
    s = Study.create(tmp_path / "fixed.db", {"x": (0.0, 1.0)}, {"real": 1.0}, method="es",
                     model=ModelSpec(fit=False), seed=0, options={"n_representers": 10, "n_candidates": 64})
    s.tell(s.ask({"x": 0.5}), 1.0)
    assert "fitted_spec" not in s.ask().info and s.fitted_model() == s.model
    s.close()


def test_lengthscales_stay_within_two_box_widths() -> None:
    # a linear function: the likelihood wants ever longer lengthscales; the fit stops at 2 widths
    rng = np.random.default_rng(5)
    b = np.array([[0.0, 4.0], [0.0, 2.0]])
    X = b[:, 0] + rng.random((40, 2)) * (b[:, 1] - b[:, 0])
    y = 3.0 * X[:, 0] - X[:, 1]
    f = fit_map(ModelSpec(kernel="rq"), b, X, np.zeros(40, dtype=int), y)
    assert np.all(np.asarray(f.lengthscales) <= hf.LS_MAX_WIDTHS * (b[:, 1] - b[:, 0]) * (1 + 1e-9))
    assert np.asarray(f.lengthscales) == pytest.approx(hf.LS_MAX_WIDTHS * (b[:, 1] - b[:, 0]), rel=1e-6)


def _sklearn_lml(kernel: str, f: ModelSpec, X: np.ndarray, y: np.ndarray) -> float:
    """Single-fidelity log marginal likelihood of a fitted spec by scikit-learn (the oracle)."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Matern, RationalQuadratic, WhiteKernel

    ls = np.asarray(f.lengthscales)
    if kernel == "se":
        base = RBF(ls, "fixed")
    elif kernel == "matern52":
        base = Matern(ls, "fixed", nu=2.5)
    else:  # sklearn's RQ is isotropic: the oracle is used with equal lengthscales only
        assert np.allclose(ls, ls[0])
        base = RationalQuadratic(float(ls[0]), f.alpha, "fixed", "fixed")
    k = ConstantKernel(f.std_sim**2, "fixed") * base + WhiteKernel(f.noise_sim**2, "fixed")
    gp = GaussianProcessRegressor(k, alpha=1e-12, optimizer=None, normalize_y=False).fit(X, y - f.mean_sim)
    return float(gp.log_marginal_likelihood_value_)


def test_auto_kernel_picks_the_highest_log_posterior() -> None:
    """kernel="auto": every candidate is fitted; the result is the candidate with the highest MAP log posterior,
    and each recorded value is scikit-learn's log marginal likelihood at that candidate's MAP plus the
    log-normal hyperprior (checked for SE and Matern-5/2, whose ARD forms sklearn has)."""
    rng = np.random.default_rng(3)
    X = rng.random((30, 2))
    y = np.sin(4 * X[:, 0]) + 0.5 * np.cos(3 * X[:, 1])
    delta = np.zeros(30)
    f = fit_map(ModelSpec(), B2, X, delta, y)
    assert set(f.evidence) == {"rq", "se", "matern52"}
    assert f.kernel == max(f.evidence, key=f.evidence.get)
    for k in ("se", "matern52"):
        one = fit_map(ModelSpec(kernel=k), B2, X, delta, y)
        centre = hf._pack(hf.prior_centre(ModelSpec(kernel=k), B2, X, delta, y), B2)
        log_prior = -0.5 * float(np.sum((hf._pack(one, B2) - centre) ** 2))  # prior_log_std = 1
        assert f.evidence[k] == pytest.approx(_sklearn_lml(k, one, X, y) + log_prior, abs=1e-3)
    assert f.kernel == "se"  # a smooth function: the SE kernel is far more probable


def test_auto_kernel_on_rough_data_is_not_se() -> None:
    """A path with kinks (|x - c| terms): the SE kernel's evidence is not the highest."""
    rng = np.random.default_rng(4)
    X = rng.random((40, 2))
    y = np.abs(X[:, 0] - 0.3) + np.abs(X[:, 1] - 0.6) + 0.5 * np.abs(X[:, 0] - 0.7)
    f = fit_map(ModelSpec(), B2, X, np.zeros(40), y)
    assert f.kernel != "se", f.evidence


def test_auto_kernel_warm_start_and_unfitted() -> None:
    """A warm start of any candidate kernel is accepted (and reused below the refit cadence); an unfitted auto
    spec is the thesis's RQ."""
    rng = np.random.default_rng(5)
    X = rng.random((20, 2))
    y = np.sin(4 * X[:, 0]) + X[:, 1]
    first = fit_map(ModelSpec(), B2, X, np.zeros(20), y)
    assert first.kernel in ("rq", "se", "matern52") and first.fitted_on == 20
    again = fit_map(replace(ModelSpec(), fit_start=first.to_dict()), B2, X, np.zeros(20), y)
    assert again.kernel == first.kernel
    assert again.evidence[first.kernel] >= first.evidence[first.kernel] - 1e-6
    assert ModelSpec(fit=False).resolved_kernel() == "rq"
    gp = ModelSpec(fit=False).build_gp(B2)
    assert type(gp.kernel.kernel_sim).__name__ == type(ModelSpec(kernel="rq").build_gp(B2).kernel.kernel_sim).__name__
