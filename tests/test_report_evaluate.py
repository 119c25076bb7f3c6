"""mfgait evaluate: statistics against hand computations on fake logs, the CLI end to end with a fake
log runner (serial and parallel give the same numbers), and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from mfgait.cli import main
from mfgait.cost import log_integral
from mfgait.gait.trial_log import TrialLog
from mfgait.report.eval_report import summarize_traces
from mfgait.report.eval_run import EvalSetup, penalty_of, plan_jobs
from mfgait.report.evaluation import (
    EvalTrace,
    group_stats,
    improvement,
    mean_abs_deviation,
    smoothed_derivative,
    trace_from_log,
)


def fake_log(gains: dict, seed: int, protocol: dict, disturbance: dict | None) -> TrialLog:
    """A deterministic analytic 'trial': the sagittal deviation's amplitude grows with |FootAngleY.P - 0.3|."""
    rng = np.random.default_rng(seed)
    t_in, t_fw = protocol["walk_in_place"], protocol["walk_forward"]
    t = np.arange(1, int(round((t_in + t_fw) * 100)) + 1) / 100.0
    amp = 0.01 + 0.2 * abs(gains.get("FootAngleY.P", 0.0) - 0.3) + 0.05 * abs(gains.get("FootAngleY.D", 0.0))
    amp = amp * np.where(t < t_in, 0.3, 1.0)
    dev = amp * np.sin(2 * np.pi * 1.1 * t + rng.uniform(0, 1))
    contact = None
    if disturbance:
        contact = t_in + 2.0
        dev = dev + 0.1 * np.exp(-((t - contact) / 0.3) ** 2)
    exp_pitch = 0.02 * np.sin(2 * np.pi * 1.1 * t)
    e = np.zeros((len(t), 6))
    e[:, 0] = 0.5 * dev
    fell = amp.max() > 0.3
    if fell:  # the trial ends at the fall
        keep = t <= t_in + 1.0
        t, dev, exp_pitch, e = t[keep], dev[keep], exp_pitch[keep], e[keep]
    return TrialLog(t=t, fused_pitch=exp_pitch - dev, fused_roll=np.zeros(len(t)), exp_pitch=exp_pitch,
                    exp_roll=np.zeros(len(t)), e=e, forward_start=t_in, fell=fell,
                    fall_time=float(t[-1]) if fell else None,
                    meta={"obstacle_contact_time": contact} if contact else {})


def fake_runner(world: str, overrides: dict):
    return fake_log


RUNNER = "test_report_evaluate:fake_runner"


def _trace(group, dev, integral, penalty=1.0, t=None, fell=False):
    t = np.arange(len(dev), dtype=float) * 0.1 if t is None else t
    return EvalTrace(group, "standard", 0, t, np.asarray(dev, float), np.zeros(len(dev)), integral, penalty,
                     fell=fell)


def test_group_stats_by_hand():
    trs = [_trace("default", [0.0, 1.0], v, penalty=2.0) for v in (10.0, 12.0, 17.0)]
    trs[2].fell = True
    s = group_stats(trs)
    assert s.n == 3 and s.falls == 1
    assert s.mean_integral == pytest.approx(13.0)
    # sample std of 10, 12, 17: deviations -3, -1, 4 -> sqrt((9 + 1 + 16) / 2)
    assert s.std_integral == pytest.approx(np.sqrt(13.0))
    assert s.mean_cost == pytest.approx(15.0) and s.std_cost == pytest.approx(np.sqrt(13.0))
    assert s.mean_cost_standing == pytest.approx(13.0)  # (12 + 14) / 2
    assert improvement(16.28, 10.38) == pytest.approx(100 * 5.9 / 16.28)
    assert improvement(0.0, 1.0) is None


