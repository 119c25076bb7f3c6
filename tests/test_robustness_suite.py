"""The robustness suite of ``mfgait evaluate``: disturbance draws (seeded, paired), the recovery time and the
deviation integral against explicit formulas on synthetic traces, and the MuJoCo robot: a gain set known to
fall under a 15 N push and on a 5 mm strip falls, the default gains cross the strip (same seeds)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import quad

from mfgait.cli import main
from mfgait.errors import ConfigError
from mfgait.report.eval_report import run_evaluation
from mfgait.report.eval_run import EvalSetup, plan_jobs
from mfgait.report.robustness import class_stats, deviation_integral, recovery_time, undisturbed_band
from mfgait.sim.disturbance_classes import (
    PUSH_DIRECTIONS,
    STRIP_X,
    SUITE_CLASSES,
    Disturbance,
    check_class,
    draw_disturbance,
)

DT = 0.01


def test_draws_are_seeded_and_separate():
    for name in SUITE_CLASSES:
        assert draw_disturbance(name, 7) == draw_disturbance(name, 7)
        d = draw_disturbance(name, 7)
        assert Disturbance.from_dict(json.loads(json.dumps(d.to_dict()))) == d
    xs = [draw_disturbance("strip_5mm", s).world["obstacles"][0]["x"] for s in range(40)]
    assert len(set(xs)) == 40 and all(STRIP_X[0] < x < STRIP_X[1] + 0.02 for x in xs)
    # the same seed gives different strip positions to different classes (own stream per class)
    assert draw_disturbance("strip_3mm", 7).world["obstacles"][0]["x"] != xs[7]
    pushes = [draw_disturbance("push_10N", s).world["push"] for s in range(40)]
    assert {p["direction_deg"] for p in pushes} == set(PUSH_DIRECTIONS)
    assert all(5.0 <= p["time"] <= 10.0 and p["force"] == 10.0 for p in pushes)
    assert draw_disturbance("strip_8mm", 1).world["obstacles"][0]["height"] == pytest.approx(0.008)
    assert draw_disturbance("slope_3deg", 1).world == {"slope_deg": 3.0, "slope_direction_deg": 0.0}
    assert draw_disturbance("long_25s", 1).walk_forward == 22.0
    with pytest.raises(ConfigError, match="unknown disturbance class 'strip_4mm'"):
        check_class("strip_4mm", "--suite")


def test_recovery_time_against_the_formula():
    """Before the onset |d| <= b (band b); from the onset d = (b + A) exp(-(t - t0)/tau), which is back inside
    the band at t0 + tau ln((b + A) / b): the recovery time, to the sample grid."""
    b, A, tau, t0 = 0.02, 0.1, 0.4, 6.0
    t = np.arange(0, 1500) * DT
    dev = np.where(t < t0, b * np.sin(2 * np.pi * 1.7 * t), (b + A) * np.exp(-(t - t0) / tau))
    assert undisturbed_band(t, dev, t0) == pytest.approx(b, rel=1e-3)
    expected = tau * math.log((b + A) / b)
    got = recovery_time(t, dev, t0, band=b)
    assert expected <= got <= expected + DT + 1e-9
    # the band from the trace itself (max |d| over the 2 s before the onset) gives the same to the grid
    b2 = undisturbed_band(t, dev, t0)
    assert abs(recovery_time(t, dev, t0) - tau * math.log((b + A) / b2)) <= DT + 1e-9
    # a second excursion 0.5 s after the first return (within the 1 s hold) moves the recovery past it
    t2 = t0 + expected + 0.5
    dev2 = dev + np.where(np.abs(t - t2) < 0.05, 0.05, 0.0)
    got2 = recovery_time(t, dev2, t0, band=b)
    assert t2 + 0.05 - t0 - DT <= got2 <= t2 + 0.05 - t0 + DT
    # never back inside within the trial (the hold does not fit): None
    assert recovery_time(t[t < t0 + expected + 0.5], dev[t < t0 + expected + 0.5], t0, band=b) is None
    # inside the band right away: 0
    assert recovery_time(t, np.where(t < t0, b, 0.5 * b), t0, band=b) == 0.0


def test_deviation_integral_against_quadrature():
    t = np.arange(0, 1500) * DT
    dev = 0.1 * np.sin(3.0 * t) + 0.02
    want, _ = quad(lambda s: abs(0.1 * math.sin(3.0 * s) + 0.02), 6.0, 9.0, limit=200)
    assert deviation_integral(t, dev, 6.0, 3.0) == pytest.approx(want, rel=2e-4)
    assert deviation_integral(t, dev, 13.0, 3.0) is None  # the trial ends before onset + window
    want_end, _ = quad(lambda s: abs(0.1 * math.sin(3.0 * s) + 0.02), 3.0, t[-1], limit=400)
    assert deviation_integral(t, dev, 3.0, None) == pytest.approx(want_end, rel=2e-4)


def test_class_stats_counts():
    ms = [{"fell": True, "onset": 6.0, "recovery_time": None, "deviation_integral": None},
          {"fell": False, "onset": 6.0, "recovery_time": 1.0, "deviation_integral": 0.2},
          {"fell": False, "onset": 6.0, "recovery_time": 3.0, "deviation_integral": 0.4},
          {"fell": False, "onset": None, "recovery_time": None, "deviation_integral": None}]
    s = class_stats(ms)
    assert (s.n, s.falls, s.reached, s.recovered) == (4, 1, 3, 2)
    assert s.mean_recovery_time == 2.0 and s.mean_deviation_integral == pytest.approx(0.3)
    assert s.std_deviation_integral == pytest.approx(np.std([0.2, 0.4], ddof=1))
    assert class_stats(ms, recovery=False).recovered is None


def test_suite_jobs_are_paired():
    setup = EvalSetup(["FootAngleY.P"], {"FootAngleY.P": 1.0}, {"FootAngleY.P": 0.5}, {}, trials=1, traces=0,
                      obstacle_trials=0, suite=["strip_5mm", "push_15N"], suite_trials=3)
    jobs = [j for j in plan_jobs(setup) if j.test.startswith("suite:")]
    assert len(jobs) == 2 * 3 * 2
    for test in ("suite:strip_5mm", "suite:push_15N"):
        seeds = {g: [j.seed for j in jobs if j.test == test and j.group == g] for g in ("optimized", "default")}
        assert seeds["optimized"] == seeds["default"] == [31000, 31001, 31002]
    # no suite: the plan is the one it always was
    assert all(not j.test.startswith("suite:") for j in plan_jobs(EvalSetup(["FootAngleY.P"], {"FootAngleY.P": 1.0},
                                                                            {"FootAngleY.P": 0.5}, {})))


def test_mujoco_suite_fragile_gains_fall_and_the_default_crosses_the_strip(tmp_path):
    """(1.5, 0.7) fell 10 of 10 on the strip and under pushes in the proxy scan (docs/RESULTS.md (H)); on the
    suite's first three seeds it falls under the 15 N push and on the 5 mm strip, where the default gains
    (0.5, 1.0) walk on."""
    fixed = {"ArmAngleY.P": 1.0, "ArmAngleY.D": 0.5}
    setup = EvalSetup(["FootAngleY.P", "FootAngleY.D"], {"FootAngleY.P": 1.5, "FootAngleY.D": 0.7},
                      {"FootAngleY.P": 0.5, "FootAngleY.D": 1.0}, fixed, world="proxy",
                      penalty={"s": 7.5, "gamma": 6.0, "lam": 0.75, "theta_max": [4.0, 4.0]},
                      trials=1, traces=0, obstacle_trials=0, suite=["push_15N", "strip_5mm"], suite_trials=3)
    res = run_evaluation(setup, tmp_path, progress=lambda m: None)
    suite = res["suite"]["classes"]
    assert suite["push_15N"]["optimized"]["falls"] == 3
    assert suite["strip_5mm"]["optimized"]["falls"] == 3
    assert suite["strip_5mm"]["default"]["falls"] == 0
    d = suite["strip_5mm"]["default"]
    assert d["reached"] == 3 and d["recovered"] == 3 and d["mean_recovery_time"] > 0
    assert d["mean_deviation_integral"] > 0
    page = (tmp_path / "index.html").read_text()
    assert "Robustness suite" in page and "strip_5mm" in page
    stored = json.loads((tmp_path / "evaluation.json").read_text())
    strip = [tr for tr in stored["trials"] if tr["test"] == "suite:strip_5mm"]
    assert {tr["extra"]["disturbance"]["seed"] for tr in strip} == {31000, 31001, 31002}
    # deterministic: the same setup gives the same numbers
    again = run_evaluation(setup, tmp_path / "again", progress=lambda m: None)
    assert again["suite"] == res["suite"]


def test_cli_suite_errors(capsys):
    assert main(["evaluate", "--params", "FootAngleY.P=0.6", "--suite", "strip_4mm"]) == 2
    assert "unknown disturbance class 'strip_4mm'" in capsys.readouterr().err
    assert main(["evaluate", "--params", "FootAngleY.P=0.6", "--suite", "strip_5mm", "strip_5mm"]) == 2
    assert "given twice" in capsys.readouterr().err
    assert main(["evaluate", "--params", "FootAngleY.P=0.6", "--suite", "--suite-trials", "0"]) == 2
    assert "--suite-trials must be >= 1" in capsys.readouterr().err


def test_real_suite_tells_the_backend_the_disturbance(tmp_path):
    """On the real robot every suite trial's request carries its draw (the operator's instruction), the same
    draw for both gain sets; a told cost enters the falls without recovery numbers."""
    from mfgait.report.eval_real import run_real_evaluation
    from mfgait.robot.base import RealResult

    class Backend:
        name = "fake"

        def __init__(self):
            self.requests = []

        def run(self, request):
            self.requests.append(request)
            fell = request.disturbance is not None and request.params["FootAngleY.P"] > 1.0
            return RealResult(kind="fall") if fell else RealResult(kind="cost", cost=0.05)

        def close(self):
            pass

    setup = EvalSetup(["FootAngleY.P"], {"FootAngleY.P": 1.5}, {"FootAngleY.P": 0.5}, {}, world="real",
                      penalty={"s": 7.5, "gamma": 6.0, "lam": 0.75, "theta_max": [4.0]},
                      trials=1, traces=0, obstacle_trials=0, suite=["push_10N"], suite_trials=2)
    be = Backend()
    res = run_real_evaluation(setup, tmp_path, be, say=lambda m: None)
    suite_reqs = [r for r in be.requests if r.disturbance is not None]
    assert len(suite_reqs) == 4 and all(r.disturbance["name"] == "push_10N" for r in suite_reqs)
    assert all("push the trunk 10 N" in r.title for r in suite_reqs)
    by_seed: dict[int, list] = {}
    for r in suite_reqs:
        by_seed.setdefault(r.seed, []).append(r.disturbance)
    assert all(len(v) == 2 and v[0] == v[1] == draw_disturbance("push_10N", s).to_dict() for s, v in by_seed.items())
    s = res["suite"]["classes"]["push_10N"]
    assert s["optimized"]["falls"] == 2 and s["default"]["falls"] == 0 and s["default"]["recovered"] == 0
