"""The fit of the fall classifier's sim-to-real error latent (mfgait.bo.fall_error_fit) against independent
references: central finite differences of the Laplace log marginal (amplitude and lengthscales, SE, RQ,
Matern, probit and logit), the exact marginal likelihood by 2-D Gauss-Hermite quadrature of draws with a known
amplitude (independent sites), and the behaviour it is for: after a real fall where the simulation walks,
the predicted real fall risk nearby rises, and on held-out real trials the fitted model is calibrated where
the fixed one under-predicts."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import log_ndtr, ndtr

from mfgait.bo.fall_calibration import upper_tail
from mfgait.bo.fall_error_fit import SPAN, fit_error_latent, log_marginal_and_grad_error
from mfgait.bo.fall_fitting import fit_fall_model
from mfgait.bo.fall_model import FallData, FallGP, FallSpec


def _fd_grad(spec, ls, data, h=1e-5):
    s0, le = spec.std_err, np.asarray(spec.lengthscales_err, dtype=float)
    out = []
    for j in range(le.size + 1):
        vals = []
        for sgn in (1, -1):
            e = np.zeros(le.size + 1)
            e[j] = sgn * h
            sp = FallSpec(**{**spec.to_dict(), "std_err": s0 * np.exp(e[0]),
                             "lengthscales_err": (le * np.exp(e[1:])).tolist()})
            vals.append(FallGP(sp, ls, tol=1e-14).fit(data).log_marginal)
        out.append((vals[0] - vals[1]) / (2 * h))
    return np.array(out)


@pytest.mark.parametrize("link,kernel", [("probit", "se"), ("probit", "rq"), ("logit", "se"),
                                         ("probit", "matern52")])
def test_gradient_matches_finite_differences(link, kernel):
    rng = np.random.default_rng(5)
    m = 30
    X = rng.random((m, 2)) * [2.0, 1.0]
    delta = (np.arange(m) % 3 == 0).astype(int)
    n = np.where(delta == 1, 1, 3)
    # the robot falls on the right where the simulation does not: the error latent has work to do
    p = ndtr(np.where(delta == 1, 3.0 * (X[:, 0] - 1.2), -1.0))
    data = FallData(X, delta, rng.binomial(n, p), n)
    spec = FallSpec(link=link, kernel=kernel, std_err=0.8, lengthscales_err=[0.6, 0.3])
    ls = np.array([0.5, 0.4])
    _, g = log_marginal_and_grad_error(FallGP(spec, ls, tol=1e-14).fit(data))
    np.testing.assert_allclose(g, _fd_grad(spec, ls, data), rtol=1e-5, atol=1e-6)
    assert np.all(np.abs(g) > 1e-3)


def test_without_real_data_the_fit_is_the_centre_and_evaluates_nothing():
    X = np.linspace(0, 1, 6)[:, None]
    data = FallData(X, np.zeros(6), np.zeros(6), np.full(6, 3))
    fit = fit_error_latent(data, FallSpec(), np.array([0.3]))
    assert fit.std_err == 0.5 and fit.evaluations == 0 and fit.n_real == 0
    np.testing.assert_array_equal(fit.lengthscales_err, [0.3])


# --- the amplitude against the exact marginal likelihood of draws with a known amplitude -------------------------

_SPEC = FallSpec()


def _draws(s_true, M, ns, nr, seed, spec=_SPEC):
    """M independent sites (1 apart, lengthscale 0.01): a simulated batch of ns and nr real trials at each,
    the sim latent drawn from the prior, the error latent from N(0, s_true^2)."""
    rng = np.random.default_rng(seed)
    a = spec.mean_sim + spec.std_sim * rng.standard_normal(M)
    b = s_true * rng.standard_normal(M)
    ks, kr = rng.binomial(ns, ndtr(a)), rng.binomial(nr, ndtr(a + b))
    X = np.arange(M, dtype=float)[:, None]
    data = FallData(np.vstack([X, X]), np.r_[np.zeros(M), np.ones(M)], np.r_[ks, kr],
                    np.r_[np.full(M, ns), np.full(M, nr)])
    return data, ks, kr


def _exact_log_marginal(s, ks, kr, ns, nr, spec=_SPEC, nodes=80):
    """sum_i log of the double integral over (g_sim, g_err) of the two binomial likelihoods under the prior,
    by Gauss-Hermite quadrature (the sites are independent, so it is exact up to the quadrature)."""
    x, w = np.polynomial.hermite_e.hermegauss(nodes)
    lw = np.log(w / w.sum())
    a = spec.mean_sim + spec.std_sim * x[:, None]
    g = a + s * x[None, :]
    L = (ks[:, None, None] * log_ndtr(a) + (ns - ks)[:, None, None] * log_ndtr(-a)
         + kr[:, None, None] * log_ndtr(g) + (nr - kr)[:, None, None] * log_ndtr(-g) + lw[:, None] + lw[None, :])
    mx = L.max(axis=(1, 2))
    return float(np.sum(mx + np.log(np.exp(L - mx[:, None, None]).sum(axis=(1, 2)))))


@pytest.mark.parametrize("s_true", [1.0, 2.0])
def test_fitted_amplitude_recovers_a_known_amplitude_like_the_exact_marginal(s_true):
    """Flat prior: the Laplace type-II ML amplitude agrees with the argmax of the exact marginal likelihood
    (quadrature, on a grid) within 10%, and both recover the amplitude the data were drawn with within 25%
    (120 sites, seed fixed). Measured with these draws: Laplace 1.86 against exact 2.02 at s_true = 2, 2.51
    against 2.96 at s_true = 3 (the Laplace approximation under-states a large amplitude); at s_true = 0.5
    Laplace 0.256, exact 0.260 (120 sites of binary outcomes do not pin a small amplitude down; that case is
    tested for the agreement alone)."""
    ns, nr = 30, 8
    data, ks, kr = _draws(s_true, 120, ns, nr, seed=3)
    fit = fit_error_latent(data, FallSpec(), np.array([0.01]), fit_lengthscales=False, prior_std=None)
    grid = np.exp(np.linspace(np.log(0.5) - SPAN, np.log(0.5) + SPAN, 240))
    exact = grid[int(np.argmax([_exact_log_marginal(s, ks, kr, ns, nr) for s in grid]))]
    assert fit.std_err == pytest.approx(exact, rel=0.10)
    assert fit.std_err <= exact * 1.01  # the bias is downwards
    assert exact == pytest.approx(s_true, rel=0.25)
    assert fit.std_err == pytest.approx(s_true, rel=0.25)
    assert fit.objective > fit.objective_centre


def test_small_amplitude_laplace_agrees_with_the_exact_marginal():
    ns, nr = 30, 8
    data, ks, kr = _draws(0.5, 120, ns, nr, seed=3)
    fit = fit_error_latent(data, FallSpec(), np.array([0.01]), fit_lengthscales=False, prior_std=None)
    grid = np.exp(np.linspace(np.log(0.5) - SPAN, np.log(0.5) + SPAN, 240))
    exact = grid[int(np.argmax([_exact_log_marginal(s, ks, kr, ns, nr) for s in grid]))]
    assert fit.std_err == pytest.approx(exact, rel=0.08)
    assert fit.std_err < 0.6


# --- what it is for ------------------------------------------------------------------------------------------

def _sim_walks_robot_falls_on_the_right():
    """1-D: the simulation walks everywhere (batches of 3, 40 points); 12 real trials walk on [0, 0.6], and the
    robot then falls twice at 0.8, where the simulation never fell."""
    Xs = np.linspace(0.0, 1.0, 40)[:, None]
    Xr = np.r_[np.linspace(0.0, 0.6, 12), 0.8, 0.8][:, None]
    kr = np.r_[np.zeros(12), 1, 1]
    return FallData(np.vstack([Xs, Xr]), np.r_[np.zeros(40), np.ones(14)], np.r_[np.zeros(40), kr],
                    np.r_[np.full(40, 3), np.ones(14)])


def test_a_fall_where_the_simulation_walks_raises_the_risk_around_it():
    data = _sim_walks_robot_falls_on_the_right()
    ls = np.array([0.15])
    fixed = fit_fall_model(data, ls, FallSpec())
    fitted = fit_fall_model(data, ls, FallSpec(fit_err=True), widths=np.array([1.0]))
    assert fitted.error_fit is not None and fitted.error_fit.std_err > 1.0  # well above the fixed 0.5
    near = np.array([[0.75], [0.85]])
    p_fixed, p_fit = fixed.p_fall(near, 1.0), fitted.p_fall(near, 1.0)
    assert np.all(p_fit > p_fixed + 0.1)
    assert np.all(p_fit > 0.3)
    # and where the robot walked the model still lets it walk
    assert fitted.p_fall(np.array([[0.3]]), 1.0)[0] < 0.1


def test_new_sites_fitted_is_calibrated_where_the_fixed_model_under_predicts():
    """Draws with a wide error latent (s = 2): 150 sites with simulated batches and real trials teach the
    amplitude; at 150 new sites with simulated batches only, one real trial each. Where the simulation walks
    (P_sim < 0.05 in the model), the robot falls far more often than the fixed model predicts (its fall check
    rejects), while the fitted model's predictions pass the check both ways."""
    rng = np.random.default_rng(7)
    M, ns, nr, s_true = 300, 30, 6, 2.0
    spec = FallSpec()
    a = spec.mean_sim + spec.std_sim * rng.standard_normal(M)
    b = s_true * rng.standard_normal(M)
    ks, kr = rng.binomial(ns, ndtr(a)), rng.binomial(nr, ndtr(a + b))
    new = np.arange(M) >= M // 2
    fell = rng.random(M) < ndtr(a + b)  # the real trial at a new site
    X = np.arange(M, dtype=float)[:, None]
    data = FallData(np.vstack([X, X[~new]]), np.r_[np.zeros(M), np.ones(int((~new).sum()))],
                    np.r_[ks, kr[~new]], np.r_[np.full(M, ns), np.full(int((~new).sum()), nr)])
    ls = np.array([0.01])
    fixed = fit_fall_model(data, ls, FallSpec())
    fitted = fit_fall_model(data, ls, FallSpec(fit_err=True), widths=np.array([M]))
    test = new & (fixed.p_fall(X, 0.0) < 0.05)
    assert test.sum() > 40
    k = int(fell[test].sum())
    p_fixed, p_fit = fixed.p_fall(X, 1.0)[test], fitted.p_fall(X, 1.0)[test]
    assert upper_tail(p_fixed, k) < 0.01  # the fixed model: far too many falls for its predictions
    assert upper_tail(p_fit, k) > 0.05  # the fitted one: not significantly more falls ...
    assert upper_tail(1.0 - p_fit, int(test.sum()) - k) > 0.05  # ... nor fewer


