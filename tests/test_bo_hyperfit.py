"""MAP hyperparameter fit: recovers a lengthscale from GP-prior data and raises the log posterior."""

from __future__ import annotations

import numpy as np
import pytest

from mfgait.bo import SE, ModelSpec, MultiFidelityGP, propose
from mfgait.bo.hyperfit import fit_map, log_posterior


def test_map_fit_moves_towards_true_lengthscale_and_noise() -> None:
    rng = np.random.default_rng(0)
    n = 80
    X = rng.random((n, 1))
    true_ls, true_std, true_noise = 0.3, 1.0, 0.1
    K = SE([true_ls], true_std)(X) + true_noise**2 * np.eye(n)
    y = np.linalg.cholesky(K) @ rng.standard_normal(n)
    bounds = np.array([[0.0, 1.0]])
    start = ModelSpec(kernel="se", lengthscales=[0.05], std_sim=1.0, std_err=0.5, noise_sim=0.5, noise_real=0.5)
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
    p = propose(
        "mfes", np.array([[0.0, 1.0]] * 2), {"sim": 1, "real": 3}, spec, X, delta, y, np.random.default_rng(0), opts
    )
    fs = ModelSpec.from_dict(p.info["fitted_spec"])
    assert fs.lengthscales != spec.lengthscales
    gp = MultiFidelityGP  # the fitted spec builds a valid GP
    assert isinstance(fs.build_gp(np.array([[0.0, 1.0]] * 2)), gp)


def test_study_ask_fits_once_and_recommends_with_the_fitted_model(tmp_path, monkeypatch) -> None:
    import mfgait.bo.hyperfit as hf
    from mfgait.study import Study

    calls = []
    real_fit = hf.fit_map
    monkeypatch.setattr(hf, "fit_map", lambda *a, **k: calls.append(1) or real_fit(*a, **k))
    spec = ModelSpec(kernel="se", lengthscales=[0.3], std_sim=1.0, std_err=0.3, noise_sim=0.05, noise_real=0.05,
                     fit=True)
    s = Study.create(tmp_path / "fit.db", {"x": (0.0, 1.0)}, {"sim": 1.0, "real": 3.0}, method="mfes", model=spec,
                     seed=3, options={"n_representers": 20, "n_candidates": 128, "n_local": 1})
    for i, x in enumerate([0.1, 0.4, 0.7, 0.9]):
        s.enqueue({"x": x}, "real" if i % 2 else "sim")
        t = s.ask()
        s.tell(t, float(np.sin(5 * x) + 0.1 * (i % 2)))
    t = s.ask()
    assert len(calls) == 1  # one MAP fit per proposal: the recommendation reuses it
    rec = t.info["recommendation"]
    fitted = ModelSpec.from_dict(t.info["fitted_spec"])
    assert fitted.fit is False
    again = s.recommend()  # a fresh fit on the same history gives the same hyperparameters, so the same answer
    np.testing.assert_allclose(rec["x"], again["x"], atol=1e-6)
    assert rec["mean"] == pytest.approx(again["mean"], abs=1e-6)
    s.close()
