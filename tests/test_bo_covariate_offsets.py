"""The cost model's known covariates (a protocol's disturbance classes, mfgait.bo.covariate_offsets) against
independent references: the explicit GP with the basis functions in its kernel (Rasmussen and Williams Sec.
2.7, dense inverse), Monte Carlo recovery of known offsets, and the study's covariates from stored trials."""

from __future__ import annotations

import numpy as np
import pytest

from mfgait.bo import ModelSpec, propose
from mfgait.bo.covariate_offsets import check_covariates, fit_offsets
from mfgait.bo.methods import Models, Problem
from mfgait.bo.options import MFESOptions
from mfgait.bo.propose import recommend
from mfgait.study import history
from mfgait.study.trial import Trial

BOUNDS = np.array([[0.0, 1.0], [0.0, 1.0]])
SPEC = ModelSpec(kernel="se", lengthscales=[0.3, 0.3], std_sim=1.0, std_err=0.5, mean_sim=0.2, mean_err=-0.1,
                 noise_sim=0.05, noise_real=0.1, fit=False)


def _data(rng: np.random.Generator, n: int, m: int, beta_sim: np.ndarray, beta_real: np.ndarray):
    """n observations from SPEC's GP plus the covariates' effect; each row one class of m drawn at random,
    centred on equal weights (the study's covariates of single-run trials)."""
    X = rng.uniform(size=(n, 2))
    delta = (rng.uniform(size=n) < 0.4).astype(int)
    cls = rng.integers(0, m, size=n)
    C = np.eye(m)[cls] - 1.0 / m
    gp = SPEC.build_gp(BOUNDS)
    K = gp.kernel(X, delta, X, delta) + np.diag(gp.noise_var(delta))
    f = rng.multivariate_normal(gp.prior_mean(delta), K)
    z = f + C @ beta_sim + delta * (C @ beta_real)
    return X, delta, C, z


def _reference_nuisance(gp, X, delta, C, s_sim, s_err, eta):
    """M written out entry by entry (module docstring): (c_i . c_j)(s_sim^2 + d_i d_j s_err^2 + eta^2 k_ij)."""
    n = X.shape[0]
    M = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            k = gp.kernel(X[i:i + 1], delta[i:i + 1], X[j:j + 1], delta[j:j + 1])[0, 0]
            M[i, j] = C[i] @ C[j] * (s_sim**2 + delta[i] * delta[j] * s_err**2 + eta**2 * k)
    return M


