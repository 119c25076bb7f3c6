"""Ctrl-C during a simulation batch: any number of interrupts ends `mfgait learn` within 5 s, and the study
holds exactly what was told (a second Ctrl-C used to deadlock the worker pool's shutdown).

Each repetition runs the CLI in its own process group with two simulation worker processes, waits until
the learning loop has started, and sends SIGINT to the whole group twice (as a terminal's Ctrl-C does, so
the workers get it too), at different moments of the batch and with different gaps.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from mfgait.study import Study

CONFIG = """
[experiment]
name = "ctrlc"
seed = 3
[parameters]
"FootAngleY.P" = [0.0, 4.0]
"FootAngleY.D" = [0.0, 4.0]
[sim]
trials = 4
workers = 2
runner = "mfgait.experiment.toy:toy_runner"
world = { delay = 0.25 }
[real]
backend = "proxy"
world = { delay = 0.25 }
[sources]
sim = 1.0
real = 10.0
[model]
mu_sim = 30.0
mu_eps = -10.0
[stop]
eps_kld = "none"
max_iter = 3
max_real = 3
"""

OFFSETS = (0.0, 0.4, 0.8, 1.2, 1.6)  # after the table header: pool start-up, first batch, later batches
GAPS = (0.05, 0.3, 0.8, 1.6)         # between the two SIGINTs ("within about 2 s" of the first)
REPS = [(o, g) for g in GAPS for o in OFFSETS]  # 20

pytestmark = pytest.mark.slow


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"))


def _learn(cfg_path: Path, db: Path) -> None:
    """An uninterrupted ``mfgait learn`` (in a process like the interrupted ones: same floating point)."""
    proc = subprocess.run([sys.executable, "-m", "mfgait.cli", "learn", str(cfg_path), "--study", str(db)],
                          capture_output=True, text=True, env=_env(), timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def _run_once(cfg_path: Path, db: Path, offset: float, gap: float) -> dict:
    env = _env()
    out_path = db.with_suffix(".out")
    with open(out_path, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "mfgait.cli", "learn", str(cfg_path), "--study", str(db)],
                                stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    deadline = time.monotonic() + 60
    while " it  source" not in out_path.read_text():
        assert proc.poll() is None, out_path.read_text()
        assert time.monotonic() < deadline, "learn never started"
        time.sleep(0.02)
    time.sleep(offset)
    sent = []
    for pause in (0.0, gap):
        time.sleep(pause)
        try:
            os.killpg(proc.pid, signal.SIGINT)
            sent.append(time.monotonic())
        except ProcessLookupError:
            break
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return {"exit": None, "after_first": None, "output": out_path.read_text()}
    end = time.monotonic()
    return {"exit": proc.returncode, "after_first": end - sent[0] if sent else 0.0, "output": out_path.read_text()}


def test_double_ctrl_c_during_a_sim_batch_exits_within_5_s_and_keeps_the_study(tmp_path):
    cfg_path = tmp_path / "ctrlc.toml"
    cfg_path.write_text(CONFIG)
    ref_db = tmp_path / "reference.db"  # the uninterrupted run: what every told trial must equal
    _learn(cfg_path, ref_db)
    ref = {t.number: t for t in Study.load(ref_db).trials}

    with ThreadPoolExecutor(4) as pool:
        runs = list(pool.map(lambda k: _run_once(cfg_path, tmp_path / f"s{k}.db", *REPS[k]), range(len(REPS))))
    for k, r in enumerate(runs):
        where = f"repetition {k} (offset {REPS[k][0]} s, gap {REPS[k][1]} s):\n{r['output']}"
        assert r["exit"] is not None, f"hung: {where}"
        assert r["exit"] in (0, 130, -signal.SIGINT), where  # 0: it had finished before the interrupts
        assert r["after_first"] <= 5.0, where
        study = Study.load(tmp_path / f"s{k}.db")
        trials = study.trials
        assert all(t.state in ("complete", "running", "waiting") for t in trials), where
        assert len(study.pending()) <= 1, where
        for t in trials:
            assert t.params == ref[t.number].params, where  # same history, same proposals
            if t.state == "complete":
                assert t.value == ref[t.number].value, where
        study.close()
    assert sum(r["exit"] != 0 for r in runs) >= 15  # the interrupts really hit running studies

    for k in (len(REPS) - 1,):  # resumed, an interrupted study ends as the uninterrupted one
        _learn(cfg_path, tmp_path / f"s{k}.db")
        got = Study.load(tmp_path / f"s{k}.db").trials
        assert [(t.number, t.source, t.params, t.value) for t in got] == \
            [(t.number, t.source, t.params, t.value) for t in ref.values()]


STUBBORN_ROBOT = """
import os, signal, subprocess, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
child = subprocess.Popen([sys.executable, "-c", "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                          "signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(120)"])
open(os.path.join(os.path.dirname(os.path.abspath(sys.argv[0])), "grandchild.pid"), "w").write(str(child.pid))
time.sleep(120)
"""


def test_second_ctrl_c_during_a_robot_commands_grace_period_kills_its_group_and_exits(tmp_path):
    """The first Ctrl-C starts the SIGINT/SIGTERM/SIGKILL steps (grace 20 s here); the second ends it at once."""
    (tmp_path / "robot.py").write_text(STUBBORN_ROBOT)
    cfg = tmp_path / "cmd.toml"
    cfg.write_text(f"""
[experiment]
name = "cmd"
[parameters]
"FootAngleY.P" = [0.0, 2.0]
[sim]
runner = "mfgait.experiment.toy:toy_runner"
[real]
backend = "command"
command = ["{sys.executable}", "{tmp_path / 'robot.py'}"]
grace_seconds = 20
[sources]
sim = 1.0
real = 3.0
""")
    from mfgait.experiment.config import load_config
    from mfgait.experiment.learn import open_study

    study, _ = open_study(load_config(cfg), tmp_path / "cmd.db", "mfes")
    study.enqueue({"FootAngleY.P": 1.0}, "real")
    study.close()
    out_path = tmp_path / "out.txt"
    with open(out_path, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "mfgait.cli", "learn", str(cfg), "--study",
                                 str(tmp_path / "cmd.db")], stdout=out, stderr=subprocess.STDOUT, env=_env(),
                                start_new_session=True)
    pid_file = tmp_path / "grandchild.pid"
    deadline = time.monotonic() + 60
    while not (pid_file.is_file() and pid_file.read_text()):
        assert proc.poll() is None and time.monotonic() < deadline, out_path.read_text()
        time.sleep(0.05)
    grandchild = int(pid_file.read_text())
    try:
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(1.0)
        assert proc.poll() is None  # in the grace period: the robot script ignores SIGINT
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=5)
        assert time.monotonic() - t0 < 5
        assert proc.returncode == 130
        assert "interrupted again: stopped at once" in out_path.read_text()
        time.sleep(0.5)
        stat = Path(f"/proc/{grandchild}/stat")
        assert not stat.exists() or stat.read_text().rsplit(")", 1)[1].split()[0] in "ZX"
    finally:
        for pid in (grandchild, proc.pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    study = Study.load(tmp_path / "cmd.db")
    assert [t.state for t in study.trials] == ["running"]  # interrupted, not failed: asked again on resume
