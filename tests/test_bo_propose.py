"""propose / recommend: MF-ES source choice, determinism, bounds, info contract, errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mfgait.bo import ModelSpec, MultiFidelityGP, propose, recommend
from mfgait.errors import MfgaitError

FAST = {"n_representers": 30, "n_candidates": 256, "n_local": 2, "n_w": 32}


def _fast(method: str) -> dict:
    """FAST for the GP methods; Random Search has none of these settings (it would refuse them)."""
    return {} if method == "random" else FAST
B2 = np.array([[-1.0, 1.0], [0.0, 2.0]])


def _history(n_sim: int, n_real: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    X = B2[:, 0] + rng.random((n_sim + n_real, 2)) * (B2[:, 1] - B2[:, 0])
    delta = np.r_[np.zeros(n_sim), np.ones(n_real)].astype(int)
    y = (X[:, 0] - 0.3) ** 2 + (X[:, 1] - 1.2) ** 2 + 0.5 * delta * X[:, 0]
    return X, delta, y


def _spec(**kw) -> ModelSpec:
    base = dict(lengthscales=[0.4, 0.4], std_sim=1.0, std_err=0.5, noise_sim=0.05, noise_real=0.05, fit=False)
    base.update(kw)
    return ModelSpec(**base)


def test_mfes_picks_cheap_informative_sim_and_real_at_equal_cost() -> None:
    X, delta, y = _history(4, 2)
    # sim explains most of the variance (kappa ~ 0.9) and is 30x cheaper -> sim
    spec = _spec(std_sim=1.0, std_err=0.45)
    p = propose("mfes", B2, {"sim": 1.0, "real": 30.0}, spec, X, delta, y, np.random.default_rng(1), FAST)
    assert p.source == "sim"
    assert p.info["acq"]["sim"] > p.info["acq"]["real"]
    # same noise, equal costs: a real observation carries the sim part and the error part -> real
    p = propose("mfes", B2, {"sim": 1.0, "real": 1.0}, spec, X, delta, y, np.random.default_rng(1), FAST)
    assert p.source == "real"
    assert p.info["dH"]["real"] > p.info["dH"]["sim"] > 0


def test_mfes_prefers_real_when_sim_is_uninformative() -> None:
    X, delta, y = _history(4, 2)
    spec = _spec(std_sim=0.05, std_err=1.0)  # the simulator explains almost nothing of the real cost
    p = propose("mfes", B2, {"sim": 1.0, "real": 3.0}, spec, X, delta, y, np.random.default_rng(2), FAST)
    assert p.source == "real"


def test_determinism_same_seed_same_proposal() -> None:
    X, delta, y = _history(8, 3, seed=4)
    args = ("mfes", B2, {"sim": 1.0, "real": 3.0}, _spec(), X, delta, y)
    p1 = propose(*args, np.random.default_rng([7, 11]), FAST)
    p2 = propose(*args, np.random.default_rng([7, 11]), FAST)
    assert np.array_equal(p1.x, p2.x) and p1.source == p2.source
    assert p1.info["dH"] == p2.info["dH"] and p1.info["acq"] == p2.info["acq"]
    p3 = propose(*args, np.random.default_rng([7, 12]), FAST)
    assert not np.array_equal(p1.x, p3.x)


@pytest.mark.parametrize("method", ["mfes", "es", "ei", "random"])
def test_all_methods_in_bounds_with_info_contract(method: str) -> None:
    X, delta, y = _history(5, 3, seed=5)
    p = propose(method, B2, {"sim": 1.0, "real": 3.0}, _spec(), X, delta, y, np.random.default_rng(0), _fast(method))
    assert p.x.shape == (2,) and np.all(p.x >= B2[:, 0]) and np.all(p.x <= B2[:, 1])
    assert p.source in ("sim", "real")
    if method != "mfes":
        assert p.source == "real"
    info = json.loads(json.dumps(p.info))  # JSON-able
    for key in ("acq", "dH", "dH_selected"):
        assert key in info
    if method in ("mfes", "es", "ei"):
        assert set(info["acq"]) == {"sim", "real"} and set(info["dH"]) == {"sim", "real"}
        assert info["dH_selected"] == pytest.approx(info["dH"][p.source])
        assert info["dH_selected"] > 0
    if method in ("es", "ei"):
        assert info["acq"]["sim"] is None


def test_es_dH_selected_is_the_max_over_candidates() -> None:
    # the chosen point's dH is at least that of any of a fresh batch of random points (same ES state)
    from mfgait.bo.entropy_search import EntropySearch, sample_representers

    X, delta, y = _history(6, 4, seed=6)
    spec = _spec()
    p = propose("es", B2, {}, spec, X, delta, y, np.random.default_rng(3), FAST)
    rng = np.random.default_rng(3)
    gp = spec.build_gp(B2).fit(X, delta, y)
    zb, lmb = sample_representers(gp, B2, FAST["n_representers"], rng)
    es = EntropySearch(gp, zb, lmb, n_w=FAST["n_w"])
    U = B2[:, 0] + np.random.default_rng(9).random((500, 2)) * (B2[:, 1] - B2[:, 0])
    assert p.info["dH_selected"] >= 0.98 * es.dH(U, 1).max()


def test_mfes_without_sim_source_is_real_only() -> None:
    X, delta, y = _history(0, 4, seed=2)
    p = propose("mfes", B2, {"real": 2.0}, _spec(), X, delta, y, np.random.default_rng(0), FAST)
    assert p.source == "real" and p.info["acq"]["sim"] is None and p.info["dH"]["sim"] is None


def test_no_data_first_proposal() -> None:
    empty = (np.zeros((0, 2)), np.zeros(0, dtype=int), np.zeros(0))
    for method in ("mfes", "es", "ei"):
        p = propose(method, B2, {"sim": 1.0, "real": 3.0}, _spec(), *empty, np.random.default_rng(0), _fast(method))
        assert np.all(p.x >= B2[:, 0]) and np.all(p.x <= B2[:, 1])
        assert "note" in p.info


def test_recommend_finds_posterior_mean_minimum() -> None:
    X, delta, y = _history(10, 25, seed=7)
    spec = _spec(noise_real=0.01)
    rec = recommend(B2, spec, X, delta, y, np.random.default_rng(0))
    gp: MultiFidelityGP = spec.build_gp(B2).fit(X, delta, y)
    G = np.stack(np.meshgrid(np.linspace(-1, 1, 81), np.linspace(0, 2, 81)), -1).reshape(-1, 2)
    mg, _ = gp.predict(G, np.ones(len(G)))
    m, v = gp.predict(np.array([rec["x"]]), np.ones(1))
    assert rec["mean"] == pytest.approx(m[0]) and rec["std"] == pytest.approx(np.sqrt(v[0]))
    assert rec["mean"] <= mg.min() + 1e-6  # at least as good as a fine grid
    real = delta == 1
    assert rec["best_observed_y"] == pytest.approx(y[real].min())
    assert rec["best_observed_x"] == X[real][np.argmin(y[real])].tolist()
    json.dumps(rec)
    # the real minimum of (x0-.3)^2 + (x1-1.2)^2 + .5 x0 is at x0 = 0.05, x1 = 1.2
    assert np.allclose(rec["x"], [0.05, 1.2], atol=0.1)


def test_recommend_without_real_data() -> None:
    X, delta, y = _history(6, 0)
    rec = recommend(B2, _spec(), X, delta, y, np.random.default_rng(0))
    assert rec["best_observed_x"] is None and rec["best_observed_y"] is None
    assert np.isfinite(rec["mean"]) and rec["std"] > 0


@pytest.mark.parametrize(
    "method,costs",
    [("bogus", {"sim": 1, "real": 1}), ("mfes", {"sim": 1.0}), ("mfes", {"sim": 0.0, "real": 1.0})],
)
def test_bad_input_raises_mfgait_error(method: str, costs: dict) -> None:
    X, delta, y = _history(3, 1)
    with pytest.raises(MfgaitError):
        propose(method, B2, costs, _spec(), X, delta, y, np.random.default_rng(0), FAST)
    with pytest.raises(MfgaitError):
        propose("es", B2, costs, _spec(), X, delta, np.r_[y[:-1], np.nan], np.random.default_rng(0), FAST)


def test_propose_robust_with_1000_duplicate_points_tiny_noise() -> None:
    rng = np.random.default_rng(8)
    X = B2[:, 0] + rng.random((500, 2)) * (B2[:, 1] - B2[:, 0])
    X = np.vstack([X, X])  # every input twice
    delta = (rng.random(1000) < 0.3).astype(int)
    y = (X[:, 0] - 0.3) ** 2 + X[:, 1] + 0.5 * delta + 1e-6 * rng.standard_normal(1000)
    spec = _spec(noise_sim=1e-6, noise_real=1e-6)
    p = propose("mfes", B2, {"sim": 1.0, "real": 3.0}, spec, X, delta, y, np.random.default_rng(0), FAST)
    assert np.all(np.isfinite(p.x)) and np.all(p.x >= B2[:, 0]) and np.all(p.x <= B2[:, 1])
    assert all(np.isfinite(v) for v in p.info["dH"].values())
    rec = recommend(B2, spec, X, delta, y, np.random.default_rng(0))
    assert np.isfinite(rec["mean"]) and rec["std"] >= 0
