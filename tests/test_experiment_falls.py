"""Falls as a constraint end to end: costing, the study's model data, the cost posterior next to falls, the
config keys, and a fresh toy study whose real queries avoid where the simulation fell."""

from __future__ import annotations

import io

import numpy as np
import pytest

from mfgait.errors import ConfigError
from mfgait.experiment import costing
from mfgait.experiment.config import parse_config
from mfgait.experiment.learn import learn, study_options
from mfgait.robot.outcome import TrialOutcome
from mfgait.study import Study

TOY = "mfgait.experiment.toy:toy_runner"


def make_cfg(tmp_path, falls="constraint", **extra):
    data = {
        "experiment": {"name": "toy", "plane": "sagittal", "seed": 1},
        "parameters": {"FootAngleY.P": [0.0, 4.0], "FootAngleY.D": [0.0, 4.0]},
        "sim": {"trials": 3, "workers": 1, "runner": TOY},
        "real": {"backend": "proxy"},
        "sources": {"sim": 1.0, "real": 3.0},
        "cost": {"s": 7.5, "gamma": 6.0, "lambda": 0.75, "psi_j": 25.0, "falls": falls},
        "model": {"mu_sim": 30.0, "mu_eps": -10.0, "s_tot": 10.0, "kappa": 0.6},
        "stop": {"eps_kld": "none", "max_iter": 4, "max_real": 3},
    }
    for k, v in extra.items():
        data.setdefault(k, {}).update(v)
    return parse_config(data, tmp_path / "toy.toml")


def _out(cost, fell, seed=0):
    return TrialOutcome(cost=cost, fell=fell, fall_time=2.0 if fell else None, distance=1.0, seed=seed)


def test_costing_constraint_mode_uses_only_the_runs_that_walked(tmp_path):
    cfg = make_cfg(tmp_path)
    params = {"FootAngleY.P": 1.0, "FootAngleY.D": 1.0}
    nu = costing.penalty(cfg, params)
    v, a = costing.sim_value(cfg, params, [_out(10.0, False), _out(3.0, True), _out(14.0, False)])
    assert v == pytest.approx(12.0 + nu) and a["falls"] == 1 and a["n_runs"] == 3 and a["cost_known"]
    v, a = costing.sim_value(cfg, params, [_out(3.0, True), _out(3.0, True)])
    assert a["cost_known"] is False and a["falls"] == 2 and v == pytest.approx(costing.j_max(cfg, "sim"))
    v, a = costing.real_value(cfg, params, None, True)
    assert a["fell"] and a["cost_known"] is False
    # the thesis's clip: a fall counts as J_max in the average
    clip = make_cfg(tmp_path, falls="clip")
    v, a = costing.sim_value(clip, params, [_out(10.0, False), _out(3.0, True), _out(14.0, False)])
    jm = costing.j_max(clip, "sim")
    assert v == pytest.approx(min((10.0 + 14.0 + jm - nu) / 3 + nu, jm)) and a["cost_known"]


def _study_with_falls(tmp_path, mode: str, name: str, fit: bool = False, transform: str | None = None):
    """A 1-D-like line of real trials: low costs walking, then falls told as J_max (as learn stores them).
    The model's hyperparameters are fixed (fit False; a MAP fit is the default since the hyperfit merge): the
    clip-mode dip this regression test reproduces is a property of these lengthscales."""
    s = Study.create(tmp_path / f"{name}.db", {"a": (0.0, 1.0), "b": (0.0, 1.0)}, {"sim": 1.0, "real": 3.0},
                     model={"lengthscales": [0.12, 0.12], "std_sim": 6.0, "std_err": 3.0, "noise_sim": 0.1,
                            "noise_real": 0.3, "mean_sim": 20.0, "mean_err": 0.0, "fit": fit},
                     options={"falls": mode, **({"transform": transform} if transform else {})})
    jmax = 45.0
    for a in np.linspace(0.05, 0.95, 10):
        fell = a > 0.62
        cost = jmax if fell else 12.0 - 6.0 * a
        s.add_trial({"a": float(a), "b": 0.5}, "real", cost, user_attrs={"fell": bool(fell)})
        s.add_trial({"a": float(a), "b": 0.3}, "sim", cost if not fell else jmax,
                    user_attrs={"falls": 3 if fell else 0, "n_runs": 3})
    return s


