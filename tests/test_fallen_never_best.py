"""A trial in which the robot fell is never presented as the best observed real trial: learn's summary and
progress line, ``Study.best_real``, ``mfgait trials``, ``mfgait report``, ``mfgait export --optuna``, the
dashboard's JSON and Random Search's recommendation, in both fall modes.

The studies are learned through ``mfgait learn`` with the toy runner as the proxy robot, whose cost is raised
above J_max (``offset = 60``, J_max = 30 - 10 + 25 = 45) so that a fall, stored as J_max, is the lowest told
value (``constraint`` mode: walking costs are not clipped) or tied with the clipped walking costs and first
(``clip`` mode).
"""

from __future__ import annotations

import contextlib
import io
import json
import os

import numpy as np
import pytest

from mfgait.cli import main
from mfgait.study import Study

TOY = "mfgait.experiment.toy:toy_runner"

CONFIG = """
[experiment]
name = "toyfall"
plane = "sagittal"
seed = 3
[parameters]
"FootAngleY.P" = [0.0, 4.0]
"FootAngleY.D" = [0.0, 4.0]
[sim]
trials = 2
workers = 1
runner = "{runner}"
[real]
backend = "proxy"
world = {{offset = 60.0, fall_norm = {fall_norm}}}
[sources]
sim = 1.0
real = 3.0
[cost]
falls = "{falls}"
[model]
mu_sim = 30.0
mu_eps = -10.0
s_tot = 10.0
[stop]
eps_kld = "none"
max_iter = {n}
max_real = {n}
"""

J_MAX = 30.0 - 10.0 + 25.0


def _learn(tmp_path, falls: str, fall_norm: float, n: int):
    cfg = tmp_path / f"{falls}.toml"
    cfg.write_text(CONFIG.format(runner=TOY, falls=falls, fall_norm=fall_norm, n=n))
    db = tmp_path / f"{falls}.db"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["learn", str(cfg), "--method", "random", "--study", str(db)]) == 0
    with Study.load(db) as s:
        trials = s.complete_trials()
    return db, buf.getvalue(), trials


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """(path, learn output, complete trials) of a constraint-mode and a clip-mode Random Search study."""
    tmp = tmp_path_factory.mktemp("falls")
    return {falls: _learn(tmp, falls, fall_norm, n) for falls, fall_norm, n in
            (("constraint", 1.2, 8), ("clip", 1.0, 6))}


def _fell(t) -> bool:
    return bool(t.user_attrs.get("fell"))


def _check_setting(mode, trials):
    """The precondition of the regression: a fall has the lowest told value (first on ties)."""
    real = [t for t in trials if t.source == "real"]
    assert any(_fell(t) for t in real) and any(not _fell(t) for t in real)
    first_min = min(real, key=lambda t: (t.value, t.number))
    assert _fell(first_min) and first_min.value == pytest.approx(J_MAX), (mode, first_min)
    walked = [t for t in real if not _fell(t)]
    return {t.number for t in real if _fell(t)}, min(walked, key=lambda t: (t.value, t.number))


@pytest.mark.parametrize("mode", ["constraint", "clip"])
def test_learn_summary_and_study_never_call_a_fall_best(studies, mode):
    db, out, trials = studies[mode]
    fallen, best = _check_setting(mode, trials)
    line = next(ln for ln in out.splitlines() if "best observed real:" in ln)
    assert f"#{best.number} " in line, line
    with Study.load(db) as s:
        assert s.best_real().number == best.number
        rec = s.recommend()
    # Random Search's recommendation is its best observed real point: never gains that fell
    assert rec["x"] == pytest.approx(list(best.params.values()))
    assert rec["best_observed_y"] == pytest.approx(best.value)
    rec_line = next(ln for ln in out.splitlines() if ln.strip().startswith("recommendation:"))
    assert f"FootAngleY.P={best.params['FootAngleY.P']:.4f}" in rec_line, rec_line
    # every progress line's stored recommendation is a walked trial
    with Study.load(db) as s:
        by_x = {tuple(t.x.tolist()): t for t in s.complete_trials()}
        for t in s.trials:
            r = t.info.get("recommendation")
            if r and r.get("x") is not None:
                assert not _fell(by_x[tuple(r["x"])]), (t.number, r)
                assert by_x[tuple(r["best_observed_x"])].number not in fallen


@pytest.mark.parametrize("mode", ["constraint", "clip"])
def test_trials_command_names_the_best_walked_trial(studies, mode, capsys):
    db, _, trials = studies[mode]
    _, best = _check_setting(mode, trials)
    assert main(["trials", str(db)]) == 0
    assert f"best observed real: #{best.number} cost {best.value:.4f}" in capsys.readouterr().out


