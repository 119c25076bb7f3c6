"""mfgait export --optuna: a small learned study written to Optuna storage and read back with optuna."""

from __future__ import annotations

import io
import sqlite3

import pytest

from mfgait.cli import main
from mfgait.experiment.config import parse_config
from mfgait.experiment.learn import learn
from mfgait.study import Study

optuna = pytest.importorskip("optuna")

TOY = "mfgait.experiment.toy:toy_runner"


@pytest.fixture(scope="module")
def study_path(tmp_path_factory):
    """A real (toy-runner) MF-ES study: sim and proxy trials, falls, plus one failed, one abandoned and one
    pending trial so that every state is exported."""
    tmp = tmp_path_factory.mktemp("learned")
    cfg = parse_config({
        "experiment": {"name": "toy", "plane": "sagittal", "seed": 2},
        "parameters": {"FootAngleY.P": [0.0, 4.0], "FootAngleY.D": [0.0, 4.0]},
        "sim": {"trials": 2, "workers": 1, "runner": TOY, "world": {"fall_norm": 3.0}},
        "real": {"backend": "proxy", "world": {"fall_norm": 3.0}},
        "sources": {"sim": 1.0, "real": 5.0},
        "model": {"mu_sim": 30.0, "mu_eps": -10.0, "s_tot": 10.0, "kappa": 0.6},
        "stop": {"eps_kld": "none", "max_iter": 8, "max_real": 3},
    }, tmp / "toy.toml")
    path = tmp / "toy-mfes.db"
    st = Study.create(path, {"FootAngleY.P": (0.0, 4.0), "FootAngleY.D": (0.0, 4.0)}, dict(cfg.costs),
                      model=cfg.model_spec(), stop=cfg.stop_rule(), seed=2, name="toy",
                      options={"config": cfg.to_dict()})
    # a fall in both sources first (norm > 3), so 'fell' and 'falls' are exported
    st.enqueue({"FootAngleY.P": 3.5, "FootAngleY.D": 3.5}, "sim")
    st.enqueue({"FootAngleY.P": 3.8, "FootAngleY.D": 3.0}, "real")
    st.enqueue({"FootAngleY.P": 1.2, "FootAngleY.D": 0.4}, "real")  # and a real trial that walks
    st.close()
    learn(cfg, path, "mfes", out=io.StringIO())
    with Study.load(path) as st:
        t = st.ask({"FootAngleY.P": 0.5, "FootAngleY.D": 0.5}, "real")
        st.fail(t, "robot fell over the cable")
        t = st.ask({"FootAngleY.P": 0.7, "FootAngleY.D": 0.5}, "real")
        st.abandon(t, "operator gave up")
        st.ask({"FootAngleY.P": 0.9, "FootAngleY.D": 0.5}, "sim")  # left pending (running)
    return path


def _fell_out(t) -> bool:
    """Written out independently of the exporter: a real trial that fell, or a simulated one whose runs all
    fell, is exported as FAIL."""
    ua = t.user_attrs
    if t.source == "real":
        return bool(ua.get("fell"))
    return ua.get("falls") is not None and ua.get("n_runs") is not None and ua["falls"] >= ua["n_runs"]


