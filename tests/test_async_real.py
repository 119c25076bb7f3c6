"""Simulations during a real trial: the kriging believer, sim-only proposals with the pending real point
fantasized, the asynchronous loop (real trial in a worker thread), and a SIGKILL while a real trial is out."""

from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import replace
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pytest

from mfgait.bo import ModelSpec, propose
from mfgait.bo.fantasy import kriging_believer
from mfgait.errors import ConfigError
from mfgait.experiment.config import parse_config
from mfgait.experiment.learn import learn
from mfgait.study import Study, StudyInputError

BOUNDS = np.array([[0.0, 1.0], [0.0, 1.0]])
SPEC = ModelSpec(lengthscales=[0.25, 0.25], std_sim=3.0, std_err=1.0, mean_sim=10.0, noise_sim=0.1, noise_real=0.3)


def toy_history(n=12, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.uniform(0, 1, (n, 2))
    delta = (np.arange(n) % 3 == 0).astype(int)
    y = 10 + 8 * np.sum((X - 0.4) ** 2, axis=1) + delta * (1 + X[:, 0]) + 0.1 * rng.standard_normal(n)
    return X, delta, y


def test_kriging_believer_keeps_the_mean_and_shrinks_the_variance():
    """Ginsbourger et al. 2010: conditioning on y = m(x_p) leaves the posterior mean unchanged everywhere, and
    the variance at x_p drops by the rank-one update v - v^2 / (v + s_n^2)."""
    X, d, y = toy_history()
    xp = np.array([[0.7, 0.2]])
    X2, d2, y2, believed = kriging_believer(SPEC, BOUNDS, X, d, y, xp, np.array([1]))
    gp = SPEC.build_gp(BOUNDS).fit(X, d, y)
    gp2 = SPEC.build_gp(BOUNDS).fit(X2, d2, y2)
    m, v = gp.predict(xp, np.array([1]))
    assert believed[0] == pytest.approx(m[0], abs=1e-12) and X2.shape == (13, 2) and d2[-1] == 1
    grid = np.random.default_rng(1).uniform(0, 1, (200, 2))
    for src in (0, 1):
        np.testing.assert_allclose(gp2.predict_mean(grid, np.full(200, src)), gp.predict_mean(grid, np.full(200, src)),
                                   atol=1e-9)
    _, vn = gp.predict(xp, np.array([1]), include_noise=True)
    noise = vn[0] - v[0]
    _, v2 = gp2.predict(xp, np.array([1]))
    assert v2[0] == pytest.approx(v[0] - v[0] ** 2 / (v[0] + noise), rel=1e-6)
    # two pending points: the second is believed given the first fantasy (sequential believer)
    xq = np.array([[0.7, 0.2], [0.72, 0.21]])
    *_, b2 = kriging_believer(SPEC, BOUNDS, X, d, y, xq, np.array([1, 0]))
    m2, _ = gp2.predict(xq[1:], np.array([0]))
    assert b2[1] == pytest.approx(m2[0], abs=1e-9)


def test_propose_sources_option_restricts_mfes():
    X, d, y = toy_history()
    costs = {"sim": 1.0, "real": 1e-3}  # real is nearly free: unrestricted MF-ES picks it
    rng = np.random.default_rng
    assert propose("mfes", BOUNDS, costs, SPEC, X, d, y, rng(0), {"n_candidates": 64}).source == "real"
    p = propose("mfes", BOUNDS, costs, SPEC, X, d, y, rng(0), {"n_candidates": 64, "sources": ["sim"]})
    assert p.source == "sim" and p.info["acq"]["real"] is None and p.info["dH_selected"] == p.info["dH"]["sim"]
    with pytest.raises(ConfigError, match=r"option sources must be a list of sources from \['sim', 'real'\]"):
        propose("mfes", BOUNDS, costs, SPEC, X, d, y, np.random.default_rng(0), {"sources": ["robot"]})
    with pytest.raises(ConfigError, match="none of them"):
        propose("mfes", BOUNDS, costs, SPEC, X, d, y, np.random.default_rng(0), {"sources": []})


def test_propose_pending_is_the_believer_in_the_fitted_log_gp():
    """The fantasy lives in the proposal's own cost GP: GP units (log J under the log transform), the
    hyperparameters fitted on the complete data (the stored fitted_spec), the fall data unchanged."""
    from mfgait.bo import FallData, cost_transform

    X, d, y = toy_history()
    fit = replace(SPEC, fit=True)
    opts = {"n_candidates": 64, "transform": "log", "sources": ["sim"]}
    falls = FallData(X=np.vstack([X, [[0.9, 0.9]]]), delta=np.append(d, 1), k=np.append(np.zeros(len(d)), 1.0),
                     n=np.ones(len(d) + 1))
    xp = np.array([[0.7, 0.2]])
    p = propose("mfes", BOUNDS, {"sim": 1.0, "real": 3.0}, fit, X, d, y, np.random.default_rng(5), opts,
                falls=falls, pending=(xp, np.array([1])))
    used = ModelSpec.from_dict(p.info["fitted_spec"])
    z = cost_transform.forward("log", y)
    gp = used.build_gp(BOUNDS).fit(X, d, z)
    m, _ = gp.predict(xp, np.array([1]))
    (f,) = p.info["fantasized"]
    assert f["source"] == "real" and f["value_gp"] == pytest.approx(m[0], abs=1e-9)
    assert f["value"] == pytest.approx(np.exp(m[0]), rel=1e-9)  # the predicted median cost
    # the fit and the fall model are those of the complete data: the same as without the pending point
    plain = propose("mfes", BOUNDS, {"sim": 1.0, "real": 3.0}, fit, X, d, y, np.random.default_rng(5), opts,
                    falls=falls)
    assert plain.info["fitted_spec"] == p.info["fitted_spec"] and "fantasized" not in plain.info
    assert plain.info["fall_model"] == p.info["fall_model"]


def test_study_ask_fantasizes_the_pending_real_trial(tmp_path):
    X, d, y = toy_history()
    # main's defaults: a MAP-fitted model (ModelSpec fit=True) and falls as a constraint; the reference below
    # is built from the study's own model data and warm start, so both are exercised
    st = Study.create(tmp_path / "s.db", {"a": (0, 1), "b": (0, 1)}, {"sim": 1.0, "real": 3.0},
                      model=replace(SPEC, fit=True), seed=4,
                      options={"n_candidates": 64, "falls": "constraint", "transform": "log"})
    for x, dd, v in zip(X, d, y, strict=True):
        st.add_trial({"a": x[0], "b": x[1]}, "real" if dd else "sim", float(v))
    out = st.ask({"a": 0.7, "b": 0.2}, "real")
    assert st.ask().number == out.number  # the sequential rule: the pending trial again
    Xs, ds, ys, falls = st.model_data()
    spec = st.model_for_fit()
    t = st.ask(new=True, fantasize_pending=True, only_sources=("sim",))
    assert t.source == "sim" and t.state == "running"
    ref = propose("mfes", st.bounds, st.sources, spec, Xs, ds, ys, np.random.default_rng([4, t.number]),
                  {"n_candidates": 64, "transform": "log", "sources": ["sim"]},
                  falls=falls, pending=(np.array([[0.7, 0.2]]), np.array([1])))
    np.testing.assert_allclose(t.x, ref.x)  # exactly the believer in the study's model, same random stream
    (f,) = ref.info["fantasized"]
    assert t.info["fantasized"] == [{"number": out.number, **f}]
    assert t.info["n_history"] == len(y)  # the recommendation and the stored history: real data only
    with pytest.raises(StudyInputError, match="only_sources"):
        st.ask(new=True, only_sources=("robot",))
    st.close()


TOY = "mfgait.experiment.toy:toy_runner"
CONFIG = f"""
[experiment]
name = "asyncy"
seed = 3

[parameters]
"FootAngleY.P" = [0.0, 4.0]
"FootAngleY.D" = [0.0, 4.0]

[sim]
trials = 2
workers = 1
runner = "{TOY}"

[real]
backend = "proxy"
world = {{ delay = REAL_DELAY }}
async = true

[sources]
sim = 1.0
real = 1.5

[model]
mu_sim = 30.0
mu_eps = -10.0
s_tot = 10.0
kappa = 0.6

[stop]
eps_kld = "none"
max_iter = MAX_ITER
max_real = 3
"""


def config_text(delay: float, max_iter: int) -> str:
    return CONFIG.replace("REAL_DELAY", str(delay)).replace("MAX_ITER", str(max_iter))


def test_async_loop_runs_simulations_while_the_real_trial_is_out(tmp_path):
    cfg = parse_config(tomllib.loads(config_text(2.0, 30)), tmp_path / "a.toml")
    assert cfg.real.asynchronous
    out = io.StringIO()
    sm = learn(cfg, tmp_path / "a.db", out=out)
    text = out.getvalue()
    assert "asynchronous: simulations go on" in text and "out to the proxy backend" in text
    assert sm.n_real >= 1 and sm.stop_reason and sm.extra["sims_during_real"] > 0
    with Study.load(tmp_path / "a.db") as st:
        trials = st.trials
    assert all(t.state == "complete" for t in trials)
    reals = [t for t in trials if t.source == "real"]
    during = [t for t in trials if t.info.get("fantasized")]
    assert during and all(t.source == "sim" and t.info["only_sources"] == ["sim"] for t in during)
    for t in during:  # asked while a real trial was out, and that trial was told later
        (f,) = t.info["fantasized"]
        r = next(r for r in reals if r.number == f["number"])
        asked = datetime.fromisoformat(t.datetime_start) - timedelta(
            seconds=t.info["seconds_propose"] + t.info["seconds_recommend"] + 0.5)  # the row is written after the ask
        assert r.number < t.number and r.datetime_start < t.datetime_start
        assert asked < datetime.fromisoformat(r.datetime_complete)
        assert r.user_attrs["backend"] == "proxy" and r.user_attrs["seconds"] >= 2.0
    # the real result is merged: a later proposal without a fantasy of it had it (complete) in its history
    r0 = reals[0]
    later = [t for t in trials if t.number > r0.number and t.origin == "proposed"]
    merged = [t for t in later if all(f["number"] != r0.number for f in t.info.get("fantasized", []))]
    assert merged and all(t.info["n_history"] > r0.number for t in merged)


def test_async_flag_is_validated_and_sequential_is_the_default(tmp_path):
    data = tomllib.loads(config_text(0.0, 5))
    data["real"]["async"] = "yes"
    with pytest.raises(ConfigError, match=r"\[real\] async.*expected true or false"):
        parse_config(data, tmp_path / "x.toml")
    del data["real"]["async"]
    assert parse_config(data, tmp_path / "x.toml").real.asynchronous is False


def wait_for(cond, timeout: float, what: str) -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def snapshot(db: Path) -> list:
    with Study.load(db) as s:
        return s.trials


@pytest.mark.slow
def test_sigkill_while_a_real_trial_is_out_loses_nothing(tmp_path):
    """Kill -9 `mfgait learn` while the (6 s) real trial is out and simulations run around it: every told
    simulation stays, the real trial stays pending and is run again first on resume, which finishes."""
    cfg = tmp_path / "k.toml"
    cfg.write_text(config_text(6.0, 14))
    db = tmp_path / "k.db"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [sys.executable, "-m", "mfgait.cli", "learn", str(cfg), "--study", str(db)]
    with open(tmp_path / "run1.txt", "w") as fh:
        p = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env)
        try:
            def sims_around_real() -> bool:
                if not db.exists():
                    return False
                ts = snapshot(db)
                out = [t for t in ts if t.source == "real" and t.state == "running"]
                return bool(out) and sum(t.state == "complete" and t.number > out[0].number for t in ts) >= 2
            wait_for(sims_around_real, 120, "two simulations told while a real trial is out")
            p.kill()
            p.wait(30)
        finally:
            if p.poll() is None:
                p.kill()
    before = snapshot(db)
    real_out = [t for t in before if t.source == "real" and t.state == "running"]
    assert len(real_out) == 1
    told = {t.number: t.value for t in before if t.state == "complete"}
    run2 = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert run2.returncode == 0, run2.stdout + run2.stderr
    assert f"#{real_out[0].number} (real)" in run2.stdout  # resuming: the pending real trial first
    after = snapshot(db)
    assert all(t.state == "complete" for t in after)
    assert {n: t.value for t in after for n in [t.number] if n in told} == told  # nothing told was lost
    again = next(t for t in after if t.number == real_out[0].number)
    assert again.user_attrs["rerun"] is True and again.params == real_out[0].params
    assert len(after) >= 14