def test_mean_abs_deviation_and_integral_by_hand():
    t = np.arange(0, 11) * 0.1  # 0 .. 1 s
    a = _trace("default", np.ones(11), 0.0, t=t)
    b = _trace("default", -3 * np.ones(11), 0.0, t=t)
    grid, dbar, D = mean_abs_deviation([a, b])
    np.testing.assert_allclose(grid, t)
    np.testing.assert_allclose(dbar, 2.0)
    np.testing.assert_allclose(D, 2.0 * t, atol=1e-12)
    # a trial that ends (falls) at 0.5 s only counts while it lasts
    c = _trace("default", -3 * np.ones(6), 0.0, t=t[:6])
    _, dbar2, D2 = mean_abs_deviation([a, c])
    np.testing.assert_allclose(dbar2[:6], 2.0)
    np.testing.assert_allclose(dbar2[6:], 1.0)
    # trapezoids: 2 on [0, 0.5], the step from 2 to 1 on [0.5, 0.6], 1 on [0.6, 1]
    assert D2[-1] == pytest.approx(2.0 * 0.5 + 1.5 * 0.1 + 1.0 * 0.4)


def test_derivative_and_integral_formulas():
    t = np.linspace(0, 2, 2001)
    d = smoothed_derivative(t, np.sin(3 * t), window=1)
    np.testing.assert_allclose(d[1:-1], 3 * np.cos(3 * t[1:-1]), atol=1e-4)
    d15 = smoothed_derivative(t, np.sin(3 * t), window=15)
    np.testing.assert_allclose(d15[1:-1], 3 * np.cos(3 * t[1:-1]), atol=1e-4)  # one-sided at the ends
    # at 100 Hz the smoothing removes most of the derivative of white sensor noise and keeps the signal's
    t = np.arange(0, 4, 0.01)
    rng = np.random.default_rng(0)
    noisy = np.sin(3 * t) + 0.004 * rng.standard_normal(t.size)
    err_raw = np.std(smoothed_derivative(t, noisy, window=1)[5:-5] - 3 * np.cos(3 * t[5:-5]))
    err_s = np.std(smoothed_derivative(t, noisy, window=15)[5:-5] - 3 * np.cos(3 * t[5:-5]))
    assert err_s < 0.25 * err_raw


def test_trace_from_log_uses_expected_minus_measured_and_e_p():
    log = fake_log({"FootAngleY.P": 0.5}, 3, {"walk_in_place": 1.0, "walk_forward": 2.0}, None)
    tr = trace_from_log(log, group="optimized", test="standard", seed=3, plane="sagittal", penalty=0.25)
    np.testing.assert_allclose(tr.dev, log.exp_pitch - log.fused_pitch)
    # the cost without penalty is the learning cost's integral of |e_P| (one code path: mfgait.cost)
    assert tr.integral == pytest.approx(log_integral(log, "sagittal"), rel=1e-12)
    assert tr.integral > 0
    assert tr.cost == pytest.approx(tr.integral + 0.25)
    assert tr.forward_start == 1.0 and not tr.fell


def test_penalty_of_matches_5_6():
    p = {"s": 7.5, "gamma": 6.0, "lam": 0.75, "theta_max": [4.0, 3.0]}
    theta = np.array([1.0, 2.0])
    expect = 7.5 / (1 + np.exp(-6.0 * (np.sqrt(5.0) - 0.75 * 5.0)))
    assert penalty_of(theta, p) == pytest.approx(expect)


def test_plan_pairs_seeds_between_gain_sets():
    s = EvalSetup(["FootAngleY.P"], {"FootAngleY.P": 0.3}, {"FootAngleY.P": 0.6}, {}, trials=4, traces=2,
                  obstacle_trials=1)
    jobs = plan_jobs(s)
    assert len(jobs) == 2 * (4 + 2 + 1)
    for test in ("standard", "long", "obstacle"):
        opt = sorted(j.seed for j in jobs if j.test == test and j.group == "optimized")
        dfl = sorted(j.seed for j in jobs if j.test == test and j.group == "default")
        assert opt == dfl and len(set(opt)) == len(opt)
    assert len({j.seed for j in jobs}) == 7  # the three tests use different seeds


def _run_cli(tmp_path, workers: int, trials: int = 4, traces: int = 3, obstacle: int = 1):
    out = tmp_path / f"ev{workers}"
    argv = ["evaluate", "--params", "FootAngleY.P=0.32", "FootAngleY.D=0.1", "--default", "FootAngleY.P=0.8",
            "FootAngleY.D=0.4", "--trials", str(trials), "--traces", str(traces), "--obstacle-trials", str(obstacle),
            "--long-duration", "6", "--workers", str(workers), "--runner", RUNNER, "--out", str(out)]
    assert main(argv) == 0
    return out, json.loads((out / "evaluation.json").read_text())