def test_export_loads_in_optuna_with_the_same_trials(study_path, tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'out.db'}"
    assert main(["export", str(study_path), "--optuna", url]) == 0
    assert "toy-sim" in capsys.readouterr().out
    assert sorted(optuna.get_all_study_names(url)) == ["toy-real", "toy-sim"]
    with Study.load(study_path) as st:
        ours = st.trials
        bounds = dict(zip(st.param_names, st.bounds.tolist(), strict=True))
        stop_reason = st.stop_reason
    state = {"complete": "COMPLETE", "fail": "FAIL", "abandoned": "FAIL", "running": "RUNNING", "waiting": "WAITING",
             "excluded": "FAIL"}
    for src in ("sim", "real"):
        ost = optuna.load_study(study_name=f"toy-{src}", storage=url)
        assert ost.direction == optuna.study.StudyDirection.MINIMIZE
        assert ost.user_attrs["source"] == src and ost.user_attrs["stop_reason"] == stop_reason
        mine = [t for t in ours if t.source == src]
        theirs = ost.get_trials(deepcopy=False)
        assert len(theirs) == len(mine) > 2
        for ot, t in zip(theirs, mine, strict=True):  # Optuna keeps insertion order = mfgait order
            assert ot.user_attrs["mfgait_number"] == t.number and ot.user_attrs["source"] == src
            fell_out = t.state == "complete" and _fell_out(t)
            assert ot.state.name == ("FAIL" if fell_out else state[t.state]), t
            assert ot.params == t.params
            for name, (lo, hi) in bounds.items():
                d = ot.distributions[name]
                assert isinstance(d, optuna.distributions.FloatDistribution)
                assert (d.low, d.high, d.log) == (lo, hi, False)
            if fell_out:  # a fall is never Optuna's best: FAIL, with its clipped value kept aside
                assert ot.value is None and ot.user_attrs["mfgait_fail_as"] == "fell"
                assert ot.user_attrs["mfgait_value"] == t.value and ot.user_attrs["mfgait_state"] == "complete"
            elif t.state == "complete":
                assert ot.value == t.value and "mfgait_fail_as" not in ot.user_attrs
                fell = t.user_attrs.get("fell")
                if fell is not None:
                    assert ot.user_attrs["fell"] == fell
                if "falls" in t.user_attrs:
                    assert ot.user_attrs["falls"] == t.user_attrs["falls"]
            else:
                assert ot.value is None
            if t.reason:
                assert ot.user_attrs["reason"] == t.reason
        completes = [t for t in mine if t.state == "complete" and not _fell_out(t)]
        assert completes, src
        best = min(completes, key=lambda t: t.value)
        assert ost.best_value == best.value and ost.best_trial.user_attrs["mfgait_number"] == best.number
    real = optuna.load_study(study_name="toy-real", storage=url).get_trials(deepcopy=False)
    assert any(t.user_attrs.get("fell") is True for t in real)
    assert any(t.user_attrs.get("fell") is False and t.state.name == "COMPLETE" for t in real)
    assert any(t.user_attrs.get("mfgait_state") == "abandoned" for t in real)
    sim = optuna.load_study(study_name="toy-sim", storage=url).get_trials(deepcopy=False)
    assert any(t.user_attrs.get("falls", 0) > 0 for t in sim)
    assert sim[-1].state == optuna.trial.TrialState.RUNNING
    # Optuna's own analysis runs on it (what optuna-dashboard and optuna.visualization call)
    imp = optuna.importance.get_param_importances(optuna.load_study(study_name="toy-sim", storage=url))
    assert set(imp) == set(bounds)


def test_existing_study_name_is_refused_and_nothing_written(study_path, tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'out.db'}"
    assert main(["export", str(study_path), "--optuna", url]) == 0
    n_before = len(optuna.load_study(study_name="toy-sim", storage=url).trials)
    capsys.readouterr()
    assert main(["export", str(study_path), "--optuna", url]) == 2
    err = capsys.readouterr().err
    assert "mfgait export: error:" in err and "already has a study named 'toy-sim'" in err and "--replace" in err
    assert len(optuna.load_study(study_name="toy-sim", storage=url).trials) == n_before
    # --replace overwrites them (one copy, not two)
    assert main(["export", str(study_path), "--optuna", url, "--replace"]) == 0
    assert len(optuna.load_study(study_name="toy-sim", storage=url).trials) == n_before
    assert sorted(optuna.get_all_study_names(url)) == ["toy-real", "toy-sim"]
    # another prefix goes into the same storage
    assert main(["export", str(study_path), "--optuna", url, "--name", "again"]) == 0
    assert {"again-sim", "again-real"} <= set(optuna.get_all_study_names(url))


@pytest.mark.parametrize("url, words", [
    ("out.db", "is not a storage URL"),
    ("foo://bar", "cannot open this storage"),
    ("sqlite:///{tmp}/no/such/dir/out.db", "does not exist"),
])
def test_bad_urls_give_clear_errors(study_path, tmp_path, capsys, url, words):
    url = url.replace("{tmp}", str(tmp_path))
    assert main(["export", str(study_path), "--optuna", url]) == 2
    err = capsys.readouterr().err
    assert f"mfgait export: error: --optuna {url!r}" in err and words in err
    assert "Traceback" not in err


def test_export_into_the_study_file_itself_is_refused(study_path, capsys):
    before = sqlite3.connect(study_path).execute("SELECT name FROM sqlite_master").fetchall()
    assert main(["export", str(study_path), "--optuna", f"sqlite:///{study_path}"]) == 2
    assert "points at the mfgait study" in capsys.readouterr().err
    assert sqlite3.connect(study_path).execute("SELECT name FROM sqlite_master").fetchall() == before


