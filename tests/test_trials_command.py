"""`mfgait trials STUDY` lists trials; --abandon / --exclude change one with its reason kept."""

from __future__ import annotations

import pytest

from mfgait.cli import main
from mfgait.study import Study


@pytest.fixture
def db(tmp_path):
    path = tmp_path / "s.db"
    with Study.create(path, {"x": (0.0, 1.0), "y": (0.0, 1.0)}, {"sim": 1.0, "real": 3.0}, method="mfes",
                      stop={"max_iter": 4, "eps_kld": None}, seed=0) as s:
        s.tell(s.ask({"x": 0.2, "y": 0.3}, "real"), 4.0, user_attrs={"fell": False})
        s.tell(s.ask({"x": 0.6, "y": 0.3}, "real"), 9.5, user_attrs={"fell": True})
        s.tell(s.ask({"x": 0.5, "y": 0.5}, "sim"), 2.0, user_attrs={"falls": 1, "runs": [{}, {}, {}]})
        s.fail(s.ask({"x": 0.1, "y": 0.1}, "real"), "skipped by the operator")
        s.ask({"x": 0.9, "y": 0.9}, "real")  # pending: a backend that crashes would repeat it forever
    return path


def _run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_list_shows_state_source_cost_fell_reason(db, capsys):
    code, out, _ = _run(capsys, "trials", str(db))
    assert code == 0
    lines = out.splitlines()
    assert lines[1].split() == ["#", "state", "source", "cost", "fell", "reason"]
    rows = [ln.split(None, 5) for ln in lines[2:]]
    assert [r[:3] for r in rows] == [["0", "complete", "real"], ["1", "complete", "real"], ["2", "complete", "sim"],
                                     ["3", "fail", "real"], ["4", "running", "real"]]
    assert [r[3] for r in rows] == ["4.0000", "9.5000", "2.0000", "-", "-"]
    assert [r[4] for r in rows] == ["no", "yes", "1/3", "-", "-"]
    assert rows[3][5] == "skipped by the operator"


def test_abandon_a_pending_trial_and_exclude_a_complete_one(db, capsys, tmp_path):
    code, out, _ = _run(capsys, "trials", str(db), "--abandon", "4", "--why", "the robot script crashes after the run")
    assert code == 0 and "trial 4 abandoned" in out
    code, out, _ = _run(capsys, "trials", str(db), "--exclude", "1", "--why", "a cable pulled the robot over")
    assert code == 0 and "trial 1 excluded" in out
    assert " 1  excluded   real        9.5000   yes  a cable pulled the robot over" in out
    with Study.load(db) as s:
        assert s.pending() == []
        t = s.trial(1)
        assert (t.state, t.value, t.reason) == ("excluded", 9.5, "a cable pulled the robot over")
        X, delta, y = s.history()
        assert y.tolist() == [4.0, 2.0]  # the excluded trial is out of the model ...
        assert s.best_real().number == 0
        assert len(s.trials) == 5  # ... but nothing was deleted
        assert s.total_cost() == 3.0 + 3.0 + 1.0  # and it was run: it counts in the budget
    # the report lists it with its state and reason, and leaves it out of the model's data
    from mfgait.report.build import build_report
    from mfgait.report.data import load_study_data

    data = load_study_data(db)
    assert [t.number for t in data.complete()] == [0, 2]
    build_report(data, tmp_path / "rep", 2, None, 8)
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "<td>excluded</td>" in page and "a cable pulled the robot over" in page
    assert "<td>abandoned</td>" in page and "the robot script crashes after the run" in page


@pytest.mark.parametrize("argv, msg", [
    (["--exclude", "1"], "say why with --why"),
    (["--exclude", "3", "--why", "x"], "trial 3 is fail; only a complete trial can be excluded"),
    (["--exclude", "4", "--why", "x"], "use abandon for a waiting or running trial"),
    (["--abandon", "0", "--why", "x"], "trial 0 is already told cost 4.0"),
    (["--abandon", "17", "--why", "x"], "no trial number 17"),
    (["--why", "x"], "--why goes with"),
])
def test_refusals_are_clear_and_change_nothing(db, capsys, argv, msg):
    with Study.load(db) as s:
        before = [(t.state, t.value, t.reason) for t in s.trials]
    code, _, err = _run(capsys, "trials", str(db), *argv)
    assert code == 2 and msg in err, err
    with Study.load(db) as s:
        assert [(t.state, t.value, t.reason) for t in s.trials] == before


def test_excluded_trials_count_in_the_stop_budget(db):
    with Study.load(db) as s:
        s.abandon(4, "x")
        assert s.should_stop() is None  # 3 evaluated of max_iter 4
        s.tell(s.ask({"x": 0.3, "y": 0.3}, "sim"), 1.0)
        s.exclude(5, "bad sim run")
        assert s.should_stop() is not None
