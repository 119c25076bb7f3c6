"""SIGKILL `mfgait learn` during a simulation batch and at an operator prompt; rerun: nothing lost or duplicated."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mfgait.experiment.config import load_config
from mfgait.experiment.learn import open_study
from mfgait.study import Study

CONFIG = """
[experiment]
name = "killme"
seed = 2

[parameters]
"FootAngleY.P" = [0.0, 4.0]
"FootAngleY.D" = [0.0, 4.0]

[sim]
trials = 2
workers = 2
runner = "mfgait.experiment.toy:toy_runner"
world = { delay = 1.5 }

[real]
backend = "operator"

[sources]
sim = 1.0
real = 10.0

[model]
mu_sim = 30.0
mu_eps = -10.0

[stop]
eps_kld = "none"
max_iter = 5
max_real = 3
"""

POINTS = [
    ({"FootAngleY.P": 1.0, "FootAngleY.D": 0.5}, "sim"),
    ({"FootAngleY.P": 2.0, "FootAngleY.D": 0.5}, "sim"),
    ({"FootAngleY.P": 1.5, "FootAngleY.D": 1.0}, "real"),
    ({"FootAngleY.P": 0.5, "FootAngleY.D": 2.0}, "sim"),
    ({"FootAngleY.P": 2.5, "FootAngleY.D": 0.1}, "real"),
]


def states(db: Path) -> list[str]:
    with Study.load(db) as s:
        return [t.state for t in s.trials]


def start(cfg: Path, db: Path, out: Path) -> subprocess.Popen:
    fh = out.open("w")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-m", "mfgait.cli", "learn", str(cfg), "--study", str(db)],
                            stdin=subprocess.PIPE, stdout=fh, stderr=subprocess.STDOUT, text=True, env=env)


def wait_for(cond, timeout: float = 60.0, what: str = "") -> None:
    t0 = time.time()
    while time.time() - t0 < timeout:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def test_sigkill_during_sim_batch_and_operator_prompt_then_resume(tmp_path):
    cfg_path = tmp_path / "killme.toml"
    cfg_path.write_text(CONFIG)
    db = tmp_path / "killme.db"
    cfg = load_config(cfg_path)
    study, _ = open_study(cfg, db, "mfes")
    for params, source in POINTS:
        study.enqueue(params, source)
    study.close()

    # 1) kill during the second simulation batch (trial 0 told, trial 1 asked and running)
    p = start(cfg_path, db, tmp_path / "run1.txt")
    try:
        wait_for(lambda: states(db)[:2] == ["complete", "running"], what="trial 1 running")
        time.sleep(0.5)  # inside the 1.5 s batch
        p.send_signal(signal.SIGKILL)
        p.wait(10)
    finally:
        if p.poll() is None:
            p.kill()
    assert states(db) == ["complete", "running", "waiting", "waiting", "waiting"]
    with Study.load(db) as s:
        first = s.trial(0)

    # 2) rerun: trial 1 is re-run, then the operator is asked for trial 2; kill at the prompt
    out2 = tmp_path / "run2.txt"
    p = start(cfg_path, db, out2)
    try:
        wait_for(lambda: "Press Enter to start" in out2.read_text(), what="the operator prompt")
        p.send_signal(signal.SIGKILL)
        p.wait(10)
    finally:
        if p.poll() is None:
            p.kill()
    assert "resuming: 1 pending trial(s)" in out2.read_text()
    assert states(db) == ["complete", "complete", "running", "waiting", "waiting"]
    with Study.load(db) as s:
        assert s.trial(1).user_attrs["rerun"] is True
        assert s.trial(0).value == first.value and s.trial(0).datetime_complete == first.datetime_complete

    # 3) rerun to the end: the operator is asked for trial 2 again, then trial 3 (sim), then trial 4
    out3 = tmp_path / "run3.txt"
    p = start(cfg_path, db, out3)
    try:
        text, _ = p.communicate("\n12.5\n\n\nfall\n\n", timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    log = out3.read_text()
    assert p.returncode == 0, log
    assert log.count("=== real experiment #2") == 1 and log.count("=== real experiment #4") == 1
    assert "stopped: max_iter reached" in log
    with Study.load(db) as s:
        trials = s.trials
        assert [t.state for t in trials] == ["complete"] * 5
        assert [(t.params, t.source) for t in trials] == POINTS  # each evaluation exactly once, none lost
        assert trials[2].user_attrs["integral"] == pytest.approx(12.5)
        assert trials[4].user_attrs["fell"] is True and trials[4].value == pytest.approx(30.0 - 10.0 + 25.0)
        assert trials[1].value == pytest.approx(_uninterrupted_value(cfg, 1, POINTS[1][0]), rel=1e-12)


def _uninterrupted_value(cfg, number, params):
    """What trial ``number`` would have been told without the kill (same seeds, same code)."""
    from mfgait.experiment import costing
    from mfgait.experiment.sim_eval import SIM_STREAM, trial_seed
    from mfgait.experiment.toy import toy_runner

    fn = toy_runner("sim", {}, {}, "sagittal")
    outs = [fn(cfg.gains(params), trial_seed(cfg.seed, SIM_STREAM, number, k)) for k in range(cfg.sim.trials)]
    return costing.sim_value(cfg, params, outs)[0]
