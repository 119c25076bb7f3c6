"""The fall classifier's lengthscale fit (mfgait.bo.fall_fit) against independent references: scikit-learn's
Laplace GPC (logit link, Bernoulli labels, one source, zero prior mean: its log marginal likelihood, its
gradient and its optimized lengthscale), central finite differences of the Laplace log marginal (probit,
binomial counts, both sources, SE and RQ), and the prior-mean safety argument; plus the config switch."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from mfgait.bo import ModelSpec, propose
from mfgait.bo.fall_fit import fit_lengthscales, log_marginal_and_grad, prior_bounds
from mfgait.bo.fall_fitting import fit_fall_model
from mfgait.bo.fall_model import FallData, FallGP, FallSpec


def _sklearn(X, labels, ls, std, optimize=False):
    from sklearn.gaussian_process import GaussianProcessClassifier
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    if optimize:
        kern = ConstantKernel(std**2, "fixed") * RBF(ls, (1e-2, 1e2))
        return GaussianProcessClassifier(kern, n_restarts_optimizer=4, random_state=0, max_iter_predict=200).fit(
            X, labels)
    kern = ConstantKernel(std**2, "fixed") * RBF(ls, "fixed")
    return GaussianProcessClassifier(kern, optimizer=None, max_iter_predict=200).fit(X, labels)


def _bernoulli_problem(seed=0, m=30):
    rng = np.random.default_rng(seed)
    X = rng.random((m, 2))
    labels = (X[:, 0] - 0.6 * X[:, 1] + 0.3 * rng.standard_normal(m) > 0.2).astype(int)
    return X, labels, FallData(X, np.zeros(m), labels, np.ones(m))


def test_log_marginal_and_its_gradient_match_sklearn():
    X, labels, data = _bernoulli_problem()
    ls, std = np.array([0.3, 0.6]), 1.4
    gp = FallGP(FallSpec(std_sim=std, link="logit", mean_sim=0.0), ls, tol=1e-14).fit(data)
    # sklearn's kernel with free lengthscales (theta = log lengthscales, the constant fixed), same values
    from sklearn.gaussian_process import GaussianProcessClassifier
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    ref = GaussianProcessClassifier(ConstantKernel(std**2, "fixed") * RBF(ls), optimizer=None,
                                    max_iter_predict=200).fit(X, labels)
    lml_ref, grad_ref = ref.log_marginal_likelihood(np.log(ls), eval_gradient=True)
    assert gp.log_marginal == pytest.approx(_sklearn(X, labels, ls, std).log_marginal_likelihood(), abs=1e-6)
    lml, grad = log_marginal_and_grad(gp)
    assert lml == pytest.approx(lml_ref, abs=1e-6)
    np.testing.assert_allclose(grad, grad_ref, rtol=1e-5, atol=1e-6)


def _fd_grad(spec, ls, data, h=1e-5):
    out = []
    for j in range(ls.size):
        e = np.zeros(ls.size)
        e[j] = h
        lp = FallGP(spec, ls * np.exp(e), tol=1e-14).fit(data).log_marginal
        lm = FallGP(spec, ls * np.exp(-e), tol=1e-14).fit(data).log_marginal
        out.append((lp - lm) / (2 * h))
    return np.array(out)


@pytest.mark.parametrize("link,kernel", [("probit", "se"), ("probit", "rq"), ("logit", "se"), ("logit", "rq"),
                                         ("probit", "matern52")])
def test_gradient_matches_finite_differences_with_counts_and_both_sources(link, kernel):
    rng = np.random.default_rng(5)
    m = 28
    X = rng.random((m, 3)) * [4.0, 2.0, 1.0]
    delta = (np.arange(m) % 4 == 0).astype(int)
    n = np.where(delta == 1, 1, 3)
    k = rng.binomial(n, ndtr(2.0 * (X[:, 0] - 2.5)))
    data = FallData(X, delta, k, n)
    spec = FallSpec(link=link, kernel=kernel)  # mean_sim -1.5: the mode is far from the prior mean
    ls = np.array([0.9, 0.4, 0.7])
    _, g = log_marginal_and_grad(FallGP(spec, ls, tol=1e-14).fit(data))
    np.testing.assert_allclose(g, _fd_grad(spec, ls, data), rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(g) > 1e-3)  # a non-trivial gradient (the check would pass on zeros otherwise)


def test_flat_prior_fit_finds_sklearn_optimized_lengthscales():
    rng = np.random.default_rng(2)
    m = 80
    X = rng.random((m, 2))
    labels = (np.sin(5 * X[:, 0]) + 0.2 * X[:, 1] + 0.5 * rng.standard_normal(m) > 0).astype(int)
    ref = _sklearn(X, labels, [0.5, 0.5], 1.0, optimize=True)
    ls_ref = ref.kernel_.k2.length_scale
    fit = fit_lengthscales(FallData(X, np.zeros(m), labels, np.ones(m)), FallSpec(link="logit", mean_sim=0.0),
                           np.array([0.5, 0.5]), prior_std=None, lower=1e-2, upper=1e2)
    assert fit.objective == pytest.approx(ref.log_marginal_likelihood_value_, abs=1e-4)
    # the first lengthscale is well determined; the second (a weak trend) is long for both
    assert fit.lengthscales[0] == pytest.approx(ls_ref[0], rel=0.02)
    assert fit.lengthscales[1] > 1.0 and ls_ref[1] > 1.0
    assert fit.objective > fit.objective_centre + 1.0


def test_fit_recovers_the_lengthscale_of_a_gp_classifier_prior_draw():
    """Labels from a latent drawn from the classifier's own prior (probit, counts of 3) with a known
    lengthscale: the flat-prior fit recovers it within 25%, from a start a factor 3 off either way."""
    rng = np.random.default_rng(11)
    m, true = 250, 0.15
    X = rng.random((m, 1))
    spec = FallSpec(mean_sim=0.0, std_sim=2.0)
    K = FallGP(spec, np.array([true])).kernel(X, np.zeros(m), X, np.zeros(m)) + 1e-9 * np.eye(m)
    g = np.linalg.cholesky(K) @ rng.standard_normal(m)
    n = np.full(m, 3)
    data = FallData(X, np.zeros(m), rng.binomial(n, ndtr(g)), n)
    for start in (true / 3, true * 3):
        fit = fit_lengthscales(data, spec, np.array([start]), prior_std=None, lower=0.01, upper=2.0)
        assert fit.lengthscales[0] == pytest.approx(true, rel=0.25), start


def test_prior_bounds_and_the_prior_pull():
    lo, hi = prior_bounds(np.array([0.5, 3.0]), np.array([4.0, 1.0]))
    np.testing.assert_allclose(lo, [0.5 * np.exp(-2), 3.0 * np.exp(-2)])
    np.testing.assert_allclose(hi, [0.5 * np.exp(2), 3.0])  # capped at 2 widths, never below the centre
    # with no data the fit stays at the centre; with data the prior keeps it closer than the flat fit
    X, labels, data = _bernoulli_problem(3)
    spec = FallSpec(link="logit", mean_sim=0.0)
    c = np.array([0.05, 0.05])
    assert np.array_equal(fit_lengthscales(FallData.empty(2), spec, c).lengthscales, c)
    flat = fit_lengthscales(data, spec, c, prior_std=None, lower=c * np.exp(-2), upper=c * np.exp(2))
    mapf = fit_lengthscales(data, spec, c)
    assert np.all(np.abs(np.log(mapf.lengthscales / c)) <= np.abs(np.log(flat.lengthscales / c)) + 1e-9)
    assert np.any(np.abs(np.log(mapf.lengthscales / c)) < np.abs(np.log(flat.lengthscales / c)) - 1e-3)


def test_fitted_classifier_never_calls_an_unexplored_point_safe():
    """Many fall-free simulations in one corner push the fitted lengthscales up (to the 2-widths cap): the
    safe set grows there, yet a point far from all data keeps the prior fall probability
    Phi(-1.5 / sqrt(1 + 1 + 0.25)) = 0.16 > 0.05, because the fit leaves the prior mean and stds alone."""
    rng = np.random.default_rng(4)
    m = 120
    X = rng.random((m, 2)) * 0.3
    data = FallData(X, np.zeros(m), np.zeros(m), np.full(m, 3))
    centre = np.array([0.1, 0.1])
    fixed = fit_fall_model(data, centre, FallSpec(), widths=np.ones(2))
    fitted = fit_fall_model(data, centre, FallSpec(fit=True), widths=np.ones(2))
    assert fixed.fall_fit is None and fitted.fall_fit is not None
    ls = fitted.fall_fit.lengthscales
    assert np.all(ls > 2 * centre) and np.all(ls <= 2.0 + 1e-12)  # longer, within the cap
    near = np.array([[0.5, 0.5]])
    assert fitted.p_fall(near, 1.0)[0] < fixed.p_fall(near, 1.0)[0]  # the fit extrapolates safety further
    prior = ndtr(-1.5 / np.sqrt(2.25))
    for far in ([[20.0, 20.0]], [[-15.0, 3.0]]):
        p = fitted.p_fall(np.array(far), 1.0)[0]
        assert p == pytest.approx(prior, abs=1e-6) and p > 0.05


def _toy_falls(seed=0, m=40):
    rng = np.random.default_rng(seed)
    X = rng.random((m, 2))
    fell = X[:, 0] > 0.7
    return X, fell, FallData(X, np.zeros(m), np.where(fell, 3, 0), np.full(m, 3))


def test_propose_with_the_option_stores_the_fit_and_uses_its_classifier():
    X, fell, falls = _toy_falls()
    bounds = np.array([[0.0, 1.0], [0.0, 1.0]])
    y = 0.1 + (X[~fell, 0] - 0.4) ** 2 + 0.1 * X[~fell, 1]
    d = np.zeros(int((~fell).sum()), int)
    spec = ModelSpec(lengthscales=[0.1, 0.1], std_sim=1.0, std_err=0.5, noise_sim=0.01, noise_real=0.02, fit=False)
    opts = {"transform": "log", "n_candidates": 64, "n_representers": 16, "n_local": 1, "n_w": 8}
    off = propose("mfes", bounds, {"sim": 1, "real": 3}, spec, X[~fell], d, y, np.random.default_rng(1), opts,
                  falls=falls)
    on = propose("mfes", bounds, {"sim": 1, "real": 3}, spec, X[~fell], d, y, np.random.default_rng(1),
                 {**opts, "fall_model": {"fit": True}}, falls=falls)
    assert "fit" not in off.info["fall_model"]
    fit = on.info["fall_model"]["fit"]
    assert fit["centre"] == [0.1, 0.1] and fit["lengthscales"] != fit["centre"]
    ref = FallGP(FallSpec(lengthscales=fit["lengthscales"]), np.zeros(2)).fit(falls)
    assert on.info["p_fall"] == pytest.approx(float(ref.p_fall(on.x[None], 1.0)[0]), rel=1e-9)


def test_fit_option_must_be_a_boolean():
    with pytest.raises(ValueError, match="fit must be true or false"):
        FallSpec.from_options({"fall_model": {"fit": "yes"}})
    assert FallSpec.from_options({"fall_model": {"fit": True}}).fit is True


def test_config_key_reaches_the_study_options(tmp_path):
    from mfgait.errors import ConfigError
    from mfgait.experiment.config import parse_config
    from mfgait.experiment.learn import study_options

    def cfg(**safety):
        data = {"experiment": {"name": "toy", "plane": "sagittal", "seed": 1},
                "parameters": {"FootAngleY.P": [0.0, 4.0], "FootAngleY.D": [0.0, 4.0]},
                "sim": {"trials": 3, "workers": 1}, "real": {"backend": "proxy"},
                "sources": {"sim": 1.0, "real": 3.0}, "safety": safety}
        return parse_config(data, tmp_path / "toy.toml")

    # the default fits the error latent only; without it, the options a study always had
    assert study_options(cfg(), "mfes")["fall_model"] == {"fit_err": True}
    assert "fall_model" not in study_options(cfg(fit_fall_error=False), "mfes")
    assert study_options(cfg(fit_fall_model=True), "mfes")["fall_model"] == {"fit": True, "fit_err": True}
    assert study_options(cfg(fit_fall_model=True, fit_fall_error=False), "mfes")["fall_model"] == {"fit": True}
    with pytest.raises(ConfigError, match=r"\[safety\] fit_fall_model") as e:
        cfg(fit_fall_model="on")
    assert "toy.toml" in str(e.value)


def test_the_study_views_reproduce_the_fitted_classifier(tmp_path):
    """The fit keeps no state across proposals, so ``Study.model_at`` (which rebuilds the models from the
    stored history and fitted_spec) predicts the p_fall each proposal stored."""
    from mfgait.study import Study

    names = ["a", "b"]
    st = Study.create(tmp_path / "f.db", {k: (0.0, 1.0) for k in names}, {"sim": 1.0, "real": 3.0}, method="mfes",
                      seed=2, options={"falls": "constraint", "transform": "log", "fall_model": {"fit": True},
                                       "n_candidates": 64, "n_representers": 16, "n_w": 8, "n_local": 1})
    for x in ([0.9, 0.9], [0.2, 0.3], [0.6, 0.5], [0.95, 0.7]):
        st.enqueue(dict(zip(names, x, strict=True)), "sim")
    while len(st.complete_trials()) < 10:
        t = st.ask()
        f = bool(t.x[0] + t.x[1] > 1.4)
        c = float(0.05 + 0.3 * (t.x[0] - 0.4) ** 2 + 0.2 * (t.x[1] - 0.5) ** 2)
        if t.source == "sim":
            st.tell(t, 1.0 if f else c, user_attrs={"falls": 3 if f else 0, "n_runs": 3})
        else:
            st.tell(t, 1.0 if f else c, user_attrs={"fell": f})
    props = [t for t in st.trials if t.origin == "proposed"]
    assert len(props) >= 5 and all("fit" in t.info["fall_model"] for t in props)
    for t in props:
        x = np.array([t.params[n] for n in names])
        assert st.model_at(t.number).p_fall(x)[0] == pytest.approx(t.info["p_fall"], rel=1e-9, abs=1e-12)
    st.close()


@pytest.mark.slow
def test_toy_study_with_the_fit_never_drops_the_robot(tmp_path):
    """tests/test_experiment_falls.py's fresh toy study (sim falls beyond |theta| > 3.2, the 'robot' beyond 3.0)
    with ``[safety] fit_fall_model = true``: every proposal fitted the classifier, no real query at a predicted
    P(fall) > 0.05 or beyond 3.0, no real fall, no unsafe or negative stored recommendation."""
    from mfgait.study import Study
    from toy_fall_study import learn_toy_fall_study

    summary = learn_toy_fall_study(tmp_path, max_real=10, safety={"fit_fall_model": True})
    s = Study.load(tmp_path / "toy.db")
    done = s.complete_trials()
    assert any(t.source == "sim" and t.user_attrs.get("falls") for t in done)
    proposed = [t for t in done if t.origin == "proposed"]
    assert proposed and all("fit" in t.info["fall_model"] for t in proposed)
    for t in proposed:
        if t.source == "real":
            assert t.info["p_fall"] <= 0.05 and np.linalg.norm(t.x) <= 3.0
        r = t.info.get("recommendation") or {}
        if r.get("x") is not None:
            assert r["p_fall"] <= 0.05 and r["mean"] > 0
    assert summary.real_falls == 0
    s.close()