def test_fall_trials_never_push_the_cost_posterior_below_the_observations(tmp_path):
    """Regression of docs/RESULTS.md (d): with falls stored as J_max (clip) the posterior dips below every
    observed cost next to the fall boundary; as a constraint, the fallen trials do not enter the cost GP."""
    from mfgait.bo.methods import Models, Problem

    grid = np.stack([np.linspace(0, 1, 401), np.full(401, 0.5)], 1)
    lows = {}
    for mode in ("clip", "constraint"):
        s = _study_with_falls(tmp_path, mode, mode)
        X, d, y, falls = s.model_data()
        assert (falls is None) == (mode == "clip")
        known_real = [t.value for t in s.complete_trials() if t.source == "real" and not t.user_attrs["fell"]]
        pb = Problem(s.bounds, {}, s.model, X, d, y, np.random.default_rng(0), falls)
        m = Models(pb, s.model_options).cost(grid, 1.0)["mean"]
        lows[mode] = float(m.min()) - (min(known_real) - 3 * s.model.noise_real)
        s.close()
    assert lows["clip"] < 0  # the defect, reproduced
    assert lows["constraint"] >= 0


def test_with_the_default_fitted_log_model_no_dip_where_the_robot_is_likely_to_walk(tmp_path):
    """The same line with learn's default model (MAP-fitted hyperparameters, log-cost GP). Over the points more
    likely to walk than to fall (P_real(fall) <= p_safe = 0.5, where Entropy Search's p_min lives) the
    posterior mean stays above the lowest observed cost minus 3 noise stds. Its global minimum lies in the
    fall region, where no cost was observed: the fitted GP continues the observed downward trend there
    (12 - 6a reaches 8.2 at the boundary a = 0.63); that is extrapolation, not a dip pulled by the falls,
    and neither p_min nor the recommendation looks there."""
    from mfgait.bo.methods import Models, Problem

    grid = np.stack([np.linspace(0, 1, 401), np.full(401, 0.5)], 1)
    s = _study_with_falls(tmp_path, "constraint", "fitlog", fit=True, transform="log")
    X, d, y, falls = s.model_data()
    known_real = [t.value for t in s.complete_trials() if t.source == "real" and not t.user_attrs["fell"]]
    models = Models(Problem(s.bounds, {}, s.model, X, d, y, np.random.default_rng(0), falls), s.model_options)
    m = models.cost(grid, 1.0)["mean"]
    walks = models.safety.p_fall(grid) <= models.safety.p_safe
    assert walks.sum() > 100 and grid[walks, 0].max() < 0.75  # the model sees the fall boundary near a = 0.63
    assert m[walks].min() >= min(known_real) - 3 * s.model.noise_real
    assert grid[np.argmin(m), 0] > grid[walks, 0].max()  # the global minimum is in the unobserved fall region
    s.close()


