"""MF-ES's source choice: the MF-GP-UCB fidelity threshold of Kandasamy et al. (NeurIPS
2016) on top of (4.21). A sim that is cheap but says nothing about the sim-real error must not hold the
real robot back forever; a sim that is informative and cheap is still preferred; the fall gate always wins."""

from __future__ import annotations

import numpy as np
import pytest

from mfgait.bo import ModelSpec
from mfgait.bo.fall_model import FallData
from mfgait.bo.methods import Models, MultiFidelityES, Problem, sim_threshold
from mfgait.errors import ConfigError

B = np.array([[0.0, 1.0], [0.0, 1.0]])
FAST = {"n_representers": 30, "n_candidates": 256, "n_local": 2}
COSTS = {"sim": 1.0, "real": 3.0}


def _spec(std_err: float) -> ModelSpec:
    return ModelSpec(lengthscales=[0.2, 0.2], std_sim=1.0, std_err=std_err, noise_sim=0.01, noise_real=0.05,
                     fit=False)


def _f_sim(X: np.ndarray) -> np.ndarray:
    return np.sin(3 * X[:, 0]) + np.cos(3 * X[:, 1])


def _run(rule: str, std_err: float, n_sim: int, n_iter: int) -> list:
    """n_iter MF-ES steps from n_sim random simulations; the real cost is f_sim + std_err * a smooth error."""
    rng = np.random.default_rng(0)
    X = rng.random((n_sim, 2))
    d = np.zeros(n_sim, dtype=int)
    y = _f_sim(X)
    out = []
    for t in range(n_iter):
        pb = Problem(B, COSTS, _spec(std_err), X, d, y, np.random.default_rng(t))
        p = MultiFidelityES({**FAST, "source_rule": rule}).propose(pb)
        out.append(p)
        real = int(p.source == "real")
        err = std_err * np.sin(5 * p.x[0] + 2 * p.x[1] + 1)
        X, d, y = np.vstack([X, p.x]), np.append(d, real), np.append(y, _f_sim(p.x[None])[0] + real * err)
    return out


def test_threshold_formula() -> None:
    assert sim_threshold(1.0, 3.0, 0.5) == pytest.approx(0.5 / np.sqrt(3.0))


def test_uninformative_sim_moves_queries_to_real() -> None:
    """40 simulations resolve the sim latent, the error's prior std (0.5) is half the sim's, u_real = 3 u_sim.
    (4.21) alone keeps querying the simulation (its dH_sim stays above dH_real / 3 through the shared latent);
    the threshold rule turns to the real robot once sigma_sim(x_t) <= gamma."""
    old = _run("dh", 0.5, 40, 8)
    new = _run("threshold", 0.5, 40, 8)
    assert [p.source for p in old] == ["sim"] * 8
    n_real = sum(p.source == "real" for p in new)
    assert n_real >= 4, [p.source for p in new]
    switched = [p for p in new if p.info["source_rule"]["source_dh"] == "sim" and p.source == "real"]
    assert switched, "the rule itself (not (4.21)) must have chosen a real query"
    for p in switched:
        r = p.info["source_rule"]
        assert r["sigma_sim"] <= r["gamma"] == pytest.approx(sim_threshold(1.0, 3.0, 0.5))
    for p in new:
        if p.source == "sim":
            assert p.info["source_rule"]["sigma_sim"] > p.info["source_rule"]["gamma"]


def test_informative_cheap_sim_is_still_preferred() -> None:
    """The error is tiny (std 0.05): gamma = 0.029 is below the sim's posterior std almost everywhere, so the
    rule leaves (4.21)'s simulation queries alone."""
    new = _run("threshold", 0.05, 5, 8)
    assert sum(p.source == "sim" for p in new) >= 7, [p.source for p in new]


def _fall_problem(rule: str, seed: int, k_fall: int) -> Problem:
    """40 simulations; the sim falls k_fall of 3 times for theta_0 > 0.6, where the cost minimum is."""
    rng = np.random.default_rng(0)
    X = rng.random((40, 2))
    y = 4 * (X[:, 0] - 0.8) ** 2 + 4 * (X[:, 1] - 0.5) ** 2
    k = np.where(X[:, 0] > 0.6, k_fall, 0) if k_fall < 3 else np.full(40, 3)
    falls = FallData(X, np.zeros(40), k, np.full(40, 3))
    return Problem(B, COSTS, _spec(1.0), X, np.zeros(40, dtype=int), y, np.random.default_rng(seed), falls)