def test_missing_study_file(tmp_path, capsys):
    assert main(["export", str(tmp_path / "none.db"), "--optuna", f"sqlite:///{tmp_path / 'o.db'}"]) == 2
    assert "mfgait export: error:" in capsys.readouterr().err


def test_excluded_trials_export_as_fail_with_their_reason(study_path, tmp_path, capsys):
    """mfgait trials --exclude, then export: the excluded trial is FAIL with its reason and its value kept."""
    import shutil

    db = tmp_path / "x.db"
    shutil.copy(study_path, db)
    with Study.load(db) as st:
        sim_n = next(t.number for t in st.trials if t.state == "complete" and t.source == "sim"
                     and not t.user_attrs.get("falls"))
        real_n = next(t.number for t in st.trials if t.state == "complete" and t.source == "real"
                      and not t.user_attrs.get("fell"))
    for n in (sim_n, real_n):
        assert main(["trials", str(db), "--exclude", str(n), "--why", f"cable caught in trial {n}"]) == 0
    capsys.readouterr()
    url = f"sqlite:///{tmp_path / 'out.db'}"
    assert main(["export", str(db), "--optuna", url]) == 0
    with Study.load(db) as st:
        ours = {t.number: t for t in st.trials}
    for src, n in (("sim", sim_n), ("real", real_n)):
        ost = optuna.load_study(study_name=f"toy-{src}", storage=url)
        assert ost.user_attrs["mfgait_export"] == "complete"
        (ot,) = [t for t in ost.trials if t.user_attrs["mfgait_number"] == n]
        assert ot.state == optuna.trial.TrialState.FAIL and ot.value is None
        assert ot.user_attrs["mfgait_state"] == "excluded" and ot.user_attrs["mfgait_fail_as"] == "excluded"
        assert ot.user_attrs["reason"] == f"cable caught in trial {n}"
        assert ot.user_attrs["mfgait_value"] == ours[n].value
        best = [t for t in ost.trials if t.state == optuna.trial.TrialState.COMPLETE]
        if best:
            assert ost.best_trial.user_attrs["mfgait_number"] != n
        else:  # the one walked real trial is excluded: Optuna has no best trial, not a fall
            with pytest.raises(ValueError):
                ost.best_trial  # noqa: B018 - the property raises
        assert len(ost.trials) == sum(1 for t in ours.values() if t.source == src)


def test_a_failure_mid_export_leaves_nothing_and_a_retry_works(study_path, tmp_path, capsys, monkeypatch):
    url = f"sqlite:///{tmp_path / 'out.db'}"
    real_add = optuna.Study.add_trial
    calls = {"n": 0}

    def failing_add(self, trial):
        calls["n"] += 1
        if calls["n"] == 5:  # the first study written, the second part-way
            raise RuntimeError("disk I/O error (injected)")
        return real_add(self, trial)

    monkeypatch.setattr(optuna.Study, "add_trial", failing_add)
    assert main(["export", str(study_path), "--optuna", url]) == 2
    err = capsys.readouterr().err
    assert "mfgait export: error:" in err and "injected" in err and "nothing was left in it" in err
    assert "Traceback" not in err
    assert calls["n"] == 5 and optuna.get_all_study_names(url) == []
    monkeypatch.setattr(optuna.Study, "add_trial", real_add)
    assert main(["export", str(study_path), "--optuna", url]) == 0
    assert sorted(optuna.get_all_study_names(url)) == ["toy-real", "toy-sim"]
    with Study.load(study_path) as st:
        n_real = sum(1 for t in st.trials if t.source == "real")
    assert len(optuna.load_study(study_name="toy-real", storage=url).trials) == n_real


def test_an_interrupted_export_leaves_nothing(study_path, tmp_path, monkeypatch):
    from mfgait.export.optuna import export_optuna

    url = f"sqlite:///{tmp_path / 'out.db'}"
    real_add = optuna.Study.add_trial

    def interrupted(self, trial):
        if len(self.trials) == 2:
            raise KeyboardInterrupt
        return real_add(self, trial)

    monkeypatch.setattr(optuna.Study, "add_trial", interrupted)
    with Study.load(study_path) as st, pytest.raises(KeyboardInterrupt):
        export_optuna(st, url)
    assert optuna.get_all_study_names(url) == []