def test_option_parses_and_the_spec_carries_the_fitted_values():
    assert FallSpec.from_options({"fall_model": {"fit_err": True}}).fit_err is True
    with pytest.raises(ValueError, match="fit_err must be true or false"):
        FallSpec.from_options({"fall_model": {"fit_err": 1}})
    data = _sim_walks_robot_falls_on_the_right()
    gp = fit_fall_model(data, np.array([0.15]), FallSpec(fit_err=True), widths=np.array([1.0]))
    assert gp.spec.std_err == pytest.approx(gp.error_fit.std_err)
    assert gp.spec.lengthscales_err == pytest.approx(gp.error_fit.lengthscales_err.tolist())
    again = fit_fall_model(data, np.array([0.15]), FallSpec(fit_err=True), widths=np.array([1.0]))
    np.testing.assert_array_equal(again.p_fall(np.array([[0.8]])), gp.p_fall(np.array([[0.8]])))  # reproducible
    with pytest.raises(ValueError, match="error-latent lengthscales"):
        FallGP(FallSpec(lengthscales_err=[0.1, 0.2]), np.array([0.1]))


def test_propose_with_the_option_stores_the_error_fit_and_uses_its_classifier():
    from mfgait.bo import ModelSpec, propose

    rng = np.random.default_rng(2)
    Xs = rng.random((30, 2))
    Xr = np.r_[rng.random((8, 2)) * 0.5, [[0.9, 0.9], [0.85, 0.9]]]
    fr = np.r_[np.zeros(8), 1, 1].astype(bool)
    falls = FallData(np.vstack([Xs, Xr]), np.r_[np.zeros(30), np.ones(10)], np.r_[np.zeros(30), fr],
                     np.r_[np.full(30, 3), np.ones(10)])
    X = np.vstack([Xs, Xr[~fr]])
    d = np.r_[np.zeros(30), np.ones(8)].astype(int)
    y = 0.1 + (X[:, 0] - 0.4) ** 2
    spec = ModelSpec(lengthscales=[0.3, 0.3], std_sim=1.0, std_err=0.5, noise_sim=0.01, noise_real=0.02, fit=False)
    opts = {"transform": "log", "n_candidates": 64, "n_representers": 16, "n_local": 1, "n_w": 8,
            "fall_model": {"fit_err": True}}
    p = propose("mfes", np.array([[0.0, 1.0], [0.0, 1.0]]), {"sim": 1, "real": 3}, spec, X, d, y,
                np.random.default_rng(1), opts, falls=falls)
    fit = p.info["fall_model"]["error_fit"]
    assert fit["n_real"] == 10 and fit["std_err"] > 0.5
    ref = FallGP(FallSpec(std_err=fit["std_err"], lengthscales_err=fit["lengthscales_err"]), np.array([0.3, 0.3]))
    assert p.info["p_fall"] == pytest.approx(float(ref.fit(falls).p_fall(p.x[None], 1.0)[0]), rel=1e-9)


