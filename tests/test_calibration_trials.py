"""The real experiments of `mfgait calibrate` become told real trials of the study `learn` starts."""

from __future__ import annotations

import io
import sqlite3

import pytest

from mfgait.experiment import costing
from mfgait.experiment.calibrate import run_calibration, write_calibration
from mfgait.experiment.config import load_config
from mfgait.experiment.learn import learn, make_sim_batch
from mfgait.robot.base import RealResult
from mfgait.robot.operator import OperatorConsole
from mfgait.study import Study

CONFIG = """
[experiment]
name = "calreal"
seed = 4

[parameters]
"FootAngleY.P" = { bounds = [0.0, 4.0], default = 1.0 }
"FootAngleY.D" = { bounds = [0.0, 4.0], default = 0.5 }

[sim]
trials = 2
workers = 1
runner = "mfgait.experiment.toy:toy_runner"

[real]
backend = "operator"

[sources]
sim = 1.0
real = 10.0

[stop]
eps_kld = "none"
max_iter = 4
max_real = 4

[calibrate]
sim_evals = 3
real_evals = 2
spread_evals = 0
"""


class FixedRobot:
    name = "fixed"

    def __init__(self):
        self.requests = []

    def run(self, request):
        self.requests.append(request)
        return RealResult(kind="cost", cost=5.0)

    def close(self):
        pass


def test_learn_from_a_calibration_stores_its_real_experiments(tmp_path):
    path = tmp_path / "calreal.toml"
    path.write_text(CONFIG)
    cfg = load_config(path)
    # operator: 12.5 measured, then a fall (not used for the estimates, but real data), then 10
    answers = io.StringIO("\n12.5\ny\n\nfall\ny\n\n10\ny\n")
    sim = make_sim_batch(cfg)
    try:
        cal = run_calibration(cfg, sim, OperatorConsole(stdin=answers, stdout=io.StringIO()), io.StringIO())
    finally:
        sim.close()
    assert [(t["cost"], t["fell"]) for t in cal.real_trials] == [(12.5, False), (None, True), (10.0, False)]
    write_calibration(cfg, cal)
    cfg = load_config(path)  # now with the calibration merged
    robot = FixedRobot()
    db = tmp_path / "s.db"
    learn(cfg, study_path=db, method="random", out=io.StringIO(), real=robot)
    default = {"FootAngleY.P": 1.0, "FootAngleY.D": 0.5}
    with Study.load(db) as s:
        trials = s.trials
        assert len(trials) == 4 and len(robot.requests) == 1  # 3 from the calibration count in the budget
        first = trials[:3]
        assert all(t.source == "real" and t.state == "complete" and t.params == default for t in first)
        assert [t.user_attrs["origin"] for t in first] == ["calibration"] * 3
        nu = costing.penalty(cfg, default)
        jm = costing.j_max(cfg, "real")
        assert first[0].value == pytest.approx(min(12.5 + nu, jm))
        assert first[1].value == pytest.approx(jm) and first[1].user_attrs["fell"] is True
        assert first[2].value == pytest.approx(min(10.0 + nu, jm))
        assert [t.user_attrs["seed"] for t in first] == [t["seed"] for t in cal.real_trials]
    # resuming does not add them again
    learn(cfg, study_path=db, method="random", out=io.StringIO(), real=robot)
    with Study.load(db) as s:
        assert len(s.trials) == 4
    # a run killed during the import (one trial added) completes it when run again
    from mfgait.experiment.learn import add_calibration_trials, open_study

    db2 = tmp_path / "s2.db"
    study, _ = open_study(cfg, db2, "random")
    add_calibration_trials(cfg, study)
    study.close()
    con = sqlite3.connect(db2)  # as if killed after the first added trial
    con.execute("DELETE FROM trials WHERE number > 0")
    con.commit()
    con.close()
    learn(cfg, study_path=db2, method="random", out=io.StringIO(), real=robot)
    with Study.load(db2) as s:
        assert [t.user_attrs.get("calibration_index") for t in s.trials] == [0, 1, 2, None]


def test_without_the_calibration_nothing_is_added(tmp_path):
    path = tmp_path / "calreal.toml"
    path.write_text(CONFIG)
    cfg = load_config(path)
    db = tmp_path / "s.db"
    learn(cfg, study_path=db, method="random", out=io.StringIO(), real=FixedRobot())
    with Study.load(db) as s:
        assert [t.user_attrs.get("origin") for t in s.trials] == [None] * 4
