"""Safe Entropy Search: the safe p_min against Monte Carlo, real queries only where P_real(fall) <= p_fall_real,
the safe recommendation, and the log-cost transform's non-negative predictions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mfgait.bo import ModelSpec, propose, recommend
from mfgait.bo.entropy_search import EntropySearch
from mfgait.bo.fall_fitting import fit_fall_model
from mfgait.bo.fall_model import FallData, FallSpec
from mfgait.bo.methods import Models, Problem
from mfgait.bo.options import ModelOptions
from mfgait.bo.pmin import pmin_monte_carlo
from mfgait.bo.safety import Safety

B = np.array([[0.0, 2.0], [0.0, 2.0]])
FAST = {"n_representers": 30, "n_candidates": 256, "n_local": 2}
# fit=False: these checks are written for these hyperparameters (ModelSpec() fits them by MAP since the
# hyperfit merge; a fitted lengthscale can make the whole Monte Carlo pool safe)
SPEC = ModelSpec(lengthscales=[0.25, 0.25], std_sim=1.0, std_err=0.5, noise_sim=0.02, noise_real=0.05,
                 mean_sim=1.0, mean_err=0.3, fit=False)


def _cost(X):
    return 0.3 + (X[:, 0] - 0.6) ** 2 + (X[:, 1] - 0.9) ** 2


def _corner_history(n_sim: int = 40, seed: int = 0):
    """Simulations over the box; every batch of 3 runs in the corner P + D > 3 falls (the sim's fall corner);
    fallen evaluations have no known cost and appear only in the fall data."""
    rng = np.random.default_rng(seed)
    X = rng.random((n_sim, 2)) * 2.0
    fell = X.sum(1) > 3.0
    falls = FallData(X, np.zeros(n_sim), np.where(fell, 3, 0), np.full(n_sim, 3))
    Xk = X[~fell]
    return Xk, np.zeros(len(Xk), dtype=int), _cost(Xk), falls


def test_safe_pmin_matches_monte_carlo_over_safe_representers() -> None:
    X, delta, y, falls = _corner_history()
    pb = Problem(B, {"sim": 1.0, "real": 3.0}, SPEC, X, delta, y, np.random.default_rng(3), falls)
    models = Models(pb)
    zb, lmb, info = models.safety.representers(models.gp, B, 40, np.random.default_rng(4), "ei")
    assert info["representers_safe"] >= 40 and zb.shape == (40, 2)
    assert np.all(models.safety.p_fall(zb) <= 0.5)
    es = EntropySearch(models.gp, zb, lmb)
    # Monte Carlo: joint draws of the real cost over a wide unfiltered pool, argmin over its safe members
    pool = np.vstack([zb, np.random.default_rng(5).random((200, 2)) * 2.0])
    safe = models.safety.p_fall(pool) <= 0.5
    assert not np.all(safe)  # the pool does contain unsafe points (the corner), so the filter matters
    mu, S = models.gp.predict(pool[safe], np.ones(int(safe.sum())), full_cov=True)
    p_mc = pmin_monte_carlo(mu[:40], S[:40, :40], 100_000, np.random.default_rng(6))  # zb are the first 40
    tv = 0.5 * np.abs(es.pmin - p_mc).sum()
    assert tv < 0.03, tv
    assert es.pmin.max() > 2.0 / 40


def test_no_representer_in_the_fall_corner() -> None:
    X, delta, y, falls = _corner_history()
    pb = Problem(B, {}, SPEC, X, delta, y, np.random.default_rng(0), falls)
    models = Models(pb)
    zb, _, _ = models.safety.representers(models.gp, B, 50, np.random.default_rng(1), "ei")
    assert not np.any(zb.sum(1) > 3.4)


@pytest.mark.parametrize("seed", range(4))
def test_first_real_query_is_never_where_the_simulation_fell(seed: int) -> None:
    """Equal source costs make a real query attractive; the real query must avoid the sim's fall corner and
    have a predicted P_real(fall) <= 0.05."""
    X, delta, y, falls = _corner_history(seed=seed)
    p = propose("mfes", B, {"sim": 1.0, "real": 1.0}, SPEC, X, delta, y, np.random.default_rng(seed), FAST, falls)
    info = json.loads(json.dumps(p.info))
    assert info["p_fall"] is not None and "real_reason" in info
    if p.source == "real":
        assert info["p_fall"] <= 0.05 and info["real_allowed"]
        assert p.x.sum() < 3.0
    # without the fall model (thesis) the same history is free to query anywhere: the model is what restricts
    assert "fall_model" in info and info["fall_model"]["falls"] > 0


def test_no_safe_candidate_gives_a_sim_query_and_says_why() -> None:
    """Only 3 fall-free simulations: P_real(fall) > 0.05 everywhere, so even a free real source is not used."""
    X = np.array([[0.5, 0.5], [1.0, 1.0], [1.5, 0.5]])
    falls = FallData(X, np.zeros(3), np.zeros(3), np.full(3, 3))
    p = propose("mfes", B, {"sim": 10.0, "real": 1.0}, SPEC, X, np.zeros(3, int), _cost(X), np.random.default_rng(0),
                FAST, falls)
    assert p.source == "sim"
    assert "simulation query" in p.info["real_reason"] and p.info["real_allowed"] is False
    assert p.info["acq"]["real"] is None and p.info["dH"]["sim"] > 0
    # without falls the same call asks the (cheap, informative) real source
    p0 = propose("mfes", B, {"sim": 10.0, "real": 1.0}, SPEC, X, np.zeros(3, int), _cost(X), np.random.default_rng(0),
                 FAST)
    assert p0.source == "real" and p0.info["p_fall"] is None


def test_real_only_es_with_nothing_safe_stays_among_likely_walking_points() -> None:
    X, delta, y, falls = _corner_history(n_sim=30)
    real_falls = FallData(falls.X, np.ones(len(falls)), np.minimum(falls.k, 1), np.ones(len(falls)))
    p = propose("es", B, {"real": 1.0}, SPEC, X, np.ones(len(X), int), y, np.random.default_rng(0), FAST, real_falls)
    assert p.source == "real" and p.info["p_fall"] <= 0.5


def test_safe_recommendation_avoids_a_cheap_looking_fall_region() -> None:
    """The cost is lowest towards the corner where the robot falls: the safe recommendation stays out of it."""
    rng = np.random.default_rng(1)
    X = rng.random((60, 2)) * 2.0
    delta = (np.arange(60) % 2).astype(int)
    fell = X.sum(1) > 2.6
    cost = 2.0 - 0.5 * X.sum(1)  # decreasing towards the corner
    n = np.where(delta == 1, 1, 3)  # simulation batches of 3 runs, single real trials
    falls = FallData(X, delta, fell * n, n)
    Xk, dk, yk = X[~fell], delta[~fell], cost[~fell]
    rec_free = recommend(B, SPEC, Xk, dk, yk, np.random.default_rng(0))
    rec = recommend(B, SPEC, Xk, dk, yk, np.random.default_rng(0), falls=falls)
    assert rec["p_fall"] <= 0.05 and rec["safe"] is True
    fm = fit_fall_model(falls, np.array([0.25, 0.25]), FallSpec())
    assert Safety(fm).p_fall(np.array(rec_free["x"])[None])[0] > 0.05  # the unconstrained one is risky
    assert rec_free["p_fall"] is None
    json.dumps(rec)
    # nothing safe yet (3 fall-free simulations): no recommendation rather than a risky one
    Xs = np.array([[0.5, 0.5], [1.0, 1.0], [1.5, 0.5]])
    none = recommend(B, SPEC, Xs, np.zeros(3, int), _cost(Xs), np.random.default_rng(0),
                     falls=FallData(Xs, np.zeros(3), np.zeros(3), np.full(3, 3)))
    assert none["x"] is None and none["safe"] is False and none["least_risky"]["p_fall"] > 0.05


def test_log_transform_never_predicts_negative_cost_where_identity_does() -> None:
    """Small costs next to large ones: the identity GP undershoots below 0, the log GP cannot."""
    X = np.array([[0.2, 1.0], [0.35, 1.0], [0.5, 1.0], [0.65, 1.0], [0.8, 1.0]])
    y = np.array([0.05, 0.02, 0.9, 0.03, 0.04])
    d = np.ones(5, dtype=int)
    # fit=False: the identity GP's undershoot is a property of these hyperparameters (with a MAP fit, the
    # default since the hyperfit merge, the 5 points give others and the recommended mean stays at +0.006)
    spec = ModelSpec(lengthscales=[0.15, 0.3], std_sim=0.3, std_err=0.2, noise_sim=0.002, noise_real=0.004,
                     mean_sim=0.2, mean_err=0.1, fit=False)
    rec_id = recommend(B, spec, X, d, y, np.random.default_rng(0))
    rec_log = recommend(B, spec, X, d, y, np.random.default_rng(0), options={"transform": "log"})
    assert rec_id["mean"] < 0  # the defect the log transform removes
    assert rec_log["mean"] > 0 and rec_log["median"] > 0
    pb = Problem(B, {}, spec, X, d, y, np.random.default_rng(0))
    grid = np.random.default_rng(2).random((2000, 2)) * 2.0
    assert np.all(Models(pb, ModelOptions(transform="log")).cost(grid, 1.0)["mean"] > 0)
    p = propose("mfes", B, {"sim": 1.0, "real": 3.0}, spec, X, d, y, np.random.default_rng(0),
                dict(FAST, transform="log"))
    assert p.info["transform"] == "log" and p.info["predicted"]["real"][0] > 0


def test_log_transform_refuses_non_positive_costs() -> None:
    from mfgait.errors import MfgaitError

    with pytest.raises(MfgaitError, match="costs > 0"):
        recommend(B, SPEC, np.array([[1.0, 1.0]]), np.ones(1, int), np.array([0.0]), np.random.default_rng(0),
                  options={"transform": "log"})


def test_bad_safety_options_are_refused() -> None:
    from mfgait.errors import MfgaitError

    X, delta, y, falls = _corner_history(n_sim=10)
    with pytest.raises(MfgaitError, match="p_fall_real"):
        propose("mfes", B, {"sim": 1.0, "real": 3.0}, SPEC, X, delta, y, np.random.default_rng(0),
                dict(FAST, p_fall_real=1.5), falls)


LOOP_SPEC = ModelSpec(lengthscales=[0.25, 0.25], std_sim=1.0, std_err=1.0, noise_sim=0.02, noise_real=0.05,
                      mean_sim=1.0, mean_err=0.3, fit=False)  # a simulator that explains half of the real variance


def _run_loop(n_iter: int, seed: int, falls_on: bool):
    """A synthetic MF-ES run: the sim falls where P + D > 3.0, the 'robot' already where P + D > 2.8."""
    rng = np.random.default_rng(seed)
    Xa = list(rng.random((3, 2)) * np.array([1.0, 1.0]))
    src = [0, 0, 0]
    ys: list[float | None] = []
    kf: list[int] = []
    nf: list[int] = []

    def outcome(x, s):
        limit = 2.8 if s else 3.0
        fell = x.sum() > limit
        n = 1 if s else 3
        y = None if fell else float(_cost(x[None])[0] * (1.2 if s else 1.0) + 0.01 * rng.standard_normal())
        return y, n if fell else 0, n

    for x, s in zip(Xa, src, strict=True):
        y, k, n = outcome(x, s)
        ys.append(y)
        kf.append(k)
        nf.append(n)
    real_queries = []
    for it in range(n_iter):
        known = [i for i, v in enumerate(ys) if v is not None]
        X = np.array(Xa)
        falls = FallData(X, np.array(src), np.array(kf), np.array(nf)) if falls_on else None
        p = propose("mfes", B, {"sim": 1.0, "real": 1.5}, LOOP_SPEC, X[known], np.array(src)[known],
                    np.array([ys[i] for i in known]), np.random.default_rng([seed, it]), FAST, falls)
        s = 1 if p.source == "real" else 0
        if s:
            real_queries.append((p.x.copy(), p.info["p_fall"]))
        y, k, n = outcome(p.x, s)
        Xa.append(p.x)
        src.append(s)
        ys.append(y)
        kf.append(k)
        nf.append(n)
    real_falls = sum(1 for i in range(len(src)) if src[i] == 1 and kf[i] > 0)
    return real_queries, real_falls


@pytest.mark.slow
def test_safe_mfes_loop_uses_real_trials_and_never_drops_the_robot() -> None:
    queries, falls = _run_loop(45, seed=0, falls_on=True)
    assert len(queries) >= 1  # safety does not prevent real experiments altogether
    assert falls == 0
    for x, p in queries:
        assert p <= 0.05 and x.sum() <= 2.8


def test_log_transform_keeps_kappa_and_the_noise_ratio() -> None:
    """The warp must not change how informative a simulation is relative to a real trial (source choice)."""
    from mfgait.bo.cost_transform import spec_in_gp_units

    s = ModelSpec(std_sim=0.0346, std_err=0.0231, mean_sim=0.0171, mean_err=0.0308, noise_sim=0.00075,
                  noise_real=0.0073)
    g = spec_in_gp_units("log", s, np.zeros(0), np.zeros(0))
    assert g.std_err / g.std_sim == pytest.approx(s.std_err / s.std_sim)
    assert g.noise_real / g.noise_sim == pytest.approx(s.noise_real / s.noise_sim)
    assert g.mean_sim + g.mean_err == pytest.approx(np.log(0.0479)) and g.noise_real == pytest.approx(0.0073 / 0.0479)


def test_probe_classifier_is_a_second_constraint_on_real_queries_and_the_recommendation() -> None:
    """The flat-ground fall data say the whole box walks; the robustness probes fall where P > 1.2. The
    probe classifier is the same FallGP on the probe outcomes (checked against a direct fit), its
    probability is stored, and real queries and the recommendation need both constraints."""
    rng = np.random.default_rng(2)
    X = rng.random((120, 2)) * 2.0
    cost = 2.0 - 0.5 * X[:, 0]  # lowest at large P, where the probe falls
    delta = (np.arange(120) % 3 == 0).astype(int)
    n = np.where(delta == 1, 1, 3)
    sim = delta == 0
    probe_k = (X[sim, 0] > 1.2).astype(float)
    probe = FallData(X[sim], np.zeros(int(sim.sum())), probe_k, np.ones(int(sim.sum())))
    flat = FallData(X, delta, np.zeros(120), n)
    falls = FallData(X, delta, np.zeros(120), n, probe)
    models = Models(Problem(B, {}, SPEC, X, delta, cost, np.random.default_rng(0), falls))
    s = models.safety
    direct = fit_fall_model(probe, np.array([0.25, 0.25]), FallSpec())
    grid = np.random.default_rng(3).random((50, 2)) * 2.0
    np.testing.assert_allclose(s.p_probe(grid), direct.p_fall(grid, 0.0), rtol=1e-12)
    assert models.fall_info["probe"]["falls"] == probe_k.sum()
    fragile, robust = np.array([[1.8, 1.0]]), np.array([[0.8, 1.0]])
    assert s.p_fall(fragile)[0] <= 0.05 and s.p_probe(fragile)[0] > 0.5
    assert not s.real_allowed(fragile)[0] and not s.recommend_allowed(fragile)[0]
    assert s.real_allowed(robust)[0] and s.recommend_allowed(robust)[0]
    rec = recommend(B, SPEC, X, delta, cost, np.random.default_rng(0), falls=falls)
    rec_flat = recommend(B, SPEC, X, delta, cost, np.random.default_rng(0), falls=flat)
    assert rec_flat["x"][0] > 1.6 and "p_probe_fall" not in rec_flat  # without probes: the fragile corner
    assert rec["x"][0] < 1.2 and rec["p_probe_fall"] <= 0.1
    with pytest.raises(ValueError, match="delta 0"):
        FallData(X, delta, np.zeros(120), n, FallData(X, delta, np.zeros(120), n))