# --- how an evaluation is computed: the cached-parts objective against the plain classifier ----------------------

@pytest.mark.parametrize("link,kernel", [("probit", "se"), ("probit", "rq"), ("logit", "se"),
                                         ("probit", "matern52")])
def test_the_fit_objective_equals_the_classifier_s_log_marginal_and_gradient(link, kernel):
    """The objective the fit evaluates (sim covariance built once, the error kernel on the real-real block,
    the gradient from the real columns, Newton started at the previous mode) gives the log marginal and the
    gradient of a :class:`FallGP` fitted from the prior mean, at successive points, with real rows interleaved
    among the simulated ones."""
    from mfgait.bo.fall_error_fit import _Objective, _spec_at

    rng = np.random.default_rng(11)
    m = 70
    X = rng.random((m, 2)) * [2.0, 1.0]
    delta = (rng.random(m) < 0.4).astype(int)
    n = np.where(delta == 1, 1, 3)
    p = ndtr(np.where(delta == 1, 3.0 * (X[:, 0] - 1.2), -1.0))
    data = FallData(X, delta, rng.binomial(n, p), n)
    ls = np.array([0.5, 0.4])
    spec = FallSpec(link=link, kernel=kernel, lengthscales=ls.tolist())
    obj = _Objective(data, spec, ls)
    for t in ([0.8, 0.6, 0.3], [1.5, 0.2, 0.9], [0.3, 1.2, 0.5]):
        t = np.log(t)
        val, g = obj(t)
        ref = FallGP(_spec_at(spec, t), ls).fit(data)
        v0, g0 = log_marginal_and_grad_error(ref)
        assert val == pytest.approx(v0, rel=1e-9, abs=1e-9)
        np.testing.assert_allclose(g, g0, rtol=1e-7, atol=1e-9)