def test_evaluate_cli_with_fake_runner(tmp_path, capsys):
    out, res = _run_cli(tmp_path, 1)
    text = capsys.readouterr()
    assert "improvement of optimized over default" in text.out
    assert "[16/16]" in text.err  # progress on stderr: 2 x (4 standard + 3 long + 1 obstacle)
    for name in res["figures"].values():
        path = out / name
        assert path.stat().st_size > 1000
        with Image.open(path) as im:
            im.verify()
    assert set(res["figures"]) == {"costs", "deviations", "phase", "mean_abs", "long", "obstacle"}
    page = (out / "index.html").read_text()
    assert all(name in page for name in res["figures"].values())
    # the statistics equal a hand computation from the per-trial records in the same JSON
    for g in ("optimized", "default"):
        trials = [t for t in res["trials"] if t["group"] == g and t["test"] == "standard"]
        ints = np.array([t["integral"] for t in trials])
        st = res["standard"][g]
        assert st["n"] == 4
        assert st["mean_integral"] == pytest.approx(ints.mean())
        assert st["std_integral"] == pytest.approx(ints.std(ddof=1))
        assert st["mean_cost"] == pytest.approx(np.mean([t["integral"] + t["penalty"] for t in trials]))
    d, o = res["standard"]["default"]["mean_cost"], res["standard"]["optimized"]["mean_cost"]
    assert res["improvement_percent"]["with_penalty"] == pytest.approx(100 * (d - o) / d)
    assert o < d  # the fake landscape's optimum is near FootAngleY.P = 0.3
    # the obstacle trial carries the contact time from its log
    assert res["obstacle"]["optimized"]["trials"][0]["contact_time"] == pytest.approx(5.0)
    assert len(res["long"]["default"]["trials"]) == 3


def test_evaluate_parallel_equals_serial(tmp_path, capsys):
    _, serial = _run_cli(tmp_path, 1, trials=3, traces=1, obstacle=0)
    _, parallel = _run_cli(tmp_path, 2, trials=3, traces=1, obstacle=0)
    assert parallel["standard"] == serial["standard"]
    assert [t["integral"] for t in parallel["trials"]] == [t["integral"] for t in serial["trials"]]