@pytest.mark.parametrize("eta", [0.0, 1.0])
def test_posterior_equals_the_gp_with_the_class_terms_in_its_kernel(eta):
    """The objective's posterior (covariates 0) against the dense GP whose kernel has the class terms (R&W
    Sec. 2.7 with the basis in the kernel; with eta > 0 also the class landscapes): mean and variance of the GP
    given ``noise_cov``, the mean of the plug-in (adjusted data), and the offsets' posterior mean."""
    rng = np.random.default_rng(0)
    m = 4
    X, delta, C, z = _data(rng, 40, m, rng.normal(size=m), 0.5 * rng.normal(size=m))
    gp = SPEC.build_gp(BOUNDS)
    off = fit_offsets(gp, X, delta, z, C, SPEC.std_sim, SPEC.std_err, interaction=eta)
    M = _reference_nuisance(gp, X, delta, C, SPEC.std_sim, SPEC.std_err, eta)
    np.testing.assert_allclose(off.noise_cov, M, rtol=1e-10, atol=1e-12)
    exact = SPEC.build_gp(BOUNDS).fit(X, delta, z, noise_cov=off.noise_cov)
    adjusted = SPEC.build_gp(BOUNDS).fit(X, delta, z - off.shift)
    K = gp.kernel(X, delta, X, delta) + np.diag(gp.noise_var(delta)) + M
    Kinv = np.linalg.inv(K)
    Xs = rng.uniform(size=(25, 2))
    for d in (0.0, 1.0):
        ds = np.full(25, d)
        ks = gp.kernel(X, delta, Xs, ds)
        ref_mean = gp.prior_mean(ds) + ks.T @ Kinv @ (z - gp.prior_mean(delta))
        ref_var = gp.kernel.diag(Xs, ds) - np.einsum("ij,ik,kj->j", ks, Kinv, ks)
        mean, var = exact.predict(Xs, ds)
        np.testing.assert_allclose(mean, ref_mean, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(var, ref_var, rtol=1e-6, atol=1e-10)
        np.testing.assert_allclose(adjusted.predict_mean(Xs, ds), ref_mean, rtol=1e-8, atol=1e-10)
    A = np.hstack([C, delta[:, None] * C])
    B = np.diag(np.r_[np.full(m, SPEC.std_sim**2), np.full(m, SPEC.std_err**2)])
    beta_ref = B @ A.T @ Kinv @ (z - gp.prior_mean(delta))
    np.testing.assert_allclose(np.r_[off.beta_sim, off.beta_real], beta_ref, rtol=1e-8, atol=1e-10)
    if eta > 0:  # the class landscapes widen the objective's posterior against the offsets alone
        alone = fit_offsets(gp, X, delta, z, C, SPEC.std_sim, SPEC.std_err, interaction=0.0)
        narrow = SPEC.build_gp(BOUNDS).fit(X, delta, z, noise_cov=alone.noise_cov).predict(Xs, np.ones(25))[1]
        assert np.all(exact.predict(Xs, np.ones(25))[1] >= narrow - 1e-12)


def test_known_offsets_are_recovered_from_draws():
    """Monte Carlo: over 40 datasets of 150 observations (drawn from the offsets-only model) the mean posterior
    offset of that model is within 3 standard errors of the offsets the data were drawn with (centred: the
    covariates only identify differences of classes)."""
    rng = np.random.default_rng(1)
    m = 3
    beta_sim, beta_real = np.array([-0.8, 0.1, 1.2]), np.array([0.4, -0.2, 0.0])
    est = []
    for _ in range(40):
        X, delta, C, z = _data(rng, 150, m, beta_sim, beta_real)
        off = fit_offsets(SPEC.build_gp(BOUNDS), X, delta, z, C, SPEC.std_sim, SPEC.std_err, interaction=0.0)
        est.append(np.r_[off.beta_sim - off.beta_sim.mean(), off.beta_real - off.beta_real.mean()])
    est = np.array(est)
    truth = np.r_[beta_sim - beta_sim.mean(), beta_real - beta_real.mean()]
    se = est.std(axis=0, ddof=1) / np.sqrt(len(est))
    assert np.all(np.abs(est.mean(axis=0) - truth) < 3 * se + 0.02), (est.mean(axis=0), truth, se)
    # and one dataset pins the shared offsets to about 0.1
    assert np.all(np.abs(est[:, :m].std(axis=0)) < 0.15)


def test_models_take_the_effect_off_before_the_fit_and_the_recommendation_is_at_covariates_zero():
    rng = np.random.default_rng(2)
    m = 3
    X, delta, C, z = _data(rng, 60, m, np.array([-1.0, 0.0, 2.0]), np.zeros(m))
    y = z  # identity transform: GP units are cost units
    pb = Problem(BOUNDS, {"sim": 1.0, "real": 3.0}, SPEC, X, delta, y, rng, covariates=C)
    models = Models(pb)
    assert models.offsets is not None
    np.testing.assert_allclose(models.z, y - models.offsets.shift)
    # the cost GP is the raw data with the class terms as correlated noise
    ref = SPEC.build_gp(BOUNDS).fit(X, delta, y, noise_cov=models.offsets.noise_cov)
    P = rng.uniform(size=(10, 2))
    np.testing.assert_allclose(models.gp.predict(P, np.ones(10))[1], ref.predict(P, np.ones(10))[1])
    assert models.gp_complete is models.offsets.gp  # the offsets' own conditioned GP, not a second fit
    # a pending point enters at its believed value with no class term: the posterior mean there is unchanged
    Xp = np.array([[0.3, 0.7]])
    pend = Models(Problem(BOUNDS, {"sim": 1.0, "real": 3.0}, SPEC, X, delta, y, rng, covariates=C,
                          pending=(Xp, np.array([1]))))
    assert pend.gp.n == len(y) + 1 and pend.fantasized
    np.testing.assert_allclose(pend.gp.predict_mean(Xp, np.ones(1)), models.gp.predict_mean(Xp, np.ones(1)),
                               rtol=1e-6)
    plain = Models(Problem(BOUNDS, {"sim": 1.0, "real": 3.0}, SPEC, X, delta, y, rng))
    assert plain.offsets is None and np.array_equal(plain.z, y)
    # the proposal records the offsets; a recommendation reusing its models must be given the same covariates
    prop = propose("mfes", BOUNDS, {"sim": 1.0, "real": 3.0}, SPEC, X, delta, y, np.random.default_rng(0),
                   MFESOptions(n_representers=20, n_candidates=200), covariates=C)
    assert len(prop.info["covariate_offsets"]["sim"]) == m
    rec = recommend(BOUNDS, SPEC, X, delta, y, np.random.default_rng(0), models=prop.models, covariates=C)
    assert rec["x"] is not None
    with pytest.raises(ValueError, match="another history"):
        recommend(BOUNDS, SPEC, X, delta, y, np.random.default_rng(0), models=prop.models)


def test_bad_covariates_are_refused():
    with pytest.raises(ValueError, match="rows"):
        check_covariates(np.zeros((3, 2)), 4)
    with pytest.raises(ValueError, match="finite"):
        check_covariates(np.array([[np.nan]]), 1)
    assert check_covariates(np.zeros((4, 0)), 4) is None
    assert check_covariates(None, 4) is None


def _trial(number: int, source: str, attrs: dict) -> Trial:
    return Trial(number=number, state="complete", source=source, params={"a": 0.5}, origin="proposed", value=1.0,
                 user_attrs=attrs)


def _run(name: str | None, fell: bool = False) -> dict:
    extra = {} if name is None else {"disturbance": {"name": name, "seed": 1}}
    return {"cost": 0.1, "fell": fell, "extra": extra}


def test_study_covariates_from_stored_runs_and_real_trials():
    classes, weights = ("none", "strip_5mm", "push_5N"), (2.0, 1.0, 1.0)
    w = np.array(weights) / 4.0
    sim = _trial(0, "sim", {"runs": [_run("none"), _run("strip_5mm", fell=True), _run("push_5N")], "falls": 1,
                            "n_runs": 3})
    real = _trial(1, "real", {"fell": False, "detail": {"disturbance": {"name": "strip_5mm"}}})
    flat = _trial(2, "real", {"fell": False})
    other = _trial(3, "sim", {"runs": [_run("slope_3deg")], "falls": 0, "n_runs": 1})
    C = history.disturbance_covariates([sim, real, flat, other], "constraint", classes, weights)
    np.testing.assert_allclose(C[0], np.array([0.5, 0.0, 0.5]) - w)  # the fallen run has no cost
    np.testing.assert_allclose(C[1], np.array([0.0, 1.0, 0.0]) - w)
    np.testing.assert_allclose(C[2], 0.0)  # no class stored: the protocol's expectation
    np.testing.assert_allclose(C[3], 0.0)  # a class outside the protocol
    C = history.disturbance_covariates([sim], "clip", classes, weights)  # clip: every run is in the cost
    np.testing.assert_allclose(C[0], np.array([1, 1, 1]) / 3.0 - w)
    options = {"disturbance_class": {"classes": list(classes), "weights": list(weights)}}
    assert history.study_covariates({}, [sim], "constraint") is None
    assert history.study_covariates(options, [sim], "constraint").shape == (1, 3)


def test_config_stores_the_protocol_for_the_cost_model_only_when_asked(tmp_path):
    from pathlib import Path

    from mfgait.errors import ConfigError
    from mfgait.experiment.config import load_config
    from mfgait.experiment.study_setup import study_options

    examples = Path(__file__).resolve().parents[1] / "src" / "mfgait" / "examples"
    robust = load_config(examples / "foot2d_robust.toml", use_calibration=False)
    opts = study_options(robust, "mfes")["disturbance_class"]
    assert opts == {"classes": robust.protocol.disturbances, "weights": robust.protocol.weights}
    off = load_config(examples / "foot2d_robust.toml", use_calibration=False,
                      overrides=["model.disturbance_class=false"])
    assert "disturbance_class" not in study_options(off, "mfes")
    flat = load_config(examples / "foot2d.toml", use_calibration=False)
    assert "disturbance_class" not in study_options(flat, "mfes")
    with pytest.raises(ConfigError, match="disturbance_class"):
        load_config(examples / "foot2d_robust.toml", use_calibration=False, overrides=["model.disturbance_class=3"])
