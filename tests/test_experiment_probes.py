"""Robustness probes ([sim] probes, [sim.probe]): extra simulated runs under a disturbance that count towards
an evaluation's falls and never its cost, so the fall model (and with it the real queries and the
recommendation) keeps away from gains that only walk on flat ground."""

from __future__ import annotations

import io

import numpy as np
import pytest

from mfgait.errors import ConfigError
from mfgait.experiment import costing
from mfgait.experiment.config import DEFAULT_PROBE, parse_config
from mfgait.experiment.learn import learn
from mfgait.robot.outcome import TrialOutcome
from mfgait.study import Study

TOY = "mfgait.experiment.toy:toy_runner"


def _data(**extra):
    data = {
        "experiment": {"name": "toy", "plane": "sagittal", "seed": 3},
        "parameters": {"FootAngleY.P": [0.0, 4.0], "FootAngleY.D": [0.0, 4.0]},
        "sim": {"trials": 3, "workers": 1},
        "real": {"backend": "proxy"},
        "sources": {"sim": 1.0, "real": 3.0},
        "cost": {"s": 7.5, "gamma": 6.0, "lambda": 0.75, "psi_j": 25.0},
        "model": {"mu_sim": 30.0, "mu_eps": -10.0, "s_tot": 10.0, "kappa": 0.6},
        "stop": {"eps_kld": "none", "max_iter": 4, "max_real": 3},
    }
    for k, v in extra.items():
        data.setdefault(k, {}).update(v)
    return data


def _out(cost, fell):
    return TrialOutcome(cost=cost, fell=fell, fall_time=2.0 if fell else None, distance=1.0, seed=0)


def test_probe_falls_count_towards_the_falls_and_never_the_cost(tmp_path):
    cfg = parse_config(_data(sim={"runner": TOY, "probe": {"fall_norm": 1.0}}), tmp_path / "c.toml")
    params = {"FootAngleY.P": 1.0, "FootAngleY.D": 1.0}
    nu = costing.penalty(cfg, params)
    runs = [_out(10.0, False), _out(14.0, False), _out(12.0, False)]
    v0, a0 = costing.sim_value(cfg, params, runs)
    v, a = costing.sim_value(cfg, params, runs, probes=[_out(99.0, True)])
    assert v == v0 == pytest.approx(12.0 + nu)  # the probe's cost (99) is not in the average
    assert (a0["falls"], a0["n_runs"]) == (0, 3) and (a["falls"], a["n_runs"]) == (0, 3)  # not the fall counts
    assert a["probe_falls"] == 1 and a["probe_n"] == 1 and len(a["probe_runs"]) == 1 and a["cost_known"]
    v, a = costing.sim_value(cfg, params, [_out(1.0, True)] * 3, probes=[_out(99.0, False)])
    assert not a["cost_known"] and (a["falls"], a["n_runs"], a["probe_falls"]) == (3, 3, 0)
    clip = parse_config(_data(sim={"runner": TOY}, cost={"falls": "clip"}), tmp_path / "c.toml")
    with pytest.raises(ValueError, match="constraint"):
        costing.sim_value(clip, params, runs, probes=[_out(99.0, True)])


def test_probe_defaults_and_config_errors(tmp_path):
    p = tmp_path / "c.toml"
    assert parse_config(_data(), p).sim.probes == 0  # opt-in (docs/config.md says why)
    builtin = parse_config(_data(sim={"probes": 1}), p)  # the MuJoCo simulation: the default probe
    assert builtin.sim.probes == 1 and builtin.sim.probe == DEFAULT_PROBE
    asked = parse_config(_data(sim={"runner": TOY, "probes": 2, "probe": {"fall_norm": 2.0}}), p)
    assert asked.sim.probes == 2 and asked.sim.probe == {"fall_norm": 2.0}
    with pytest.raises(ConfigError, match=r"c\.toml: \[sim\] probes = 1: needs \[cost\] falls"):
        parse_config(_data(sim={"probes": 1}, cost={"falls": "clip"}), p)
    with pytest.raises(ConfigError, match=r"\[sim\] probes = 1: with a custom \[sim\] runner"):
        parse_config(_data(sim={"runner": TOY, "probes": 1}), p)
    with pytest.raises(ConfigError, match=r"c\.toml: \[sim\] probe.*unknown world parameter 'pushy'"):
        parse_config(_data(sim={"probe": {"pushy": 3}}), p)
    with pytest.raises(ConfigError, match=r"c\.toml: \[sim\] probes = -1"):
        parse_config(_data(sim={"probes": -1}), p)


def _toy_run(tmp_path, name, probes, probe_norm, max_iter):
    """Toy: the undisturbed simulation falls beyond |theta| > 4.0 and the 'robot' beyond 3.8, but under the
    probe's disturbance the gains fall beyond |theta| > probe_norm; the proxy's optimum (2.8, 1.2) has norm 3.05."""
    cfg = parse_config(_data(sim={"runner": TOY, "world": {"fall_norm": 4.0, "optimum": [2.6, 1.0]}, "probes": probes,
                                  "probe": {"fall_norm": probe_norm}},
                             real={"world": {"fall_norm": 3.8, "optimum": [2.8, 1.2]}},
                             stop={"max_iter": max_iter, "max_real": 8}), tmp_path / f"{name}.toml")
    learn(cfg, tmp_path / f"{name}.db", "mfes", out=io.StringIO())
    with Study.load(tmp_path / f"{name}.db") as s:
        done = s.complete_trials()
    reals = [t.x for t in done if t.source == "real" and t.origin == "proposed"]
    recs = [t.info["recommendation"]["x"] for t in done if (t.info.get("recommendation") or {}).get("x") is not None]
    return done, reals, recs


def test_probes_keep_real_queries_and_the_recommendation_where_the_probe_walks(tmp_path):
    """With three probes per evaluation no real query and no stored recommendation lies where the probe falls;
    every sim evaluation stores its probe runs with seeds of their own."""
    done, reals, recs = _toy_run(tmp_path, "p28", 3, 2.8, 30)
    sims = [t for t in done if t.source == "sim"]
    assert sims and all(t.user_attrs["n_runs"] == 3 and t.user_attrs["probe_n"] == 3 for t in sims)
    seeds = [r["seed"] for t in sims for r in t.user_attrs["probe_runs"]]
    assert len(set(seeds)) == len(seeds)
    assert all(r["seed"] not in seeds for t in sims for r in t.user_attrs["runs"])
    assert any(t.user_attrs["probe_falls"] for t in sims)  # the probe did find the fragile region
    assert reals and recs
    assert all(np.linalg.norm(x) <= 2.8 for x in reals + recs)


def test_without_probes_the_same_run_goes_where_the_disturbed_robot_falls(tmp_path):
    """The control: probe-fragile beyond 1.8. Without probes real queries or recommendations go beyond it; with
    three probes per evaluation none does."""
    _, reals0, recs0 = _toy_run(tmp_path, "off", 0, 1.8, 30)
    assert any(np.linalg.norm(x) > 1.8 for x in reals0 + recs0)
    _, reals1, recs1 = _toy_run(tmp_path, "on", 3, 1.8, 30)
    assert all(np.linalg.norm(x) <= 1.8 for x in reals1 + recs1)