def test_the_fit_reaches_the_optimum_of_the_plain_objective():
    """L-BFGS-B on the classifier's own log marginal (every evaluation a fresh FallGP) ends where the fit does."""
    from scipy.optimize import minimize

    from mfgait.bo.fall_error_fit import PRIOR_STD, _spec_at

    data = _sim_walks_robot_falls_on_the_right()
    ls, widths = np.array([0.15]), np.array([1.0])
    fit = fit_error_latent(data, FallSpec(), ls, widths)
    base = FallSpec(lengthscales=ls.tolist())
    centre = np.log([0.5, 0.15])

    def negobj(t):
        v, g = log_marginal_and_grad_error(FallGP(_spec_at(base, t), ls).fit(data))
        z = (t - centre) / PRIOR_STD
        return -(v - 0.5 * z @ z), -(g - z / PRIOR_STD)

    lo = [np.log(0.5) - SPAN, np.log(0.15) - SPAN]
    hi = [np.log(0.5) + SPAN, np.log(min(0.15 * np.exp(SPAN), 2.0))]
    res = minimize(negobj, centre, jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi, strict=True)),
                   options={"maxiter": 100, "ftol": 1e-10, "gtol": 1e-6})
    assert fit.std_err == pytest.approx(np.exp(res.x[0]), rel=1e-4)
    np.testing.assert_allclose(fit.lengthscales_err, np.exp(res.x[1:]), rtol=1e-4)
    assert fit.objective == pytest.approx(-res.fun, abs=1e-8)


# --- when it is refitted: on the outcomes up to the newest real one, once per distinct input -------------------

