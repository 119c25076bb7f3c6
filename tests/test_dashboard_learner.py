"""A dashboard beside a running learner does not redo the learner's work: the present model view takes the fits
and the recommendation that the proposal from the same history stored (mfgait.study.model_view.fall_spec_of,
mfgait.dashboard.model), and a dashboard started by ``mfgait learn --dashboard`` first waits for that proposal
instead of computing them itself (``ModelCache(learner_grace=...)``)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from mfgait.bo import fall_fitting
from mfgait.study import Study

try:
    from mfgait.dashboard import model
except ImportError as exc:  # the [dashboard] extra is optional, but CI installs it
    if os.environ.get("CI"):
        raise
    pytest.skip(f"the dashboard stack is not installed ({exc})", allow_module_level=True)

NAMES = ["a", "b"]
FAST = {"n_candidates": 96, "n_representers": 16, "n_w": 8, "n_local": 1}


def _tell(st: Study, t) -> None:
    x = t.x
    f = bool(x[0] + x[1] > 1.4)
    c = float(0.05 + 0.3 * (x[0] - 0.4) ** 2 + 0.2 * (x[1] - 0.5) ** 2)
    if t.source == "sim":
        st.tell(t, 1.0 if f else c + 0.01, user_attrs={"falls": 3 if f else 0, "n_runs": 3})
    else:
        st.tell(t, 1.0 if f else c, user_attrs={"fell": f})


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    """A small MF-ES study with the fall constraint and the fitted error latent (learn's default), with real
    trials among its complete ones, whose newest trial is open: asked, not told."""
    path = tmp_path_factory.mktemp("learner") / "s.db"
    with Study.create(path, {k: (0.0, 1.0) for k in NAMES}, {"sim": 1.0, "real": 3.0}, method="mfes", seed=1,
                      options={"falls": "constraint", "transform": "log", "fall_model": {"fit_err": True},
                               **FAST}) as st:
        for x, src in (([0.9, 0.9], "sim"), ([0.2, 0.3], "sim"), ([0.6, 0.5], "real"), ([0.3, 0.6], "real")):
            st.enqueue(dict(zip(NAMES, x, strict=True)), src)
        while len(st.complete_trials()) < 9:
            _tell(st, st.ask())
        st.ask()
    return path


def _no_refits(monkeypatch):
    def refit(*a, **k):
        raise AssertionError("the error latent was fitted again")

    def recommend(self):
        raise AssertionError("the recommendation was computed again")

    monkeypatch.setattr(fall_fitting, "fit_error_latent", refit)
    monkeypatch.setattr(Study, "recommend", recommend)


def test_the_present_view_is_the_open_proposals_model_without_refitting(db, monkeypatch):
    with Study.load(db) as s:
        t = s.trials[-1]
        assert t.state in ("running", "waiting") and t.info["fall_model"]["error_fit"]["n_real"] >= 2
        _no_refits(monkeypatch)
        view = s.model_after(None)
        assert view.hyperparameters == "proposal" and view.number == t.number
        x = np.array([t.params[n] for n in NAMES])
        assert view.p_fall(x)[0] == pytest.approx(t.info["p_fall"], rel=1e-9, abs=1e-12)
        assert view.cost(x)["mean"][0] == pytest.approx(t.info["predicted"]["real"][0], rel=1e-9)
        doc, _ = model.model_view(s)
        assert doc["kind"] == "grid" and doc["recommendation"] == t.info["recommendation"]


def test_without_an_open_proposal_the_view_takes_the_newest_stored_fall_fit(db, tmp_path, monkeypatch):
    path = tmp_path / "told.db"
    path.write_bytes(db.read_bytes())
    with Study.load(path) as s:
        last = s.trials[-1]
        _tell(s, last)
        monkeypatch.setattr(fall_fitting, "fit_error_latent", lambda *a, **k: (_ for _ in ()).throw(
            AssertionError("the error latent was fitted again")))
        view = s.model_after(None)
        assert view.hyperparameters == "previous proposal" and last.number in view.history
        fit = last.info["fall_model"]["error_fit"]
        spec = view.models.safety.fall_gp.spec
        assert spec.std_err == fit["std_err"] and list(spec.lengthscales_err) == fit["lengthscales_err"]


def _told_copy(db, tmp_path, name):
    path = tmp_path / name
    path.write_bytes(db.read_bytes())
    with Study.load(path) as s:
        _tell(s, s.trials[-1])
    return path


_LEARNER = """
import sys, time
from mfgait.study import Study
time.sleep(1.0)
with Study.load(sys.argv[1]) as s:
    print(s.ask().number)
"""


def test_a_learners_dashboard_waits_for_the_proposal_instead_of_computing_it(db, tmp_path, monkeypatch):
    path = _told_copy(db, tmp_path, "live.db")
    cache = model.ModelCache(wait=300.0, learner_grace=300.0)
    with Study.load(path) as s:
        key = model.history_key(s)
    # the learner's next proposal, from another process a moment after the dashboard's build has started
    learner = subprocess.Popen([sys.executable, "-c", _LEARNER, str(path)], stdout=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    _no_refits(monkeypatch)  # in this process: the dashboard's build
    doc, view = cache.get_for(key, lambda: Study.load(path))
    out, _ = learner.communicate(timeout=300)
    assert learner.returncode == 0
    number = int(out.split()[-1])
    assert doc["kind"] == "grid", doc.get("reason")
    assert view.hyperparameters == "proposal" and view.number == number
    with Study.load(path) as s:
        assert doc["recommendation"] == s.trial(number).info["recommendation"]


def test_a_dashboard_without_a_learner_computes_the_present_itself(db, tmp_path, monkeypatch):
    path = _told_copy(db, tmp_path, "alone.db")
    calls = {"n": 0}
    real = Study.recommend

    def counted(self):
        calls["n"] += 1
        return real(self)

    monkeypatch.setattr(Study, "recommend", counted)
    cache = model.ModelCache(wait=120.0)
    with Study.load(path) as s:
        key = model.history_key(s)
    t0 = time.monotonic()
    doc, view = cache.get_for(key, lambda: Study.load(path))
    assert doc["kind"] == "grid" and view.hyperparameters == "previous proposal" and calls["n"] == 1
    assert time.monotonic() - t0 < 60