def test_summary_counts_falls():
    s = EvalSetup(["FootAngleY.P"], {"FootAngleY.P": 0.3}, {"FootAngleY.P": 2.0}, {}, trials=2, traces=1,
                  obstacle_trials=0, walk_in_place=1.0, walk_forward=2.0, long_duration=3.0)
    traces = []
    for j in plan_jobs(s):
        log = fake_log(s.gains(j.group), j.seed, s.protocol(j.test), None)
        traces.append(trace_from_log(log, group=j.group, test=j.test, seed=j.seed, plane="sagittal", penalty=0.0))
    res = summarize_traces(s, traces)
    assert res["standard"]["default"]["falls"] == 2 and res["standard"]["optimized"]["falls"] == 0
    assert res["long"]["default"]["falls"] == 1


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["evaluate"], "give a STUDY"),
        (["evaluate", "--params", "FootAngleY.P"], "expected NAME=VALUE"),
        (["evaluate", "--params", "FootAngleQ.P=1"], "unknown gain name"),
        (["evaluate", "--params", "FootAngleY.P=abc"], "not a number"),
        (["evaluate", "--params", "FootAngleY.P=nan"], "finite"),
        (["evaluate", "--params", "FootAngleY.P=0.3", "--trials", "0"], "--trials must be >= 1"),
        (["evaluate", "--params", "FootAngleY.P=0.3", "--runner", "nosuchmod:f", "--default", "FootAngleY.P=1"],
         "cannot import"),
        (["evaluate", "/nonexistent/study.db"], "does not exist"),
    ],
)
def test_evaluate_bad_input_exit_2(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_mujoco_runner_detects_obstacle_contact():
    from mfgait.report.eval_run import OBSTACLES, mujoco_log_runner
    from mfgait.sim import DEFAULT_GAINS

    fn = mujoco_log_runner("sim", {})
    log = fn(DEFAULT_GAINS, 3, {"walk_in_place": 0.5, "walk_forward": 4.0}, {"obstacles": True})
    contact = log.meta["obstacle_contact_time"]
    assert contact is not None and 0.5 < contact < 4.5  # after the forward start, within the trial
    # the trunk has not passed the strip much before the feet touch it
    k = int(np.searchsorted(log.t, contact))
    assert log.trunk_pos[k, 0] < OBSTACLES[0]["x"] + 0.05
    plain = fn(DEFAULT_GAINS, 3, {"walk_in_place": 0.5, "walk_forward": 1.0}, None)
    assert plain.meta.get("obstacle_contact_time") is None


@pytest.mark.slow
def test_evaluate_cli_mujoco_end_to_end(tmp_path, capsys):
    out = tmp_path / "ev"
    argv = ["evaluate", "--params", "FootAngleY.P=0.5", "FootAngleY.D=0.2", "--trials", "2", "--traces", "1",
            "--long-duration", "8", "--workers", "2", "--out", str(out), "--world", "sim"]
    assert main(argv) == 0
    res = json.loads((out / "evaluation.json").read_text())
    assert res["standard"]["default"]["n"] == 2
    from mfgait.sim import DEFAULT_GAINS

    assert res["setup"]["default"] == {n: DEFAULT_GAINS[n] for n in ("FootAngleY.P", "FootAngleY.D")}
    assert len(res["figures"]) == 6
    assert all(t["integral"] > 0 for t in res["trials"])


def _foot2d_config():
    from pathlib import Path

    return Path(__file__).resolve().parents[1] / "examples" / "foot2d.toml"


def test_evaluate_study_recommendation_with_its_config(tmp_path, capsys):
    from mfgait.experiment.config import load_config
    from mfgait.experiment.learn import study_options
    from mfgait.study import Study

    cfg = load_config(_foot2d_config(), use_calibration=False)
    path = tmp_path / "foot.db"
    st = Study.create(path, {p.name: (p.low, p.high) for p in cfg.parameters}, {"real": 10.0}, method="random",
                      options=study_options(cfg, "random"))
    for p, d, c in ((0.2, 0.3, 30.0), (0.45, 0.15, 21.0), (0.9, 0.9, 40.0)):
        st.add_trial({"FootAngleY.P": p, "FootAngleY.D": d}, "real", c)
    st.close()
    out = tmp_path / "ev"
    argv = ["evaluate", str(path), "--trials", "2", "--traces", "1", "--obstacle-trials", "0", "--long-duration",
            "5", "--runner", RUNNER, "--out", str(out)]
    assert main(argv) == 0
    setup = json.loads((out / "evaluation.json").read_text())["setup"]
    assert setup["optimized"] == {"FootAngleY.P": 0.45, "FootAngleY.D": 0.15}  # Random Search: its best real point
    assert setup["default"] == {p.name: p.default for p in cfg.parameters}  # the config's parameter defaults
    assert setup["penalty"] == {"s": cfg.cost.s, "gamma": cfg.cost.gamma, "lam": cfg.cost.lam,
                                "theta_max": cfg.theta_max}
    assert setup["plane"] == "sagittal" and setup["walk_forward"] == cfg.cost.walk_forward
    res = json.loads((out / "evaluation.json").read_text())
    nu = penalty_of(np.array([0.45, 0.15]), setup["penalty"])
    assert res["standard"]["optimized"]["penalty"] == pytest.approx(nu)


def test_evaluate_params_with_config_file(tmp_path, capsys):
    out = tmp_path / "ev"
    argv = ["evaluate", "--config", str(_foot2d_config()), "--params", "FootAngleY.P=0.5", "FootAngleY.D=0.2",
            "--trials", "1", "--traces", "0", "--obstacle-trials", "0", "--runner", RUNNER, "--out", str(out)]
    assert main(argv) == 0
    from mfgait.experiment.config import load_config

    cfg = load_config(_foot2d_config(), use_calibration=False)
    res = json.loads((out / "evaluation.json").read_text())
    assert res["setup"]["default"] == {p.name: p.default for p in cfg.parameters}
    assert res["setup"]["penalty"]["theta_max"] == cfg.theta_max
    assert res["setup"]["penalty"]["s"] == cfg.cost.s
    assert set(res["figures"]) == {"costs"}  # --traces 0: no time plots
