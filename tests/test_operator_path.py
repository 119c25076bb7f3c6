"""The operator's path through the public commands: `mfgait learn` with the operator console (scripted console
input) or the command backend (a fake robot script), then `mfgait evaluate` and `mfgait report`."""

from __future__ import annotations

import html
import math
import subprocess
import sys
import time

import numpy as np
import pytest

from mfgait.study import Study
from operator_path import learn_process, run_cli, write_config


def nu(p, d, s=7.5, gamma=6.0, lam=0.75, theta_max=(4.0, 4.0)):
    """Eq. (5.6), written out."""
    return s / (1.0 + math.exp(-gamma * (math.hypot(p, d) - lam * math.hypot(*theta_max))))


@pytest.mark.parametrize("falls", ["constraint", "clip"])
def test_the_confirmed_value_is_the_stored_value(tmp_path, capsys, falls):
    cfg = write_config(tmp_path / "toy.toml", cost={"falls": falls}, stop={"max_iter": 1, "max_real": 1})
    db = tmp_path / "s.db"
    code, out, _ = run_cli(["learn", cfg, "--study", db, "--method", "random"], "\n60\n\n", capsys)
    assert code == 0, out
    with Study.load(db) as s:
        t = s.trials[0]
    total = 60.0 + nu(*t.params.values())
    prompt = next(line for line in out.splitlines() if "Store cost" in line)
    if falls == "clip":  # J_max (5.11) = 30 - 10 + 25
        assert t.value == pytest.approx(45.0) and t.user_attrs["clipped"] is True
        assert f"= {total:.4g}, clipped to J_max = 45?" in prompt
    else:  # a walked trial's cost is not clipped with the fall constraint: shown as stored
        assert t.value == pytest.approx(total, rel=1e-12) and t.user_attrs["clipped"] is False
        assert "clipped to" not in prompt and f"= {t.value:.4g} (above J_max = 45; not clipped" in prompt


def test_end_of_input_aborts_when_no_dashboard_serves_the_study(tmp_path):
    cfg = write_config(tmp_path / "toy.toml", stop={"max_iter": 1, "max_real": 1})
    db, log = tmp_path / "s.db", tmp_path / "out.txt"
    p = learn_process(cfg, db, "--method", "random", out=log)
    try:
        code = p.wait(timeout=120)
    except subprocess.TimeoutExpired:
        p.kill()
        pytest.fail("learn waited for a dashboard that does not exist: " + log.read_text())
    text = log.read_text()
    assert code == 1, text
    assert "no dashboard serves this study: abort" in text and "aborted by the operator" in text
    with Study.load(db) as s:
        assert [t.state for t in s.trials] == ["abandoned"]  # an abort (docs: the trial is abandoned)


def test_end_of_input_waits_for_the_dashboard_that_serves_the_study(tmp_path):
    from mfgait.study.presence import serving

    cfg = write_config(tmp_path / "toy.toml", stop={"max_iter": 1, "max_real": 1})
    db, log = tmp_path / "s.db", tmp_path / "out.txt"

    def phase(s):
        return ((s.trials[0].user_attrs.get("operator") or {}).get("phase")) if s.trials else None

    def wait_for(want, p):
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120:
            assert p.poll() is None, log.read_text()
            if db.exists():
                with Study.load(db) as s:
                    if phase(s) == want:
                        return
            time.sleep(0.1)
        pytest.fail(f"no phase {want}: " + log.read_text())

    with serving(db):  # this test process is the dashboard: it answers through the study, as the page does
        p = learn_process(cfg, db, "--method", "random", out=log)
        try:
            wait_for("proposed", p)
            with Study.load(db) as s:
                s.channel.answer(0, {"action": "approve"})
            wait_for("triggered", p)
            with Study.load(db) as s:
                s.channel.answer(0, {"action": "cost", "cost": 3.0})
            assert p.wait(timeout=120) == 0, log.read_text()
        finally:
            if p.poll() is None:
                p.kill()
    assert "waiting for an answer from the dashboard" in log.read_text()
    with Study.load(db) as s:
        assert s.trials[0].state == "complete" and s.trials[0].user_attrs["integral"] == 3.0
    assert not list(tmp_path.glob("s.db-dashboard.*"))  # the presence file went with the dashboard


def _line(out: str, number: int) -> str:
    return next(line for line in out.splitlines() if line.startswith(f"{number:3d}  real"))


def test_random_search_progress_and_header(tmp_path, capsys):
    cfg = write_config(tmp_path / "toy.toml", stop={"max_iter": 3, "max_real": 3})
    db = tmp_path / "s.db"
    code, out, _ = run_cli(["learn", cfg, "--study", db, "--method", "random"], "\n5\n\n\n3\n\n\n9\n\n", capsys)
    assert code == 0, out
    with Study.load(db) as s:
        values = [t.value for t in s.trials]
    # the best observed column includes the row's own trial (it used to show the best before it)
    for k in range(3):
        assert f"(best observed {min(values[:k + 1]):.3f})" in _line(out, k), (k, out)