def test_the_error_latent_is_fitted_on_the_outcomes_up_to_the_newest_real_one(monkeypatch):
    """Simulation outcomes after the newest real one leave the error fit as it was (it is fitted on the rows up
    to that real one, and computed once for the next proposals), while the classifier itself is conditioned
    on all of them; a new real outcome refits it."""
    import mfgait.bo.fall_fitting as ff
    from mfgait.bo.fall_fitting import error_fit_data

    data = _sim_walks_robot_falls_on_the_right()
    ls, widths = np.array([0.15]), np.array([1.0])
    more = FallData(np.vstack([data.X, [[0.85], [0.9]]]), np.r_[data.delta, 0, 0], np.r_[data.k, 3, 3],
                    np.r_[data.n, 3, 3])  # the simulation now falls at 0.85-0.9 too
    assert len(error_fit_data(more)) == len(data) and error_fit_data(data) is data
    calls = []
    real_fit = ff.fit_error_latent
    monkeypatch.setattr(ff, "fit_error_latent", lambda *a, **k: calls.append(1) or real_fit(*a, **k))
    ff._error_fits.clear()
    first = fit_fall_model(data, ls, FallSpec(fit_err=True), widths)
    later = fit_fall_model(more, ls, FallSpec(fit_err=True), widths)
    assert len(calls) == 1  # the same fit: computed once
    assert later.error_fit.std_err == first.error_fit.std_err and later.error_fit.n_fitted == len(data)
    assert later.error_fit.info()["n_fitted"] == len(data)
    x = np.array([[0.9]])
    assert later.p_fall(x, 0.0)[0] > first.p_fall(x, 0.0)[0] + 0.15  # conditioned on the new simulations
    cold = fit_fall_model(more, ls, FallSpec(fit_err=True), widths)  # the same result from a cold cache ...
    ff._error_fits.clear()
    np.testing.assert_array_equal(fit_fall_model(more, ls, FallSpec(fit_err=True), widths).p_fall(x), cold.p_fall(x))
    assert len(calls) == 2
    real = FallData(np.vstack([more.X, [[0.3]]]), np.r_[more.delta, 1], np.r_[more.k, 0], np.r_[more.n, 1])
    again = fit_fall_model(real, ls, FallSpec(fit_err=True), widths)  # ... and a new real outcome refits
    assert len(calls) == 3 and again.error_fit.n_fitted == len(real) and again.error_fit.n_real == 15


def test_beyond_the_always_refit_size_the_error_fit_is_redone_on_the_cost_model_s_cadence_and_at_every_fall():
    from mfgait.bo.fall_fitting import error_fit_rows
    from mfgait.bo.hyperfit import REFIT_ALWAYS_UNTIL, REFIT_GROWTH

    def rows(real_at, fell_at=()):
        m = max(real_at) + 5
        delta = np.zeros(m, dtype=int)
        delta[list(real_at)] = 1
        k = np.zeros(m)
        k[list(fell_at)] = 1
        return error_fit_rows(FallData(np.zeros((m, 1)), delta, k, np.where(delta == 1, 1, 3)))

    first = REFIT_ALWAYS_UNTIL + 20
    grown = int(np.ceil((1 + REFIT_GROWTH) * (first + 1)))
    assert rows([10, 20]) == 21  # small: every real outcome refits
    assert rows([10, first, first + 5]) == first + 1  # the first real outcome beyond refits (grown from 11) ...
    assert rows([10, first, first + 5, first + 8]) == first + 1  # ... then a fall-free one waits for growth
    assert rows([10, first, first + 5], fell_at=[first + 5]) == first + 6  # a real fall always refits
    assert rows([10, first, grown - 1]) == grown  # grown by REFIT_GROWTH: refit
    assert rows([10, first, grown - 2]) == first + 1
    assert error_fit_rows(FallData(np.zeros((4, 1)), np.zeros(4), np.zeros(4), np.full(4, 3))) == 4


def test_the_classifier_started_at_the_fit_s_mode_is_the_cold_one():
    data = _sim_walks_robot_falls_on_the_right()
    more = FallData(np.vstack([data.X, [[0.85], [0.9]]]), np.r_[data.delta, 0, 0], np.r_[data.k, 3, 3],
                    np.r_[data.n, 3, 3])
    gp = fit_fall_model(more, np.array([0.15]), FallSpec(fit_err=True), widths=np.array([1.0]))
    assert gp.error_fit.mode is not None and gp.error_fit.mode.shape == (len(data),)
    cold = FallGP(gp.spec, np.array([0.15])).fit(more)
    P = np.linspace(0, 1, 21)[:, None]
    np.testing.assert_allclose(gp.p_fall(P, 1.0), cold.p_fall(P, 1.0), rtol=1e-8, atol=1e-12)
    assert gp.log_marginal == pytest.approx(cold.log_marginal, rel=1e-10)
    assert gp.iterations < cold.iterations
