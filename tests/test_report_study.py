"""mfgait report: figures from a small real study, numbers equal to the study's, bad input."""

from __future__ import annotations

import json
import sqlite3

import numpy as np
import pytest
from PIL import Image

from mfgait.bo import StopRule
from mfgait.bo.spec import ModelSpec
from mfgait.cli import main
from mfgait.report.build import build_report
from mfgait.report.data import StudyData, TrialRecord, load_study_data
from mfgait.report.figures import penalty_values
from mfgait.report.posterior import posterior_snapshot, snapshot_iterations
from mfgait.report.series import cumulative_counts, kld_series
from mfgait.study import Study

NAMES = ["FootAngleY.P", "FootAngleY.D"]


def toy_cost(x, source: str) -> float:
    c = 40 * (x[0] - 0.3) ** 2 + 30 * (x[1] - 0.6) ** 2 + 10
    return float(c + (5 + 3 * x[0] if source == "sim" else 0.0))


def make_study(path, n_sim: int = 6, n_real: int = 4, fail_one: bool = True) -> Study:
    st = Study.create(
        path,
        {n: (0.0, 1.0) for n in NAMES},
        {"sim": 1.0, "real": 3.0},
        method="random",
        model={"mean_sim": 20.0, "std_sim": 6.0, "std_err": 4.0, "noise_real": 0.5, "fit": False},
        stop={"max_real": n_real},
        seed=3,
    )
    rng = np.random.default_rng(7)
    for _ in range(n_sim):
        x = rng.uniform(0, 1, 2)
        st.add_trial(dict(zip(NAMES, x, strict=True)), "sim", toy_cost(x, "sim"))
    if fail_one:
        t = st.ask(dict(zip(NAMES, [0.5, 0.5], strict=True)), "real")
        st.fail(t, "robot fell over the cable")
    while st.should_stop() is None:
        t = st.ask()
        st.tell(t, toy_cost(t.x, "real"))
    return st


@pytest.fixture(scope="module")
def study_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("study") / "toy.db"
    make_study(path).close()
    return path


def _valid_png(path) -> tuple[int, int]:
    assert path.stat().st_size > 1000
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.format == "PNG"
        return im.size


def test_report_cli_writes_valid_figures_and_page(study_path, tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", str(study_path), "--out", str(out), "--snapshots", "3", "--resolution", "15"]) == 0
    names = ["penalty", "kld", "evaluations", "costs", "posterior_sequence", "posterior_final"]
    for n in names:
        w, h = _valid_png(out / f"{n}.png")
        assert w > 200 and h > 100
    page = (out / "index.html").read_text()
    for n in names:
        assert f"{n}.png" in page
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["figures"]) == set(names)
    assert "max_real" in capsys.readouterr().out


def test_report_numbers_equal_the_study(study_path, tmp_path):
    data = load_study_data(study_path)
    rep = build_report(data, tmp_path / "rep", snapshots=2, resolution=10, progress=lambda m: None)
    s = rep.summary
    with Study.load(study_path) as st:
        trials = st.trials
        per: dict[str, dict[str, int]] = {}
        for t in trials:
            per.setdefault(t.source, {}).setdefault(t.state, 0)
            per[t.source][t.state] += 1
        assert s["per_source"] == per
        assert s["complete_per_source"]["real"] == sum(t.source == "real" and t.state == "complete" for t in trials)
        assert s["complete_per_source"]["sim"] == 6
        assert s["total_cost"] == pytest.approx(st.total_cost())
        assert s["stop_reason"] == st.stop_reason
        best = st.best_real()
        assert s["best_real"]["number"] == best.number
        assert s["best_real"]["cost"] == pytest.approx(best.value)
        # Random Search recommends its best real point (Algorithm 1)
        assert s["recommendation"]["x"] == pytest.approx(list(best.params.values()))
        # cumulative counts: the last entries are the totals, and they only ever step by one source
        cum = s["cumulative"]
        assert cum["sim"][-1] == 6 and cum["real"][-1] == s["complete_per_source"]["real"]
        assert np.all(np.diff(np.array(cum["sim"]) + np.array(cum["real"])) == 1)