def test_random_search_header_describes_what_it_uses(tmp_path, capsys):
    cfg = write_config(tmp_path / "toy.toml", stop={"max_iter": 1, "max_real": 1})
    code, out, _ = run_cli(["learn", cfg, "--study", tmp_path / "s.db", "--method", "random"], "\n5\n\n", capsys)
    assert code == 0, out
    header = out.split("\n  0  real")[0]
    assert "eps_kld" not in header and "learned constraint" not in header  # Random Search uses neither
    assert "no KLD stop" in header and "without a fall constraint" in header


FAILING = """import sys
sys.exit(1)
"""

FALLING = """import os, sys
log = os.environ["MFGAIT_LOG"]
with open(log, "w") as fh:
    fh.write("# the script's log of a trial in which the robot fell\\n")
sys.exit(10)
"""


def test_repeated_failures_exit_with_status_3_not_bad_input(tmp_path, capsys):
    script = tmp_path / "robot.py"
    script.write_text(FAILING)
    cfg = write_config(tmp_path / "toy.toml", real={"backend": "command", "command": [sys.executable, str(script)],
                                                    "timeout": 60},
                       stop={"max_iter": 5, "max_real": 5})
    code, _, err = run_cli(["learn", cfg, "--study", tmp_path / "s.db", "--method", "random"], "", capsys)
    assert code == 3, err
    assert "3 trials in a row failed" in err


def test_a_fall_told_by_exit_10_keeps_the_scripts_log(tmp_path, capsys):
    script = tmp_path / "robot.py"
    script.write_text(FALLING)
    cfg = write_config(tmp_path / "toy.toml", real={"backend": "command", "command": [sys.executable, str(script)],
                                                    "timeout": 60},
                       stop={"max_iter": 1, "max_real": 1})
    db = tmp_path / "s.db"
    code, out, _ = run_cli(["learn", cfg, "--study", db, "--method", "random"], "", capsys)
    assert code == 0, out
    log = tmp_path / "s-trials" / "trial-0000.csv"
    assert log.is_file()
    code, _, err = run_cli(["report", db, "--out", tmp_path / "rep"], "", capsys)
    assert code == 0, err
    page = (tmp_path / "rep" / "index.html").read_text()
    row = next(r for r in page.split("<tr") if "<td>0</td>" in r)
    assert str(log.resolve()) in html.unescape(row)


def test_resuming_without_the_original_set_names_what_the_study_keeps(tmp_path, capsys):
    cfg = write_config(tmp_path / "toy.toml", stop={"max_iter": 2, "max_real": 2})
    db = tmp_path / "s.db"
    sets = ["--set", "stop.max_iter=1", "--set", "stop.max_real=1", "--set", "safety.p_fall_real=0.01"]
    code, out, _ = run_cli(["learn", cfg, "--study", db, "--method", "random", *sets], "\n5\n\n", capsys)
    assert code == 0 and "max_iter reached" in out, out
    code, out, _ = run_cli(["learn", cfg, "--study", db, "--method", "random"], "", capsys)
    assert code == 0, out
    note = next(line for line in out.splitlines() if "keeps the settings it was created with" in line)
    assert "[stop] max_iter = 1 (now 2)" in note and "[stop] max_real = 1 (now 2)" in note
    assert "[safety] p_fall_real = 0.01 (now 0.05)" in note
    code, out, _ = run_cli(["learn", cfg, "--study", db, "--method", "random", *sets], "", capsys)
    assert code == 0 and "keeps the settings" not in out  # the same --sets: nothing to name


def test_costs_figure_tells_failed_from_excluded(tmp_path, capsys):
    from matplotlib.collections import PathCollection
    from matplotlib.lines import Line2D

    from mfgait.report.data import load_study_data
    from mfgait.report.figures import draw_costs

    cfg = write_config(tmp_path / "toy.toml", stop={"max_iter": 2, "max_real": 2})  # a skip is not spent
    db = tmp_path / "s.db"
    code, out, _ = run_cli(["learn", cfg, "--study", db, "--method", "random"], "\n5\n\nskip\n\n3\n\n", capsys)
    assert code == 0, out
    assert run_cli(["trials", db, "--exclude", "2", "--why", "a cable pulled the robot"], "", capsys)[0] == 0
    assert run_cli(["report", db, "--out", tmp_path / "rep"], "", capsys)[0] == 0
    assert (tmp_path / "rep" / "costs.png").is_file()
    with Study.load(db) as s:
        assert [t.state for t in s.trials] == ["complete", "fail", "excluded"]
        excluded_cost = s.trials[2].value
    ax = draw_costs(load_study_data(str(db))).axes[0]
    _, labels = ax.get_legend_handles_labels()
    fail = [ln for ln in ax.lines if isinstance(ln, Line2D) and list(ln.get_xdata()) == [1, 1]]
    at_2 = [c for c in ax.collections if isinstance(c, PathCollection) and len(c.get_offsets())
            and list(c.get_offsets()[:, 0]) == [2]]
    assert len(fail) == 1 and fail[0].get_label() == "fail trial (no cost)"
    assert not [ln for ln in ax.lines if list(ln.get_xdata()) == [2, 2]]  # excluded: not a "no cost" line
    assert len(at_2) == 1 and at_2[0].get_offsets()[0, 1] == pytest.approx(excluded_cost)
    assert "excluded (cost kept, not in the model)" in labels