ROBOT = """
import os, signal, sys, time
if STUBBORN:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
open(os.path.join(os.path.dirname(os.path.abspath(sys.argv[0])), "robot.pid"), "w").write(str(os.getpid()))
time.sleep(120)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


@pytest.mark.slow
@pytest.mark.parametrize("stubborn", [False, True])
def test_ctrl_c_while_a_real_trial_is_out_exits_within_5_s_and_stops_the_command(tmp_path, stubborn):
    """A Ctrl-C of `mfgait learn` (async) while the command backend's robot walks and simulations run around
    it: exit 130 within 5 s, every told trial kept, the real trial pending, the robot command's process gone
    (it stops on SIGINT; a stubborn one ignoring SIGINT/SIGTERM is killed)."""
    robot_py = tmp_path / "robot.py"
    robot_py.write_text(ROBOT.replace("STUBBORN", str(stubborn)))
    text = config_text(0.0, 40).replace('backend = "proxy"\nworld = { delay = 0.0 }',
                                        f'backend = "command"\ncommand = ["{sys.executable}", "{robot_py}"]')
    assert 'backend = "command"' in text
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    db = tmp_path / "c.db"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with open(tmp_path / "out.txt", "w") as fh:
        p = subprocess.Popen([sys.executable, "-m", "mfgait.cli", "learn", str(cfg), "--study", str(db)],
                             stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=tmp_path, start_new_session=True)
    try:
        def sims_around_real() -> bool:
            assert p.poll() is None, (tmp_path / "out.txt").read_text()
            if not db.exists() or not (tmp_path / "robot.pid").exists():
                return False
            ts = snapshot(db)
            out = [t for t in ts if t.source == "real" and t.state == "running"]
            return bool(out) and sum(t.state == "complete" and t.number > out[0].number for t in ts) >= 2
        wait_for(sims_around_real, 180, "two simulations told while the real trial is out")
        before = snapshot(db)
        robot = int((tmp_path / "robot.pid").read_text())
        os.killpg(p.pid, signal.SIGINT)  # a terminal's Ctrl-C (the command has its own session: not reached)
        t0 = time.monotonic()
        p.wait(10)
        elapsed = time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    output = (tmp_path / "out.txt").read_text()
    assert p.returncode in (130, -signal.SIGINT), output
    assert elapsed <= 5.0, output
    wait_for(lambda: not _alive(robot), 3, "the robot command to be gone")
    after = {t.number: t for t in snapshot(db)}
    real_out = [t for t in before if t.source == "real" and t.state == "running"]
    assert len(real_out) == 1 and after[real_out[0].number].state == "running"  # pending: asked again on rerun
    for t in before:
        if t.state == "complete":
            assert after[t.number].state == "complete" and after[t.number].value == t.value
    assert all(t.state in ("complete", "running") for t in after.values())


class _FlakyRobot:
    """A real backend whose first call raises a bug-like error, then walks slowly (the worker thread)."""

    name = "flaky"

    def __init__(self) -> None:
        self.calls = 0

    def run(self, request):
        from mfgait.robot.base import RealResult

        self.calls += 1
        if self.calls == 1:
            raise RuntimeError("driver crashed")
        time.sleep(1.0)
        return RealResult("cost", 20.0 + request.params["FootAngleY.P"])

    def close(self) -> None:
        pass


def test_async_worker_backend_exception_fails_the_trial(tmp_path):
    """Any exception of the backend in the worker thread fails that real trial (reason and traceback), as in
    the sequential loop, and learning goes on."""
    cfg = parse_config(tomllib.loads(config_text(0.0, 30)), tmp_path / "f.toml")
    robot = _FlakyRobot()
    sm = learn(cfg, tmp_path / "f.db", out=io.StringIO(), real=robot)
    with Study.load(tmp_path / "f.db") as st:
        reals = [t for t in st.trials if t.source == "real"]
    assert robot.calls >= 2 and sm.n_real >= 1
    first = reals[0]
    assert first.state == "fail" and first.reason == "flaky backend: RuntimeError: driver crashed"
    assert "RuntimeError" in first.user_attrs["traceback"]
    assert any(t.state == "complete" for t in reals[1:])