def test_model_data_in_constraint_mode(tmp_path):
    s = _study_with_falls(tmp_path, "constraint", "md")
    X, d, y, falls = s.model_data()
    n_fell = sum(1 for t in s.complete_trials() if t.user_attrs.get("fell") or t.user_attrs.get("falls") == 3)
    assert len(y) == len(s.complete_trials()) - n_fell and np.all(y < 45.0)
    assert len(falls) == len(s.complete_trials()) and falls.k.sum() == 3 * (n_fell // 2) + n_fell // 2
    rec = s.recommend()
    assert "safe" in rec and (rec["p_fall"] is not None) == (rec["x"] is not None)
    s.close()


def test_study_options_and_clip_mode_reproduce_the_thesis(tmp_path):
    cfg = make_cfg(tmp_path)
    o = study_options(cfg, "mfes")
    assert o["falls"] == "constraint" and o["transform"] == "log" and o["p_fall_real"] == 0.05
    assert o["fall_budget"] == 0.5 and o["real_teach"] is True and o["fall_model"] == {"fit_err": True}
    o = study_options(make_cfg(tmp_path, falls="clip"), "mfes")
    assert o["falls"] == "clip" and o["transform"] == "identity" and "p_fall_real" not in o
    # the thesis's behaviour: no fall model, so no budget, no teach rule, no error fit
    assert not {"fall_budget", "real_teach", "fall_model"} & set(o)
    # the per-trial gate alone, as before the budget
    o = study_options(make_cfg(tmp_path, safety={"fall_budget": "none", "fit_fall_error": False}), "mfes")
    assert not {"fall_budget", "real_teach", "fall_model"} & set(o) and o["p_fall_real"] == 0.05


@pytest.mark.parametrize("section,key,value,match", [
    ("cost", "falls", "ignore", "must be one of constraint, clip"),
    ("safety", "p_fall_real", 1.5, "a probability must be in"),
    ("safety", "p_fall_recommend", 0.0, "must be > 0"),
    ("safety", "p_fall", 0.1, "unknown key"),
    ("model", "transform", "sqrt", "must be one of identity, log"),
])
def test_bad_fall_keys_name_the_file_and_key(tmp_path, section, key, value, match):
    with pytest.raises(ConfigError, match=match) as e:
        make_cfg(tmp_path, **{section: {key: value}})
    assert f"[{section}] {key}" in str(e.value) and "toy.toml" in str(e.value)


@pytest.mark.slow
def test_fresh_toy_study_real_queries_avoid_where_the_simulation_fell(tmp_path):
    """Sim falls beyond |theta| > 3.2, the 'robot' beyond 3.0: no real query at a predicted P(fall) > 0.05 and
    none where a simulated batch fell; the progress line shows P(fall)."""
    cfg = make_cfg(tmp_path, sim={"world": {"fall_norm": 3.2}}, real={"world": {"fall_norm": 3.0}},
                   stop={"max_iter": 30, "max_real": 10})
    out = io.StringIO()
    summary = learn(cfg, tmp_path / "toy.db", "mfes", out=out)
    s = Study.load(tmp_path / "toy.db")
    done = s.complete_trials()
    sim_fell = [t.x for t in done if t.source == "sim" and t.user_attrs.get("falls")]
    assert sim_fell  # the simulation did explore the fall region
    for t in done:
        if t.source == "real" and t.origin == "proposed":
            assert t.info["p_fall"] <= 0.05 and t.info["real_allowed"]
            assert np.linalg.norm(t.x) <= 3.0
    assert summary.real_falls == 0
    assert "P(fall)" in out.getvalue()
    rec = done[-1].info["recommendation"]
    assert rec["x"] is None or (rec["mean"] > 0 and rec["p_fall"] <= 0.05)
    for t in done:  # no stored recommendation is unsafe or negative
        r = t.info.get("recommendation") or {}
        if r.get("x") is not None:
            assert r["p_fall"] <= 0.05 and r["mean"] > 0
    s.close()


def test_operator_console_shows_predicted_cost_and_fall_probability_before_the_trial():
    from mfgait.robot.base import RealRequest
    from mfgait.robot.operator import OperatorConsole

    out = io.StringIO()
    req = RealRequest(number=7, params={"FootAngleY.P": 0.5}, gains={"FootAngleY.P": 0.5}, plane="sagittal", seed=1,
                      predicted_real=(0.048, 0.01), p_fall=0.031)
    res = OperatorConsole(io.StringIO("\n12.5\n\n"), out).run(req)
    text = out.getvalue()
    trigger = text.index("Press Enter to start")
    assert text.index("predicted fall probability: 0.031") < trigger
    assert text.index("predicted real cost: 0.048") < trigger
    assert res.kind == "cost"
    assert "real falls so far" not in text  # no check without one

    out = io.StringIO()
    req.fall_check = {"n": 9, "observed": 2, "expected": 0.31, "p_value": 0.035, "under_predicts": True}
    OperatorConsole(io.StringIO("\n12.5\n\n"), out).run(req)
    text = out.getvalue()
    trigger = text.index("Press Enter to start")
    assert text.index("real falls so far: 2 in 9 proposed real trials (the fall model expected 0.31)") < trigger
    assert text.index("WARNING: that many falls had a probability of 0.035") < trigger


def test_learn_warns_when_the_robot_falls_where_the_simulation_walks(tmp_path):
    """The 'robot' falls beyond |theta| > 0.8, the simulation only in the box's far corner: real trials fall
    where the fall model, taught by the simulation, predicted P(fall) <= 0.05; learn warns once the falls are
    significantly more than predicted, and the summary states the check (mfgait.bo.fall_calibration)."""
    from mfgait.bo.fall_calibration import check
    from mfgait.experiment.learn import real_fall_calibration

    # the per-trial gate with the fixed error latent (the behaviour before the fall budget): falls to check
    cfg = make_cfg(tmp_path, sim={"world": {"fall_norm": 5.0}}, real={"world": {"fall_norm": 0.8}},
                   stop={"max_iter": 40, "max_real": 8}, safety={"fall_budget": "none", "fit_fall_error": False})
    out = io.StringIO()
    summary = learn(cfg, tmp_path / "toy.db", "mfes", out=out)
    text = out.getvalue()
    s = Study.load(tmp_path / "toy.db")
    real = [t for t in s.complete_trials() if t.source == "real" and t.info.get("p_fall") is not None]
    cal = real_fall_calibration(s)
    assert cal == summary.fall_calibration
    assert cal == check([t.info["p_fall"] for t in real], [bool(t.user_attrs.get("fell")) for t in real])
    assert summary.real_falls >= 2 and cal.observed == summary.real_falls  # every real trial was proposed
    assert cal.under_predicts and "WARNING: the robot fell in" in text
    assert "real falls against the fall model" in text and "under-predicts" in text
    first = text.index("WARNING: the robot fell in")
    assert text.rfind("FELL", 0, first) != -1  # the warning follows a fall
    assert cal.to_dict() == {"n": cal.n, "observed": cal.observed, "expected": cal.expected,
                             "p_value": cal.p_value, "under_predicts": True}
    # the real backend's request carries the check of the trials before it (shown by the operator console)
    from mfgait.experiment.learn import Learner

    request = Learner(cfg, s, None, None, io.StringIO()).real_request(real[-1])
    assert request.fall_check == cal.to_dict()
    s.close()


def test_with_the_defaults_one_fall_where_the_simulation_walks_keeps_the_robot_off(tmp_path):
    """The same worlds with the defaults (fall budget 0.5, the error latent fitted on the real outcomes): after
    the first real fall the fitted error latent raises the predicted real fall risk where the robot falls and
    no second real trial falls (the gate alone: at least 2 falls, the test above); the budget is shown."""
    cfg = make_cfg(tmp_path, sim={"world": {"fall_norm": 5.0}}, real={"world": {"fall_norm": 0.8}},
                   stop={"max_iter": 40, "max_real": 8})
    out = io.StringIO()
    summary = learn(cfg, tmp_path / "toy.db", "mfes", out=out)
    s = Study.load(tmp_path / "toy.db")
    real = [t for t in s.complete_trials() if t.source == "real"]
    fell = [t.number for t in real if t.user_attrs.get("fell")]
    assert summary.real_falls <= 1 and len(fell) <= 1
    if fell:
        after = [t for t in real if t.number > fell[0]]
        assert all(t.info["fall_model"]["error_fit"]["std_err"] > 0.5 for t in after)
    assert "fall budget: " in out.getvalue()
    s.close()