def test_a_short_mfes_study_says_why_it_has_no_real_trial_and_no_recommendation(tmp_path, capsys):
    # without real data the fall model's prior puts P_real(fall) above p_fall_real = 0.05 everywhere: the toy
    # needs about 12 simulations before one point is allowed (measured), so 8 never reach the robot
    cfg = write_config(tmp_path / "toy.toml", stop={"max_iter": 8, "max_real": 3})
    db = tmp_path / "s.db"
    code, out, _ = run_cli(["learn", cfg, "--study", db], "", capsys)
    assert code == 0, out
    with Study.load(db) as s:
        assert [t.source for t in s.trials] == ["sim"] * 8 and all(t.state == "complete" for t in s.trials)
    start = out.split("\n  0  sim")[0]
    assert "warning: no real trial is allowed yet (no candidate with P_real(fall) <= 0.05" in start
    assert "at most 8 simulations" in start and "a larger budget" in start and "p_fall_real" in start
    tail = out.split("stopped:")[1]
    assert "no real trial: the fall constraint allowed none up to the last proposal (#7" in tail
    assert "no recommendation: no point with P_real(fall) <= 0.05 yet" in tail
    code, _, err = run_cli(["evaluate", db, "--out", tmp_path / "ev"], "", capsys)
    assert code == 2
    assert "no complete trials?" not in err
    assert "no recommendation: no point with P_real(fall) <= 0.05 yet" in err and "least risky point" in err


def _lognormal_band(mean, std, level=0.90):
    """Median and central band of the log-normal with this mean and std (scipy's lognorm as the oracle)."""
    from scipy.stats import lognorm

    s2 = math.log1p((std / mean) ** 2)
    dist = lognorm(s=math.sqrt(s2), scale=math.exp(math.log(mean) - s2 / 2))
    return dist.median(), dist.ppf((1 - level) / 2), dist.ppf((1 + level) / 2)


def _band_text(b) -> str:
    return f"{b[0]:.4g} (90 % band {b[1]:.4g} to {b[2]:.4g})"


@pytest.fixture(scope="module")
def mfes_to_the_robot(tmp_path_factory):
    """A toy MF-ES study (log cost model, the default) that simulates 12 times, then asks the robot once
    (measured with this seed), run by `mfgait learn` with the operator's answers; (study path, output)."""
    import contextlib
    import io

    tmp = tmp_path_factory.mktemp("mfes")
    cfg = write_config(tmp / "toy.toml", stop={"max_iter": 13, "max_real": 1})
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code, _, _ = run_cli(["learn", cfg, "--study", tmp / "s.db"], "\n15\n\n")
    assert code == 0, out.getvalue()
    return tmp / "s.db", out.getvalue()


def test_predictions_are_the_median_and_band_of_the_log_normal(mfes_to_the_robot):
    db, out = mfes_to_the_robot
    with Study.load(db) as s:
        real = [t for t in s.trials if t.source == "real"]
        assert len(real) == 1 and s.options["transform"] == "log"
        mean, std = real[0].info["predicted"]["real"]
        rec = s.recommend()
    shown = next(line for line in out.splitlines() if "predicted real cost:" in line)
    assert shown.strip() == f"predicted real cost: {_band_text(_lognormal_band(mean, std))}"
    assert "+-" not in shown
    summary = next(line for line in out.splitlines() if line.startswith("  recommendation:"))
    assert f"(predicted real cost {_band_text(_lognormal_band(rec['mean'], rec['std']))})" in summary