def test_fall_gate_wins_over_the_threshold() -> None:
    """gamma = 0.58 with s_eps = 1: the rule wants real queries, but the (4.21) point x_t lies where the sim
    falls: there it must stay a simulation; a real query only ever where P_real(fall) <= p_fall_real."""
    gated = 0
    for seed in range(3):
        pb = _fall_problem("threshold", seed, 2)
        p = MultiFidelityES({**FAST, "source_rule": "threshold"}).propose(pb)
        p_fall = float(Models(pb).safety.p_fall(p.x[None])[0])
        r = p.info["source_rule"]
        if p.source == "real":
            assert p_fall <= 0.05 + 1e-9, (p.x, p_fall)
        if "P_real(fall) > p_fall_real at x_t" in r["why"]:
            gated += 1
            assert p.source == "sim" and r["sigma_sim"] <= r["gamma"] and p_fall > 0.05
    assert gated >= 1  # the gate was exercised, not just never needed


def test_no_safe_point_means_simulation() -> None:
    pb = _fall_problem("threshold", 0, 3)
    models = Models(pb)
    assert float(models.safety.p_fall(np.random.default_rng(1).random((256, 2))).min()) > 0.05
    p = MultiFidelityES({**FAST, "source_rule": "threshold"}).propose(pb)
    assert p.source == "sim"
    assert p.info["source_rule"]["why"].endswith("simulation at x_t")


def test_bad_rule_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="source_rule"):
        MultiFidelityES({**FAST, "source_rule": "ucb"})


def test_rule_sends_the_robot_to_the_real_argmax() -> None:
    """When the rule turns a simulation at x_t (the sim's argmax of (4.21)) into a real query, the robot goes to
    the real source's own argmax of dH_real / u_real, not to x_t: the simulation's best point is not where a
    real evaluation says most about the real minimum."""
    new = _run("threshold", 0.5, 40, 8)
    switched = [p for p in new if p.info["source_rule"]["source_dh"] == "sim" and p.source == "real"]
    assert switched
    for p in switched:
        x_t = np.asarray(p.info["source_rule"]["x_t"])
        assert p.info["dH_selected"] == pytest.approx(p.info["dH"]["real"])
        assert not np.allclose(p.x, x_t)


def test_target_rule_tests_the_simulation_where_the_real_trial_would_go() -> None:
    """Rule "target": MF-GP-UCB's fidelity test at the target fidelity's point. When (4.21) picks a simulation
    that the threshold still allows at x_t, the rule looks at x_real (the real source's argmax): resolved there
    (sigma_sim(x_real) <= gamma), the robot goes to x_real; not resolved, the simulation goes to x_real, not to
    x_t. sigma_sim(x_real) is the cost GP's simulation std at the proposed point."""
    out = _run("target", 0.5, 20, 10)
    tested = [p for p in out if "sigma_sim_real" in p.info["source_rule"]]
    assert tested
    kinds = set()
    for p in tested:
        rec = p.info["source_rule"]
        assert rec["sigma_sim"] > rec["gamma"]
        _, v = p.models.gp.predict(np.asarray(p.x)[None], np.zeros(1))
        assert rec["sigma_sim_real"] == pytest.approx(float(np.sqrt(v[0])), rel=1e-9)
        assert not np.allclose(p.x, rec["x_t"])
        if rec["sigma_sim_real"] <= rec["gamma"]:
            assert p.source == "real" and p.info["dH_selected"] == pytest.approx(p.info["dH"]["real"])
        else:
            assert p.source == "sim"
        kinds.add(p.source)
    assert kinds == {"sim", "real"}
    threshold = _run("threshold", 0.5, 20, 4)  # the default rule never looks at x_real
    assert all("sigma_sim_real" not in p.info["source_rule"] for p in threshold)