@pytest.mark.parametrize("mode", ["constraint", "clip"])
def test_report_never_calls_a_fall_best(studies, mode, tmp_path):
    db, _, trials = studies[mode]
    fallen, best = _check_setting(mode, trials)
    assert main(["report", str(db), "--out", str(tmp_path / "r"), "--snapshots", "1", "--resolution", "9"]) == 0
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    s = summary.get("summary", summary)
    assert s["best_real"]["number"] == best.number
    assert s["recommendation"]["x"] == pytest.approx(list(best.params.values()))
    html = (tmp_path / "r" / "index.html").read_text()
    assert f"at trial {best.number}:" in html
    # the running best of the real source in the cost figure skips the falls too
    from mfgait.report.data import load_study_data
    from mfgait.report.series import running_best

    nums, run = running_best(load_study_data(db).trials, "real")
    assert not set(nums.tolist()) & fallen and run[-1] == pytest.approx(best.value)


@pytest.mark.parametrize("mode", ["constraint", "clip"])
def test_optuna_export_never_makes_a_fall_the_best_trial(studies, mode, tmp_path):
    optuna = pytest.importorskip("optuna")
    db, _, trials = studies[mode]
    fallen, best = _check_setting(mode, trials)
    url = f"sqlite:///{tmp_path / 'o.db'}"
    assert main(["export", str(db), "--optuna", url]) == 0
    ost = optuna.load_study(study_name="toyfall-real", storage=url)
    assert ost.best_trial.user_attrs["mfgait_number"] == best.number
    for ot in ost.trials:
        if ot.user_attrs["mfgait_number"] in fallen:
            assert ot.state == optuna.trial.TrialState.FAIL and ot.value is None
            assert ot.user_attrs["mfgait_fail_as"] == "fell" and ot.user_attrs["fell"] is True
            assert ot.user_attrs["mfgait_value"] == pytest.approx(J_MAX)
            assert ot.user_attrs["mfgait_state"] == "complete"


@pytest.mark.parametrize("mode", ["constraint", "clip"])
def test_dashboard_json_never_calls_a_fall_best(studies, mode):
    try:
        from starlette.testclient import TestClient

        from mfgait.dashboard.app import create_app
    except ImportError as exc:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"the dashboard stack is not installed ({exc})")
    db, _, trials = studies[mode]
    fallen, best = _check_setting(mode, trials)
    with TestClient(create_app(db, model_wait=600.0), base_url="http://127.0.0.1:8750") as c:
        st = c.get("/api/study").json()
        model = c.get("/api/model").json()
    assert st["best_real"]["number"] == best.number
    walked = {tuple(t.x.tolist()) for t in trials if not _fell(t)}
    assert tuple(st["recommendation"]["x"]) in walked
    assert tuple(st["recommendation"]["best_observed_x"]) in walked
    assert model["recommendation"]["x"] == pytest.approx(list(best.params.values()))


def test_gp_recommendation_record_skips_a_fall_in_clip_mode(tmp_path):
    """MF-ES in clip mode: the cost GP sees the fall as the cost J_max (the thesis), but the recommendation's
    best observed real point is the best trial that walked."""
    s = Study.create(tmp_path / "g.db", {"a": (0.0, 1.0), "b": (0.0, 1.0)}, {"sim": 1.0, "real": 3.0},
                     model={"lengthscales": [0.3, 0.3], "std_sim": 6.0, "std_err": 3.0, "noise_sim": 0.1,
                            "noise_real": 0.3, "mean_sim": 20.0, "mean_err": 0.0, "fit": False},
                     options={"falls": "clip"})
    s.add_trial({"a": 0.9, "b": 0.9}, "real", J_MAX, user_attrs={"fell": True, "clipped": True})
    s.add_trial({"a": 0.2, "b": 0.3}, "real", J_MAX, user_attrs={"fell": False, "clipped": True})
    s.add_trial({"a": 0.4, "b": 0.4}, "sim", 12.0, user_attrs={"falls": 0, "n_runs": 2})
    rec = s.recommend()
    assert rec["best_observed_x"] == pytest.approx([0.2, 0.3]) and s.best_real().number == 1
    t = s.ask()
    stored = t.info["recommendation"]
    assert stored["best_observed_x"] == pytest.approx([0.2, 0.3])
    # only falls: no best observed real trial at all
    s2 = Study.create(tmp_path / "h.db", {"a": (0.0, 1.0)}, {"real": 1.0}, method="random")
    s2.add_trial({"a": 0.5}, "real", J_MAX, user_attrs={"fell": True})
    assert s2.best_real() is None and s2.recommend() is None
    t2 = s2.ask()
    assert t2.info["recommendation"] is None
    assert t2.info["recommendation_error"] == "no real trial without a fall yet"
    assert np.isfinite(t2.x).all()