def test_dashboard_shows_the_median_band_and_the_observed_range(mfes_to_the_robot):
    from starlette.testclient import TestClient

    from mfgait.dashboard.app import create_app

    db, _ = mfes_to_the_robot
    with Study.load(db) as s:
        values = [t.value for t in s.complete_trials() if t.source == "real"]
        t = next(t for t in s.trials if t.source == "real")
        mean, std = t.info["predicted"]["real"]
        view = s.model_after(None)
    app = create_app(db, None)  # as the dashboard's own page talks to it (its address, its page token)
    client = TestClient(app, base_url="http://127.0.0.1:8750", headers={"X-Mfgait-Token": app.page_token})
    m = client.get("/api/model").json()
    assert m["kind"] == "grid" and m["transform"] == "log"
    assert m["observed_range"] == [min(values), max(values)]
    i, j = 5, 17
    c = view.cost(np.array([[m["x"][j], m["y"][i]]]), "real")
    b = _lognormal_band(float(c["mean"][0]), float(c["std"][0]))
    assert m["median"][i][j] == pytest.approx(b[0], rel=1e-6) and m["upper"][i][j] == pytest.approx(b[2], rel=1e-6)
    pr = client.post("/api/predict", json={"params": t.params}).json()
    c = view.cost(np.array([list(t.params.values())]), "real")
    assert pr["real_band"] == pytest.approx(_lognormal_band(float(c["mean"][0]), float(c["std"][0])), rel=1e-6)
    app_js = client.get("/static/app.js").text
    assert "observed-range" in app_js and "posterior median of the real cost" in app_js


def test_report_posterior_colours_on_a_log_scale_to_the_observed_range(mfes_to_the_robot, tmp_path, capsys):
    from matplotlib.colors import LogNorm
    from matplotlib.contour import ContourSet

    from mfgait.report import figures as F
    from mfgait.report.data import load_study_data
    from mfgait.report.posterior import posterior_snapshot, snapshot_iterations

    db, _ = mfes_to_the_robot
    assert run_cli(["report", db, "--out", tmp_path / "rep"], "", capsys)[0] == 0
    assert (tmp_path / "rep" / "posterior_sequence.png").is_file() or list((tmp_path / "rep").glob("posterior*"))
    data = load_study_data(str(db))
    snaps = [posterior_snapshot(data, k, resolution=9) for k in snapshot_iterations(len(data.complete()), 3)]
    y = snaps[-1].y  # every observed cost (the histories are nested)
    for fig in (F.draw_posterior_sequence(data, snaps), F.draw_posterior_final(data, snaps[-1])):
        sets = [c for ax in fig.axes if ax.name != "3d" for c in ax.collections if isinstance(c, ContourSet)
                and c.filled]
        assert sets and all(isinstance(cs.norm, LogNorm) for cs in sets)
        assert sets[0].norm.vmax == pytest.approx(y.max())  # the highest observed cost, not the tail's 7-30
        assert sets[0].norm.vmin <= y.min()
        bar = next(cs.colorbar for cs in sets if cs.colorbar is not None)
        assert "observed range" in bar.ax.get_ylabel()
        assert sorted(ln.get_ydata()[0] for ln in bar.ax.lines) == pytest.approx([y.min(), y.max()])


@pytest.mark.parametrize("falls, stop, answers", [
    # the toy's first real proposal is #12 (constraint, the default) or #9 (clip), measured with this seed
    ("constraint", {"max_iter": 20, "max_real": 2}, "skip\n" + "\n15\n\n" * 2),
    ("clip", {"max_iter": 30, "max_real": 3}, "skip\n" + "\n15\n\n" * 3),
])
def test_a_declined_real_point_keeps_the_next_real_proposals_away(tmp_path, capsys, falls, stop, answers):
    cfg = write_config(tmp_path / "toy.toml", cost={"falls": falls}, stop=stop)
    db = tmp_path / "s.db"
    code, out, _ = run_cli(["learn", cfg, "--study", db], answers, capsys)
    assert code == 0, out
    with Study.load(db) as s:
        real = [t for t in s.trials if t.source == "real"]
        declined, later = real[0], real[1:]
        assert declined.state == "fail" and declined.user_attrs["declined"] is True
        X, delta, y, fall_data = s.model_data()
        last = s.trials[-1].info
    xd = np.array(list(declined.params.values()))
    width = 4.0  # both parameters in [0, 4]
    for t in later:  # none next to the declined point (it used to be proposed again, at distance 0 to 0.01)
        assert np.max(np.abs(np.array(list(t.params.values())) - xd)) / width >= 0.1, (t.number, t.params)
    if falls == "constraint":  # a real fall of the fall model there, no cost
        rows = [i for i in range(len(fall_data)) if np.allclose(fall_data.X[i], xd) and fall_data.delta[i] == 1]
        assert rows and fall_data.k[rows[0]] == 1 and fall_data.n[rows[0]] == 1
        assert not any(np.allclose(x, xd) for x in X[delta == 1])
    else:  # clip mode: a real cost J_max = 45 there
        pairs = zip(X[delta == 1], y[delta == 1], strict=True)
        assert later and any(np.allclose(x, xd) and v == pytest.approx(45.0) for x, v in pairs)
    assert last["declined"]["trials"] == [declined.number]
    assert "declined by the operator" in out and "counted as a real fall" in out
