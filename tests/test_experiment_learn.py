"""The learning loop with fakes: a fast analytic simulator and a scripted real backend."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from mfgait.errors import AbortRequested, BackendError, ConfigError
from mfgait.experiment.config import parse_config
from mfgait.experiment.learn import Learner, learn, open_study
from mfgait.experiment.sim_eval import SIM_STREAM, SimBatch, trial_seed
from mfgait.experiment.toy import toy_runner
from mfgait.robot.base import RealResult
from mfgait.robot.command import TrialFailed
from mfgait.study import Study

TOY = "mfgait.experiment.toy:toy_runner"


def make_cfg(tmp_path, cost=None, **stop):
    data = {
        "experiment": {"name": "toy", "plane": "sagittal", "seed": 5},
        "parameters": {"FootAngleY.P": [0.0, 4.0], "FootAngleY.D": [0.0, 4.0]},
        "fixed_gains": {"ArmAngleY.P": 1.0},
        "sim": {"trials": 3, "workers": 1, "runner": TOY, "average": "mean"},
        "real": {"backend": "operator"},
        "sources": {"sim": 1.0, "real": 10.0},
        "cost": {"s": 7.5, "gamma": 6.0, "lambda": 0.75, "psi_j": 25.0, **(cost or {})},
        "model": {"mu_sim": 30.0, "mu_eps": -10.0, "s_tot": 10.0, "kappa": 0.6},
        "stop": {"eps_kld": "none", "max_iter": 4, "max_real": min(3, stop.get("max_iter", 4)), **stop},
    }
    return parse_config(data, tmp_path / "toy.toml")


class ScriptedBackend:
    """A real backend that returns (or raises) scripted results and records the requests."""

    name = "scripted"

    def __init__(self, script):
        self.script = list(script)
        self.requests = []

    def run(self, request):
        self.requests.append(request)
        item = self.script.pop(0)
        if isinstance(item, BaseException):
            raise item
        return item

    def close(self):
        pass


def nu(theta, s=7.5, gamma=6.0, lam=0.75, theta_max=(4.0, 4.0)):
    """Eq. (5.6), written out independently."""
    return s / (1.0 + math.exp(-gamma * (np.linalg.norm(theta) - lam * np.linalg.norm(theta_max))))


def expected_sim(cfg, number, params):
    fn = toy_runner("sim", {}, {}, "sagittal")
    gains = {"ArmAngleY.P": 1.0, **params}
    outs = [fn(gains, trial_seed(cfg.seed, SIM_STREAM, number, k)) for k in range(cfg.sim.trials)]
    jmax = 30.0 + 25.0
    per = [jmax - nu(list(params.values())) if o.fell else o.cost for o in outs]
    return min(float(np.mean(per)) + nu(list(params.values())), jmax)


def enqueue(study, points):
    for params, source in points:
        study.enqueue(params, source)


def test_loop_tells_each_trial_with_the_thesis_cost(tmp_path):
    cfg = make_cfg(tmp_path)
    study, new = open_study(cfg, tmp_path / "s.db", "mfes")
    assert new
    A = {"FootAngleY.P": 1.0, "FootAngleY.D": 0.5}
    B = {"FootAngleY.P": 2.0, "FootAngleY.D": 1.0}
    C = {"FootAngleY.P": 3.9, "FootAngleY.D": 3.9}  # toy falls here (norm > 6)
    D = {"FootAngleY.P": 0.5, "FootAngleY.D": 0.5}
    E = {"FootAngleY.P": 3.0, "FootAngleY.D": 3.0}
    enqueue(study, [(A, "sim"), (B, "real"), (C, "sim"), (D, "real"), (E, "real")])
    real = ScriptedBackend([RealResult("cost", 5.0), RealResult("skip"), RealResult("fall")])
    out = io.StringIO()
    with SimBatch(TOY, "sim", {}, {}, "sagittal", workers=1) as sim:
        summary = Learner(cfg, study, sim, real, out).run()
    t = {tr.number: tr for tr in Study.load(tmp_path / "s.db").trials}
    assert [t[i].state for i in range(5)] == ["complete", "complete", "complete", "fail", "complete"]
    assert t[0].value == pytest.approx(expected_sim(cfg, 0, A), rel=1e-12)
    assert t[1].value == pytest.approx(min(5.0 + nu([2.0, 1.0]), 20.0 + 25.0), rel=1e-12)
    assert t[2].user_attrs["falls"] == 3 and t[2].value == pytest.approx(55.0)  # falls count as J_max = 30 + 25
    assert t[3].reason == "skipped by the operator"
    assert t[4].value == pytest.approx(45.0) and t[4].user_attrs["fell"] is True  # real J_max = 30 - 10 + 25
    assert summary.stop_reason.startswith("max_iter") and summary.n_real == 2 and summary.n_sim == 2
    assert summary.real_falls == 1
    # the real requests carry the full gains, the penalty and the model's predictions
    r0 = real.requests[0]
    assert r0.gains == {"ArmAngleY.P": 1.0, **B} and r0.penalty == pytest.approx(nu([2.0, 1.0]))
    assert r0.predicted_real is not None and r0.predicted_sim is not None and r0.predicted_real[1] > 0
    text = out.getvalue()
    assert text.count("  sim   ") == 2 and text.count("  real  ") == 3
    assert "stopped: max_iter reached" in text and "FELL" in text and "skipped" in text


def test_pending_trial_is_rerun_first_with_the_same_result(tmp_path):
    cfg = make_cfg(tmp_path, max_iter=2)
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    A = {"FootAngleY.P": 1.5, "FootAngleY.D": 0.25}
    enqueue(study, [(A, "sim"), (A, "real")])
    pend = study.ask()  # asked, never told: what a killed run leaves behind
    assert pend.state == "running"
    study.close()
    out = io.StringIO()
    summary = learn(cfg, tmp_path / "s.db", "mfes", out=out, real=ScriptedBackend([RealResult("cost", 1.0)]))
    assert "resuming: 1 pending trial(s)" in out.getvalue()
    trials = Study.load(tmp_path / "s.db").trials
    assert len(trials) == 2 and all(tr.state == "complete" for tr in trials)
    assert trials[0].user_attrs["rerun"] is True
    assert trials[0].value == pytest.approx(expected_sim(cfg, 0, A), rel=1e-12)
    assert summary.evaluated_now == 2


def test_abort_abandons_the_trial_and_a_rerun_goes_on(tmp_path):
    cfg = make_cfg(tmp_path, max_iter=2)
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    A = {"FootAngleY.P": 1.0, "FootAngleY.D": 1.0}
    enqueue(study, [(A, "real"), (A, "real"), (A, "real")])
    study.close()
    s1 = learn(cfg, tmp_path / "s.db", "mfes", out=io.StringIO(),
               real=ScriptedBackend([RealResult("cost", 2.0), AbortRequested("operator said abort")]))
    assert s1.aborted and s1.stop_reason is None
    states = [tr.state for tr in Study.load(tmp_path / "s.db").trials]
    assert states == ["complete", "abandoned", "waiting"]
    s2 = learn(cfg, tmp_path / "s.db", "mfes", out=io.StringIO(), real=ScriptedBackend([RealResult("cost", 3.0)]))
    assert not s2.aborted and s2.iterations == 2
    assert [tr.state for tr in Study.load(tmp_path / "s.db").trials] == ["complete", "abandoned", "complete"]


def test_repeated_backend_failures_stop_with_a_clear_error(tmp_path):
    cfg = make_cfg(tmp_path, max_iter=5)
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    A = {"FootAngleY.P": 1.0, "FootAngleY.D": 1.0}
    enqueue(study, [(A, "real")] * 4)
    study.close()
    real = ScriptedBackend([TrialFailed(f"command exited with status {k}") for k in (1, 2, 3)])
    with pytest.raises(BackendError, match="3 trials in a row failed.*status 3"):
        learn(cfg, tmp_path / "s.db", "mfes", out=io.StringIO(), real=real)
    trials = Study.load(tmp_path / "s.db").trials
    assert [tr.state for tr in trials[:3]] == ["fail"] * 3
    assert trials[1].reason == "command exited with status 2"
    assert all(tr.value is None for tr in trials)


def test_random_search_uses_the_real_source_only(tmp_path):
    cfg = make_cfg(tmp_path, max_iter=10, max_real=6)
    real = ScriptedBackend([RealResult("cost", float(k)) for k in (9, 3, 7, 2, 8, 6)])
    out = io.StringIO()
    summary = learn(cfg, tmp_path / "r.db", "random", out=out, real=real)
    study = Study.load(tmp_path / "r.db")
    assert study.method == "random" and list(study.sources) == ["real"]
    assert summary.n_real == 6 and summary.n_sim == 0
    assert all(r.predicted_real is None for r in real.requests)
    assert study.options["rho"] == 0.125
    assert summary.best_real["cost"] == pytest.approx(2.0 + nu(list(study.trials[3].params.values())))


def test_a_study_of_another_config_is_refused(tmp_path):
    cfg = make_cfg(tmp_path)
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    study.close()
    other = parse_config({**_raw(cfg), "parameters": {"FootAngleY.P": [0.0, 2.0], "FootAngleY.D": [0.0, 4.0]}},
                         tmp_path / "other.toml")
    with pytest.raises(ConfigError, match="use --study"):
        open_study(other, tmp_path / "s.db", "mfes")
    with pytest.raises(ConfigError, match="method 'mfes', not 'random'"):
        open_study(cfg, tmp_path / "s.db", "random")


def _raw(cfg):
    return {
        "experiment": {"name": "toy"},
        "parameters": {p.name: [p.low, p.high] for p in cfg.parameters},
        "sources": dict(cfg.costs),
        "sim": {"runner": TOY},
    }


def test_parallel_batch_equals_serial(tmp_path):
    gains = {"FootAngleY.P": 1.0, "FootAngleY.D": 2.0}
    seeds = [11, 12, 13, 14]
    with SimBatch(TOY, "sim", {}, {}, "sagittal", workers=1) as s1:
        a = [o.cost for o in s1.run(gains, seeds)]
    with SimBatch(TOY, "sim", {}, {}, "sagittal", workers=2) as s2:
        b = [o.cost for o in s2.run(gains, seeds)]
        assert [o.seed for o in s2.run(gains, seeds)] == seeds
    assert a == b
    assert len(set(a)) == 4  # the seeds differ, so the noisy trials differ


class NaNBatch:
    """A simulation source whose trials return NaN costs."""

    workers = 1

    def run(self, gains, seeds, probe_seeds=()):
        from mfgait.robot.outcome import TrialOutcome

        return [TrialOutcome(cost=float("nan"), seed=s) for s in [*seeds, *probe_seeds]]

    def close(self):
        pass


def test_nan_costs_fail_the_trial_and_store_no_value(tmp_path):
    cfg = make_cfg(tmp_path, max_iter=2)
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    A = {"FootAngleY.P": 1.0, "FootAngleY.D": 1.0}
    enqueue(study, [(A, "sim"), (A, "real"), (A, "real"), (A, "real")])
    real = ScriptedBackend([RealResult("cost", float("nan")), RealResult("cost", 1.0), RealResult("cost", 2.0)])
    out = io.StringIO()
    Learner(cfg, study, NaNBatch(), real, out).run()
    trials = Study.load(tmp_path / "s.db").trials
    assert [t.state for t in trials] == ["fail", "fail", "complete", "complete"]
    assert "non-finite" in trials[0].reason and "non-finite" in trials[1].reason
    assert trials[0].value is None and trials[1].value is None
    assert out.getvalue().count("FAILED") == 2


def test_mujoco_sim_and_proxy_end_to_end(tmp_path):
    """The real pieces: MuJoCo trials in a worker process (sim) and in-process (proxy), costed by mfgait.cost."""
    from mfgait.cost import log_integral
    from mfgait.sim import SimRunner, TrialConfig

    data = {
        "experiment": {"name": "mj", "seed": 1},
        "parameters": {"FootAngleY.P": [0.0, 2.0], "FootAngleY.D": [0.0, 2.0]},
        "sim": {"trials": 2, "workers": 2},
        "real": {"backend": "proxy"},
        "sources": {"sim": 1.0, "real": 10.0},
        "cost": {"walk_in_place": 0.3, "walk_forward": 0.7, "s": 0.027, "gamma": 12.0, "psi_j": 0.089},
        "model": {"mu_sim": 0.0242, "mu_eps": 0.0342, "s_tot": 0.05, "noise_sim": 0.001, "noise_real": 0.008},
        "stop": {"eps_kld": "none", "max_iter": 2, "max_real": 1},
    }
    cfg = parse_config(data, tmp_path / "mj.toml")
    study, _ = open_study(cfg, tmp_path / "mj.db", "mfes")
    A = {"FootAngleY.P": 0.3, "FootAngleY.D": 0.1}
    enqueue(study, [(A, "sim"), (A, "real")])
    study.close()
    summary = learn(cfg, tmp_path / "mj.db", "mfes", out=io.StringIO())
    assert summary.iterations == 2
    trials = Study.load(tmp_path / "mj.db").trials
    trial = TrialConfig(walk_in_place=0.3, walk_forward=0.7)
    sim_runner, proxy_runner = SimRunner("sim"), SimRunner("proxy")
    seeds = [trial_seed(1, SIM_STREAM, 0, k) for k in range(2)]
    integrals = [log_integral(sim_runner.run(A, s, trial, log_joints=False).log, "sagittal") for s in seeds]
    nu0 = 0.027 / (1 + math.exp(-12.0 * (math.hypot(0.3, 0.1) - 0.75 * math.hypot(2.0, 2.0))))
    assert trials[0].value == pytest.approx(np.mean(integrals) + nu0, rel=1e-9)
    from mfgait.experiment.sim_eval import REAL_STREAM

    real_log = proxy_runner.run(A, trial_seed(1, REAL_STREAM, 1), trial, log_joints=False).log
    assert trials[1].value == pytest.approx(log_integral(real_log, "sagittal") + nu0, rel=1e-9)
    assert trials[1].value != trials[0].value


def test_resuming_with_another_cost_setup_is_refused_and_model_is_kept(tmp_path):
    cfg = make_cfg(tmp_path, max_iter=1)
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    study.enqueue({"FootAngleY.P": 1.0, "FootAngleY.D": 1.0}, "real")
    study.close()
    changed = make_cfg(tmp_path, max_iter=1)
    changed.cost.psi_j = 3.0
    with pytest.raises(ConfigError, match=r"\[cost\] psi_j = 25.0.*now has 3.0"):
        open_study(changed, tmp_path / "s.db", "mfes")
    # a config whose prior means changed since (e.g. a new calibration): J_max still uses the stored model
    recal = make_cfg(tmp_path, max_iter=1)
    recal.model.mu_sim = 1000.0
    out = io.StringIO()
    learn(recal, tmp_path / "s.db", "mfes", out=out, real=ScriptedBackend([RealResult("fall")]))
    assert "keeps the GP model it was created with" in out.getvalue()
    assert Study.load(tmp_path / "s.db").trials[0].value == pytest.approx(30.0 - 10.0 + 25.0)


def test_learn_command_reports_bad_input_in_one_line(tmp_path, capsys):
    from mfgait.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text('[experiment]\nname = "x"\n[parameters]\n"FootAngleY.P" = [1.0, 0.0]\n'
                   '[sources]\nsim = 1\nreal = 2\n')
    assert main(["learn", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "low must be < high" in err and str(bad) in err
    assert main(["learn", str(bad), "--workers", "0"]) == 2
    assert "--workers 0" in capsys.readouterr().err
    assert main(["learn", str(tmp_path / "missing.toml")]) == 2
    assert "config file not found" in capsys.readouterr().err
    notdb = tmp_path / "x.db"
    notdb.write_text("not a database")
    good = tmp_path / "good.toml"
    good.write_text('[experiment]\nname = "x"\n[parameters]\n"FootAngleY.P" = [0.0, 1.0]\n'
                    '[sources]\nsim = 1\nreal = 2\n')
    assert main(["learn", str(good), "--study", str(notdb)]) == 2
    assert "not an mfgait study" in capsys.readouterr().err


def test_a_dying_sim_worker_is_a_clear_error():
    with SimBatch("mfgait.experiment.toy:crashing_runner", "sim", {}, {}, "sagittal", workers=2) as sim:
        with pytest.raises(BackendError, match="simulation worker process died.*new workers"):
            sim.run({"FootAngleY.P": 1.0}, [1, 2])


def test_simulation_only_run_with_entropy_search(tmp_path):
    """[real] backend = "sim" with --method es: the KLD-stop setting of thesis Fig. 5.3."""
    cfg = make_cfg(tmp_path, max_iter=3)
    cfg.real.backend = "sim"
    cfg.cost.falls = "clip"  # the thesis's clipped cost (the constraint mode is tested in test_experiment_falls)
    out = io.StringIO()
    summary = learn(cfg, tmp_path / "es.db", "es", out=out)
    study = Study.load(tmp_path / "es.db")
    assert study.method == "es" and list(study.sources) == ["real"]
    trials = study.trials
    assert summary.iterations == 3 and all(t.source == "real" and t.state == "complete" for t in trials)
    assert all(t.info.get("kld_raw") is not None and t.info.get("kld_filtered") is not None for t in trials)
    for t in trials:  # the N-trial simulated cost, clipped with the real prior mean (30 - 10 + 25)
        fn = toy_runner("sim", {}, {}, "sagittal")
        outs = [fn(cfg.gains(t.params), trial_seed(cfg.seed, SIM_STREAM, t.number, k)) for k in range(3)]
        jm = 45.0
        th = list(t.params.values())
        per = [jm - nu(th) if o.fell else o.cost for o in outs]
        assert t.value == pytest.approx(min(np.mean(per) + nu(th), jm), rel=1e-12)
        assert t.user_attrs["backend"] == "sim"


def test_progress_shows_the_source_ratio_and_warns_once_without_real_data(tmp_path):
    from types import SimpleNamespace

    from mfgait.experiment.learn import WARN_MIN_SIMS, sim_budget, source_ratio

    assert source_ratio({"acq": {"sim": 2.0, "real": 0.5}}) == pytest.approx(0.25)
    assert source_ratio({"acq": {"sim": None, "real": 0.5}}) is None and source_ratio({}) is None
    # a budget of 2 simulations: a warning below r:s = 1. falls = "clip": with the default "constraint" (since
    # the fallmodel merge) the fall model's prior alone allows no real query on a study without data
    # (P_real(fall) >= 0.10 > p_fall_real everywhere), so no proposal has a real acquisition value and r:s
    cfg = make_cfg(tmp_path, cost={"falls": "clip"}, max_iter=2)
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    assert sim_budget(study) == 2 < WARN_MIN_SIMS
    out = io.StringIO()
    with SimBatch(TOY, "sim", {}, {}, "sagittal", workers=1) as sim:
        learner = Learner(cfg, study, sim, ScriptedBackend([RealResult("cost", 1.0)] * 2), out)
        learner.warn_no_real(SimpleNamespace(info={"acq": {"sim": 1.0, "real": 0.4}}))
        learner.warn_no_real(SimpleNamespace(info={"acq": {"sim": 1.0, "real": 0.1}}))  # once only
        assert out.getvalue().count("warning: a real experiment is worth 0.40 of its cost") == 1
        assert "at most 2 simulations" in out.getvalue()
        quiet = Learner(cfg, study, sim, ScriptedBackend([]), io.StringIO())
        quiet.warn_no_real(SimpleNamespace(info={"acq": {"sim": 1.0, "real": 1.2}}))  # real is chosen anyway
        assert quiet.out.getvalue() == ""
        out2 = io.StringIO()
        learner.out = out2
        learner.header(True)
        learner.run()
    text = out2.getvalue()
    assert "r:s" in text
    for t in Study.load(tmp_path / "s.db").trials:
        r = source_ratio(t.info)
        assert r is not None and f" {r:5.2f}" in text
    # a large budget: only a note
    big = make_cfg(tmp_path, max_iter=500, max_real=3)
    study2, _ = open_study(big, tmp_path / "big.db", "mfes")
    assert sim_budget(study2) == 500
    note = Learner(big, study2, None, ScriptedBackend([]), io.StringIO())
    note.warn_no_real(SimpleNamespace(info={"acq": {"sim": 1.0, "real": 0.4}}))
    assert "note: r:s = 0.40 at the start" in note.out.getvalue() and "warning" not in note.out.getvalue()
