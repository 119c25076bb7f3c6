"""Any exception of a real backend or a trial function becomes a failed trial with its reason, never a
pending trial that repeats on every restart; an interrupt is not a failure."""

from __future__ import annotations

import io
import sys
import textwrap

import pytest

from mfgait.errors import BackendError
from mfgait.experiment.config import parse_config
from mfgait.experiment.learn import Learner, learn, open_study
from mfgait.experiment.sim_eval import SimBatch
from mfgait.robot.base import RealResult
from mfgait.study import Study
from test_experiment_learn import ScriptedBackend, enqueue, make_cfg

A = {"FootAngleY.P": 1.0, "FootAngleY.D": 0.5}
BIG = {"FootAngleY.P": 3.0, "FootAngleY.D": 0.5}


def test_an_unexpected_backend_exception_fails_the_trial_and_learning_goes_on(tmp_path):
    cfg = make_cfg(tmp_path, max_iter=1)  # failed trials do not count: it stops after one complete trial
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    enqueue(study, [(A, "real"), (A, "real"), (A, "real")])
    study.close()
    bad = UnicodeDecodeError("utf-8", b"41\xb0C", 2, 3, "invalid start byte")
    real = ScriptedBackend([RuntimeError("driver lost the IMU"), bad, RealResult("cost", 2.0)])
    out = io.StringIO()
    summary = learn(cfg, tmp_path / "s.db", "mfes", out=out, real=real)
    trials = Study.load(tmp_path / "s.db").trials
    assert [t.state for t in trials] == ["fail", "fail", "complete"]
    assert trials[0].reason == "scripted backend: RuntimeError: driver lost the IMU"
    assert "UnicodeDecodeError" in trials[1].reason
    assert "driver lost the IMU" in trials[0].user_attrs["traceback"]
    assert summary.n_failed == 2 and out.getvalue().count("FAILED") == 2
    # nothing is pending: a rerun does not drive the robot again
    again = ScriptedBackend([])
    learn(cfg, tmp_path / "s.db", "mfes", out=io.StringIO(), real=again)
    assert again.requests == []


def test_an_interrupt_at_the_operator_prompt_is_not_a_failure(tmp_path):
    cfg = make_cfg(tmp_path, max_iter=1)
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    enqueue(study, [(A, "real")])
    study.close()
    with pytest.raises(KeyboardInterrupt):
        learn(cfg, tmp_path / "s.db", "mfes", out=io.StringIO(), real=ScriptedBackend([KeyboardInterrupt()]))
    (t,) = Study.load(tmp_path / "s.db").trials
    assert t.state == "running" and t.reason is None  # pending: asked again on the next run
    learn(cfg, tmp_path / "s.db", "mfes", out=io.StringIO(), real=ScriptedBackend([RealResult("cost", 1.0)]))
    (t,) = Study.load(tmp_path / "s.db").trials
    assert t.state == "complete" and t.user_attrs["rerun"] is True


@pytest.mark.parametrize("workers", [1, 2])
def test_an_exception_of_the_trial_function_fails_the_sim_trial(tmp_path, workers):
    cfg = make_cfg(tmp_path, max_iter=2)
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    enqueue(study, [(A, "sim"), (BIG, "sim"), (A, "sim")])
    with SimBatch("mfgait.experiment.toy:raising_runner", "sim", {}, {}, "sagittal", workers=workers) as sim:
        Learner(cfg, study, sim, ScriptedBackend([]), io.StringIO()).run()
    trials = Study.load(tmp_path / "s.db").trials
    assert [t.state for t in trials] == ["complete", "fail", "complete"]
    assert trials[1].reason == "simulation: RuntimeError: simulator diverged at FootAngleY.P = 3"
    assert trials[0].value == pytest.approx(trials[2].value, abs=5.0)  # the batch after the failure runs


def test_a_dying_worker_fails_the_sim_trial_and_the_next_batch_gets_a_new_pool(tmp_path):
    cfg = make_cfg(tmp_path, max_iter=1)
    study, _ = open_study(cfg, tmp_path / "s.db", "mfes")
    enqueue(study, [(A, "sim")])
    with SimBatch("mfgait.experiment.toy:crashing_runner", "sim", {}, {}, "sagittal", workers=2) as sim:
        with pytest.raises(BackendError, match="3 trials in a row failed"):
            Learner(cfg, study, sim, ScriptedBackend([]), io.StringIO()).run()
    trials = Study.load(tmp_path / "s.db").trials
    assert [t.state for t in trials] == ["fail"] * 3  # each batch had a new pool, and died again
    assert all("simulation worker process died" in t.reason for t in trials)


NON_UTF8_ROBOT = textwrap.dedent(r'''
    import sys
    sys.stdout.buffer.write(b"hip at 41\xb0C\n")
    sys.stderr.buffer.write(b"servo 3 overheated: 82\xb0C\n")
    sys.exit(3)
''')


def test_command_printing_non_utf8_bytes_gives_a_failed_trial_not_a_pending_one(tmp_path):
    """The reproduction of a reported failure: a Latin-1 degree sign on the robot script's output."""
    script = tmp_path / "robot.py"
    script.write_text(NON_UTF8_ROBOT)
    data = {
        "experiment": {"name": "cmd"},
        "parameters": {"FootAngleY.P": [0.0, 2.0], "FootAngleY.D": [0.0, 2.0]},
        "sim": {"runner": "mfgait.experiment.toy:toy_runner", "workers": 1},
        "real": {"backend": "command", "command": [sys.executable, str(script)], "timeout": 60},
        "sources": {"sim": 1.0, "real": 3.0},
        "stop": {"eps_kld": "none", "max_iter": 1, "max_real": 1},
    }
    cfg = parse_config(data, tmp_path / "cmd.toml")
    study, _ = open_study(cfg, tmp_path / "cmd.db", "mfes")
    study.enqueue({"FootAngleY.P": 1.0, "FootAngleY.D": 0.5}, "real")
    study.close()
    learn(cfg, tmp_path / "cmd.db", "mfes", out=io.StringIO())
    study = Study.load(tmp_path / "cmd.db")
    trials = study.trials
    assert trials[0].state == "fail" and study.pending() == []  # nothing left to drive the robot again
    assert "status 3" in trials[0].reason and "servo 3 overheated: 82\ufffdC" in trials[0].reason
