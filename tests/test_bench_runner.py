"""Benchmark runner and `mfgait bench`: budgets, shared initial design, regret traces, summary statistics."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mfgait.bench import BUILTIN
from mfgait.bench.runner import initial_design, run_benchmark, summarize, value_at_budget
from mfgait.bench.speed import time_ask
from mfgait.cli import main
from mfgait.study import Study


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    work = tmp_path_factory.mktemp("bench")
    return run_benchmark(BUILTIN["forrester"](), ["random"], [0, 1, 2], 30.0, work, init_real=2, init_sim=2,
                         progress=None, problem_name="forrester"), work


def test_budget_and_trace_consistency(result):
    res, work = result
    p = BUILTIN["forrester"]()
    assert len(res["runs"]) == 3
    for run in res["runs"]:
        trace = run["trace"]
        costs = [e["cost"] for e in trace]
        assert costs == sorted(costs) and costs[-1] >= 30.0 and costs[-1] < 30.0 + 3.0
        assert costs == pytest.approx(np.cumsum([p.costs[e["source"]] for e in trace]))
        assert trace[-1]["n_real"] == sum(e["source"] == "real" for e in trace)
        # random search: the recommendation is the best observed real point, so both regrets agree
        for e in trace:
            assert e["regret"] == pytest.approx(p(np.array(e["rec_x"]), "real") - p.optimum)
            assert e["regret"] == pytest.approx(e["best_observed_regret"])
            assert e["regret"] >= 0
        # the stored study has the same history
        s = Study.load(run["db"])
        assert [t.value for t in s.trials] == [e["y"] for e in trace]
        assert "max_cost" in s.stop_reason
        s.close()


def test_initial_design_is_shared_by_methods(tmp_path):
    p = BUILTIN["branin"]()
    a = initial_design(p, 3, 2, 0)
    b = initial_design(p, 3, 2, 2)
    assert [s for _, s in b] == ["real", "real", "sim", "sim"]
    np.testing.assert_array_equal(np.array([x for x, _ in a]), np.array([x for x, _ in b[:2]]))
    assert not np.array_equal(initial_design(p, 4, 2, 0)[0][0], a[0][0])
    res = run_benchmark(p, ["random"], [3], 12.0, tmp_path, progress=None)
    first = res["runs"][0]["trace"][:2]
    np.testing.assert_allclose([e["x"] for e in first], [x for x, _ in a])


def test_value_at_budget_and_summary_quartiles():
    trace = [{"cost": 3, "regret": 5.0, "n_real": 1}, {"cost": 6, "regret": 2.0, "n_real": 2},
             {"cost": 9, "regret": 1.0, "n_real": 3}]
    assert value_at_budget(trace, 2.9) is None
    assert value_at_budget(trace, 3) == 5.0
    assert value_at_budget(trace, 8.5) == 2.0
    assert value_at_budget(trace, 100) == 1.0
    runs = [{"method": "m", "trace": [{"cost": 1, "regret": r, "n_real": 1}]} for r in (4.0, 1.0, 3.0, 2.0, 10.0)]
    s = summarize(runs, ["m"], [1.0])["m"]["1"]
    assert s["n"] == 5 and s["median"] == 3.0
    assert (s["q25"], s["q75"]) == (2.0, 4.0)  # numpy's linear percentiles of 1, 2, 3, 4, 10


def test_cli_writes_json_and_prints_table(tmp_path, capsys):
    out = tmp_path / "r.json"
    code = main(["bench", "--problem", "gp-prior-1d", "--methods", "random", "--seeds", "2", "--budget", "15",
                 "--json", str(out), "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "random" in text and "cost 15" in text and "cost 3.75" in text
    data = json.loads(out.read_text())
    assert data["problem"] == "gp-prior-1d" and len(data["runs"]) == 2
    assert set(data["summary"]["random"]) == {"3.75", "7.5", "11.25", "15"}


def test_cli_user_problem_and_bad_input(tmp_path):
    env_path = str(tmp_path)
    (tmp_path / "myprob.py").write_text(
        "class P:\n    bounds = [(0.0, 1.0)]\n    costs = {'real': 2.0}\n    optimum = 0.0\n"
        "    def __call__(self, x, source):\n        return float((x[0] - 0.5) ** 2)\nPROBLEM = P()\n"
    )
    run = subprocess.run([sys.executable, "-m", "mfgait.cli", "bench", "--problem", "myprob:PROBLEM",
                          "--methods", "random", "--seeds", "1", "--budget", "10"],
                         capture_output=True, text=True, cwd=env_path)
    assert run.returncode == 0, run.stderr
    assert "random" in run.stdout
    bad = subprocess.run([sys.executable, "-m", "mfgait.cli", "bench", "--problem", "nonesuch"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown problem 'nonesuch'" in bad.stderr and "Traceback" not in bad.stderr
    bad = subprocess.run([sys.executable, "-m", "mfgait.cli", "bench", "--methods", "mfes,cmaes"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "cmaes" in bad.stderr


def test_speed_timer_runs_on_random_search():
    row = time_ask(2, 20, method="random", repeats=2)
    assert row["n"] == 20 and len(row["ask_seconds"]) == 2 and row["median_ask_seconds"] > 0


def test_speed_timer_with_fit_reports_the_fit_share():
    from mfgait.bench.speed import format_speed_fit, time_ask_fit

    row = time_ask_fit(2, 12, repeats=2, options={"n_representers": 10, "n_candidates": 64, "n_local": 1})
    assert row["model"] == "fit" and len(row["fit_seconds"]) == 2 and row["refit_every_proposal"]
    assert 0 < row["median_fit_share"] < 1 and row["warm_refit_seconds"] > 0
    assert 0 < row["median_hyperfit_seconds"] <= row["median_propose_seconds"]
    assert "hyperfit" in format_speed_fit([row])


def test_a_failing_method_run_is_recorded_and_left_out(tmp_path, monkeypatch):
    import mfgait.study.study as mod

    real_propose = mod.propose
    calls = {"n": 0}

    def flaky(method, *args):
        calls["n"] += 1
        if calls["n"] == 3:
            raise np.linalg.LinAlgError("Matrix is not positive definite")
        return real_propose(method, *args)

    monkeypatch.setattr(mod, "propose", flaky)
    res = run_benchmark(BUILTIN["forrester"](), ["random"], [0, 1], 15.0, tmp_path, progress=None)
    bad, good = res["runs"]
    assert "LinAlgError" in bad["error"] and len(bad["trace"]) == 4  # 2 initial + 2 proposals, then the failure
    assert good["error"] is None
    entry = res["summary"]["random"]["15"]
    assert entry["n"] == 1 and entry["failed_runs"] == 1
    assert entry["median"] == pytest.approx(good["trace"][-1]["regret"])


def test_speed_timer_with_falls_times_the_fall_model_too():
    import numpy as np

    from mfgait.bench.speed import _fall_outcome, format_speed_fit, time_ask_fit

    v, a = _fall_outcome(np.array([0.9, 0.1]), "real")
    assert v > 0 and a == {"fell": True}
    v, a = _fall_outcome(np.array([0.1, 0.1]), "sim")
    assert v > 0 and a == {"falls": 0, "n_runs": 3}
    row = time_ask_fit(2, 20, repeats=1, falls=True)
    assert row["falls"] is True and row["setup"] == "falls" and row["median_ask_seconds"] > 0
    assert "  2    20   falls" in format_speed_fit([row])


def test_speed_learn_setup_runs_what_learn_runs_by_default(tmp_path):
    """The "learn" row's options are those `mfgait learn` adds to a default config with falls as a
    constraint (the fall budget, its teaching rule, the fitted fall error latent), and its asks use them."""
    from mfgait.bench.speed import LEARN_OPTIONS, fitted_study, setup_options, time_ask_fit
    from mfgait.experiment.config.document import load_config
    from mfgait.experiment.config.safety import SafetyConfig
    from mfgait.experiment.study_setup import study_options

    cfg = load_config(Path(__file__).resolve().parents[1] / "examples" / "gait4d.toml", use_calibration=False)
    assert cfg.safety == SafetyConfig() and cfg.cost.falls == "constraint"  # the defaults, as a user gets them
    learn = study_options(cfg, "mfes")
    assert {k: learn[k] for k in LEARN_OPTIONS} == LEARN_OPTIONS
    assert setup_options("learn")["transform"] == learn["transform"] == "log"
    with pytest.raises(ValueError, match="unknown speed setup"):
        setup_options("fast")
    opts = setup_options("learn", {"n_representers": 10, "n_candidates": 64, "n_local": 1})
    st, tell = fitted_study(tmp_path / "s.db", 2, 20, "mfes", opts, falls=True)
    t = st.ask()
    assert "error_fit" in t.info["fall_model"] and "fall_budget" in t.info
    st.close()
    row = time_ask_fit(2, 20, repeats=1, setup="learn", options={"n_representers": 10, "n_candidates": 64})
    assert row["setup"] == "learn" and row["falls"] is True


def test_speed_bench_sizes_restrict_every_row(tmp_path):
    out = tmp_path / "speed.json"
    r = subprocess.run([sys.executable, "-m", "mfgait.cli", "bench", "--speed", "--sizes", "2:12", "--repeats", "1",
                        "--option", "n_candidates=64", "--option", "n_representers=10", "--quiet",
                        "--json", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert [(row["d"], row["n"]) for row in res["results"]] == [(2, 12)]
    assert [(row["d"], row["n"], row["setup"]) for row in res["fit"]] == [(2, 12, "plain"), (2, 12, "falls"),
                                                                          (2, 12, "learn")]
    bad = subprocess.run([sys.executable, "-m", "mfgait.cli", "bench", "--speed", "--sizes", "4x150"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "D:N pairs" in bad.stderr and "Traceback" not in bad.stderr