def test_hypothetical_posterior_uses_real_points_only_and_matches_sklearn(study_path):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, RationalQuadratic

    data = load_study_data(study_path)
    n = len(data.complete())
    snap = posterior_snapshot(data, n, resolution=7)
    X, delta, y = data.arrays()
    assert snap.X.shape == (n, 2) and np.array_equal(snap.delta, delta)
    spec: ModelSpec = data.spec
    # with real points only, k_sim + k_eps = one RQ of variance s_sim^2 + s_err^2 (same lengthscale, alpha)
    var = spec.std_sim**2 + spec.std_err**2
    kern = ConstantKernel(var, "fixed") * RationalQuadratic(1.0 / 8.0, spec.alpha, "fixed", "fixed")
    real = delta == 1
    mu0 = spec.mean_sim + spec.mean_err
    gpr = GaussianProcessRegressor(kern, alpha=spec.noise_real**2, optimizer=None)
    gpr.fit(X[real], y[real] - mu0)
    G0, G1 = np.meshgrid(snap.g0, snap.g1)
    grid = np.column_stack([G0.ravel(), G1.ravel()])
    m, sd = gpr.predict(grid, return_std=True)
    np.testing.assert_allclose(snap.mean_real_only.ravel(), m + mu0, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(snap.std_real_only.ravel(), sd, rtol=1e-5, atol=1e-6)
    # the posterior with sim data differs from the real-only one
    assert np.max(np.abs(snap.mean - snap.mean_real_only)) > 0.1
    # the snapshot at iteration 3 is fitted to the first 3 complete trials only (all simulations here)
    early = posterior_snapshot(data, 3, resolution=5)
    assert early.X.shape == (3, 2) and not early.delta.any()
    np.testing.assert_allclose(early.mean_real_only, mu0)  # no real data: the prior


def test_snapshot_iterations_spread_and_end_at_last():
    assert snapshot_iterations(0) == []
    assert snapshot_iterations(1) == [1]
    its = snapshot_iterations(50, 5)
    assert its == [10, 20, 30, 40, 50]
    assert snapshot_iterations(3, 5) == [1, 2, 3]


def _kld_data(raw: list[float], rule: StopRule, filtered: list[float] | None = None,
              first: str = "real") -> StudyData:
    """A two-source study's KLD values; its first trial is from source ``first``, the others simulations."""
    trials = []
    for i, r in enumerate(raw):
        info = {"kld_raw": r}
        if filtered is not None:
            info["kld_filtered"] = filtered[i]
        trials.append(TrialRecord(i, {"a": 0.1, "b": 0.2}, first if i == 0 else "sim", "complete", 1.0 + i, info))
    return StudyData("x.db", ["a", "b"], np.array([[0, 1], [0, 1]], float), "mfes", ModelSpec(), rule, None,
                     trials, {"sim": 1.0, "real": 3.0})


def test_kld_filter_and_stop_marker_against_hand_computation():
    raw = [0.5, 0.2, 0.001, 0.3, 0.1, 0.02, 0.004, 0.002, 0.05, 0.001]
    smooth = kld_series(_kld_data(raw, StopRule(eps_kld=0.01, min_iter=4, v=0.9)), None)  # the default form
    hand = [raw[0]]
    for r in raw[1:]:
        hand.append(0.9 * hand[-1] + 0.1 * r)
    np.testing.assert_allclose(smooth.filtered, hand)
    assert smooth.stop_iteration is None  # the outliers 0.001 do not stop it
    rule = StopRule(eps_kld=0.01, min_iter=4, v=0.9, filter="literal")  # (5.15) as printed
    s = kld_series(_kld_data(raw, rule), None)
    hand = [raw[0]]
    for r in raw[1:]:
        hand.append(0.1 * hand[-1] + 0.9 * r)
    np.testing.assert_allclose(s.filtered, hand)
    # the first t >= min_iter with a filtered value below the threshold, by brute force
    expect = next(t for t in range(1, 11) if t >= 4 and hand[t - 1] < 0.01)
    assert s.stop_iteration == expect
    # and StopRule.check agrees at that iteration and not before
    assert rule.check(expect, 1, 0.0, hand[expect - 1]) is not None
    assert all(rule.check(t, 1, 0.0, hand[t - 1]) is None for t in range(1, expect))
    # an override threshold moves the marker
    assert kld_series(_kld_data(raw, rule), 1e-9).stop_iteration is None
    # without a real experiment the stop waits (StopRule.min_real), and so does the marker
    assert kld_series(_kld_data(raw, rule, first="sim"), None).stop_iteration is None
    assert all(rule.check(t, 0, 0.0, hand[t - 1]) is None for t in range(1, 11))


def test_kld_uses_stored_filtered_values_when_present():
    raw = [0.5, 0.2, 0.1]
    stored = [0.4, 0.05, 0.001]
    s = kld_series(_kld_data(raw, StopRule(eps_kld=0.01, min_iter=1), stored))
    assert s.filtered_from_storage and list(s.filtered) == stored and s.stop_iteration == 3


def test_penalty_values_match_formula_5_6():
    r = np.array([0.0, 3.0, 4.0])
    nu = penalty_values(r, 7.5, 6.0, 0.75, 4.0)
    np.testing.assert_allclose(nu, 7.5 / (1 + np.exp(-6.0 * (r - 3.0))))
    assert nu[1] == pytest.approx(3.75)  # half the magnitude at lambda * theta_max


@pytest.mark.parametrize("n_sim,n_real", [(0, 0), (1, 1)])
def test_report_on_tiny_studies(tmp_path, n_sim, n_real, capsys):
    path = tmp_path / "tiny.db"
    st = Study.create(path, {n: (0.0, 1.0) for n in NAMES}, {"sim": 1.0, "real": 3.0}, method="random")
    for i in range(n_sim):
        st.add_trial({NAMES[0]: 0.1 * i, NAMES[1]: 0.5}, "sim", 3.0)
    for i in range(n_real):
        st.add_trial({NAMES[0]: 0.2, NAMES[1]: 0.1 * i}, "real", 4.0, user_attrs={"fell": True})
    st.ask({NAMES[0]: 0.7, NAMES[1]: 0.7}, "real")  # in progress: asked, not told
    st.close()
    out = tmp_path / "rep"
    assert main(["report", str(path), "--out", str(out), "--resolution", "8", "--snapshots", "2"]) == 0
    text = capsys.readouterr().out
    assert "mostly empty" in text
    assert "<td>running</td>" in (out / "index.html").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["per_source"]["real"]["running"] == 1
    assert summary["real_falls"] == n_real
    for f in ("kld.png", "evaluations.png", "costs.png", "penalty.png", "index.html"):
        assert (out / f).stat().st_size > 0
    assert cumulative_counts(load_study_data(path).trials)["total"].size == n_sim + n_real


def test_report_bad_inputs_exit_2(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope.db"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "nope.db" in err and "does not exist" in err
    txt = tmp_path / "notes.txt"
    txt.write_text("hello")
    assert main(["report", str(txt), "--out", str(tmp_path / "o")]) == 2
    assert "not a study" in capsys.readouterr().err
    foreign = tmp_path / "foreign.db"
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE t (a)")
    con.commit()
    con.close()
    assert main(["report", str(foreign), "--out", str(tmp_path / "o")]) == 2
    assert "not an mfgait study" in capsys.readouterr().err
    assert main(["report", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "directory" in capsys.readouterr().err


def test_report_out_is_a_file_exit_2(study_path, tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    assert main(["report", str(study_path), "--out", str(f)]) == 2
    err = capsys.readouterr().err
    assert "not a folder" in err and "Traceback" not in err


def _scripted_mfes(monkeypatch):
    """Replace the study's proposal and recommendation by scripted stand-ins so that a real study database
    gets KLD values (raw dH decaying as 0.5 * 0.6^n) without running Entropy Search."""
    import mfgait.study.study as study_mod
    from mfgait.bo import Proposal

    def fake_propose(method, bounds, costs, spec, X, delta, y, rng, options=None):
        n = len(y)
        dh = 0.5 * 0.6**n
        src = "real" if n % 3 == 2 else "sim"
        x = rng.uniform(bounds[:, 0], bounds[:, 1])
        return Proposal(x=x, source=src, info={"acq": {"sim": dh, "real": dh / 3}, "dH": {"sim": dh, "real": dh},
                                               "dH_selected": dh})

    def fake_recommend(bounds, spec, X, delta, y, rng, **kw):
        real = delta == 1
        if not real.any():
            return {"x": list(np.mean(bounds, axis=1)), "mean": 20.0, "std": 3.0, "best_observed_x": None,
                    "best_observed_y": None}
        i = int(np.flatnonzero(real)[np.argmin(y[real])])
        return {"x": X[i].tolist(), "mean": float(y[i]), "std": 1.0, "best_observed_x": X[i].tolist(),
                "best_observed_y": float(y[i])}

    monkeypatch.setattr(study_mod, "propose", fake_propose)
    monkeypatch.setattr(study_mod, "recommend", fake_recommend)


def test_kld_stop_marker_equals_the_studys_stop(tmp_path, monkeypatch):
    _scripted_mfes(monkeypatch)
    path = tmp_path / "mfes.db"
    st = Study.create(path, {n: (0.0, 1.0) for n in NAMES}, {"sim": 1.0, "real": 3.0}, method="mfes",
                      model={"mean_sim": 20.0}, stop={"eps_kld": 0.01, "min_iter": 4, "v": 0.9, "max_iter": 80},
                      seed=5)
    while st.should_stop() is None:
        t = st.ask()
        st.tell(t, toy_cost(t.x, t.source))
    n_done = len(st.complete_trials())
    reason = st.stop_reason
    st.close()
    assert "KLD" in reason
    data = load_study_data(path)
    s = kld_series(data)
    assert s.filtered_from_storage
    assert s.stop_iteration == n_done  # the study stopped right after the trial where the marker is
    assert s.stop_trial_number == n_done - 1
    # the filtered values are the saturated filter (5.14, 5.15) of the raw ones
    hand = [s.raw[0]]
    for r in s.raw[1:]:
        hand.append(0.9 * hand[-1] + 0.1 * r)
    np.testing.assert_allclose(s.filtered, hand, rtol=1e-12)
    rep = build_report(data, tmp_path / "rep", snapshots=2, resolution=8, progress=lambda m: None)
    assert rep.summary["kld"]["stop_iteration"] == n_done
    assert rep.summary["stop_reason"] == reason
    _valid_png(tmp_path / "rep" / "kld.png")
    # the posterior snapshot after k trials shows the recommendation the study stored from k trials
    k = 3
    stored = next(t.info["recommendation"]["x"] for t in data.trials if t.info.get("n_history") == k)
    snap = posterior_snapshot(data, k, resolution=5)
    np.testing.assert_allclose(snap.recommendation, stored)


def test_report_on_a_4d_study_draws_query_pairs(tmp_path):
    names = ["ArmAngleY.P", "ArmAngleY.D", "FootAngleY.P", "FootAngleY.D"]
    path = tmp_path / "g4.db"
    st = Study.create(path, {n: (0.0, 2.0) for n in names}, {"sim": 1.0, "real": 3.0}, method="random")
    rng = np.random.default_rng(1)
    for k in range(6):
        x = rng.uniform(0, 2, 4)
        st.add_trial(dict(zip(names, x, strict=True)), "real" if k % 3 == 0 else "sim", float(np.sum(x**2)))
    st.close()
    rep = build_report(load_study_data(path), tmp_path / "rep", progress=lambda m: None)
    assert "queries" in rep.figures and "posterior_sequence" not in rep.figures
    w, h = _valid_png(rep.figures["queries"])
    assert w > 300 and h > 300
    assert rep.summary["complete_per_source"] == {"sim": 4, "real": 2}


def test_snapshot_uses_the_map_refit_when_the_spec_fits(tmp_path):
    from mfgait.bo.propose import fitted_spec

    path = tmp_path / "fit.db"
    st = Study.create(path, {n: (0.0, 1.0) for n in NAMES}, {"sim": 1.0, "real": 3.0}, method="random",
                      model={"fit": True, "mean_sim": 10.0})
    rng = np.random.default_rng(0)
    for k in range(8):
        x = rng.uniform(0, 1, 2)
        st.add_trial(dict(zip(NAMES, x, strict=True)), "real" if k % 2 else "sim", float(10 + 5 * x[0] ** 2 + k % 2))
    st.close()
    data = load_study_data(path)
    snap = posterior_snapshot(data, 8, resolution=4)
    X, delta, y = data.arrays()
    fitted = fitted_spec(data.spec, data.bounds, X, delta, y)
    assert fitted != data.spec  # the refit changed something
    G0, G1 = np.meshgrid(snap.g0, snap.g1)
    grid = np.column_stack([G0.ravel(), G1.ravel()])
    m_fit, _ = fitted.build_gp(data.bounds).fit(X, delta, y).predict(grid, np.ones(len(grid), dtype=int))
    np.testing.assert_allclose(snap.mean.ravel(), m_fit, rtol=1e-10)


def test_no_recommendation_now_is_none_not_an_older_stored_one():
    """After a real fall the study's models may accept no point: the recommendation is then none. An older
    stored one (from before the fall) is what the models no longer accept, and must not be shown or evaluated
    as the study's; only data without a recomputed recommendation fall back to the newest stored one."""
    from mfgait.report.build import study_recommendation

    stored = {"x": [0.4, 0.15], "mean": 0.05, "std": 0.01}
    trials = [TrialRecord(0, {"a": 0.4, "b": 0.15}, "sim", "complete", 1.0, {"recommendation": stored}),
              TrialRecord(1, {"a": 0.5, "b": 0.5}, "real", "complete", 2.0, {"recommendation": {"x": None}})]
    data = StudyData("x.db", ["a", "b"], np.array([[0, 1], [0, 1]], float), "mfes", ModelSpec(), StopRule(), None,
                     trials, {"sim": 1.0, "real": 3.0})
    assert study_recommendation(data)["x"] == stored["x"]  # hand-built data: the newest stored one
    data.extra["recommendation_now"] = {"x": None, "safe": False, "note": "no point with P_real(fall) <= 0.05 yet"}
    assert study_recommendation(data) is None
    data.extra["recommendation_now"] = {"x": [0.3, 0.3], "mean": 0.04}
    assert study_recommendation(data)["x"] == [0.3, 0.3]
