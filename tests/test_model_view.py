"""The views' models are the optimizer's: ``Study.model_at`` / ``Study.model_after`` against what each proposal
stored (its predicted cost and p_fall at the proposed point), on a small ``constraint`` study with the log-cost
GP and MAP-fitted hyperparameters; the history of a snapshot is what the proposal saw (a trial still running
when it was asked is not in it, a trial excluded later is)."""

from __future__ import annotations

import numpy as np
import pytest

from mfgait.bo.methods import Models, Problem
from mfgait.study import Study

NAMES = ["a", "b"]
FAST = {"n_candidates": 96, "n_representers": 16, "n_w": 8, "n_local": 1}


def cost(x, source: str) -> float:
    return float(0.05 + 0.3 * (x[0] - 0.4) ** 2 + 0.2 * (x[1] - 0.5) ** 2 + (0.01 if source == "sim" else 0.0))


def fell(x) -> bool:
    return bool(x[0] + x[1] > 1.4)


def tell(st: Study, t) -> None:
    f = fell(t.x)
    if t.source == "sim":
        st.tell(t, 1.0 if f else cost(t.x, "sim"), user_attrs={"falls": 3 if f else 0, "n_runs": 3})
    else:
        st.tell(t, 1.0 if f else cost(t.x, "real"), user_attrs={"fell": f})


PAIRS: list[tuple[int, int]] = []  # trials asked at once by constraint_study


def constraint_study(path, n: int = 12, parallel_at: int | None = None) -> Study:
    """A small MF-ES study with falls as a constraint; with ``parallel_at``, two trials are asked at once there
    (their numbers are appended to PAIRS)."""
    st = Study.create(path, {k: (0.0, 1.0) for k in NAMES}, {"sim": 1.0, "real": 3.0}, method="mfes", seed=1,
                      options={"falls": "constraint", "transform": "log", **FAST})
    for x in ([0.9, 0.9], [0.2, 0.3], [0.6, 0.5], [0.95, 0.7]):
        st.enqueue(dict(zip(NAMES, x, strict=True)), "sim")
    while len(st.complete_trials()) < n:
        if parallel_at is not None and len(st.complete_trials()) == parallel_at:
            t1, t2 = st.ask(new=True), st.ask(new=True)
            PAIRS.append((t1.number, t2.number))
            tell(st, t1)
            tell(st, t2)
            parallel_at = None
            continue
        tell(st, st.ask())
    return st


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    st = constraint_study(tmp_path_factory.mktemp("mv") / "c.db", parallel_at=7)
    yield st
    st.close()


def _proposed(st: Study):
    return [t for t in st.trials if t.origin == "proposed"]


def test_each_proposals_model_is_reproduced_exactly(study):
    props = _proposed(study)
    assert len(props) >= 6
    for t in props:
        view = study.model_at(t.number)
        assert view.hyperparameters == "proposal" and view.number == t.number
        assert len(view.y) == t.info["n_obs"] and len(view.falls) == t.info["fall_model"]["n"]
        x = np.array([t.params[n] for n in NAMES])
        for src in ("sim", "real"):
            assert view.cost(x, src)["mean"][0] == pytest.approx(t.info["predicted"][src][0], rel=1e-9, abs=1e-12)
            assert view.cost(x, src)["std"][0] == pytest.approx(t.info["predicted"][src][1], rel=1e-9, abs=1e-12)
        assert view.p_fall(x)[0] == pytest.approx(t.info["p_fall"], rel=1e-9, abs=1e-12)
        assert view.transform == "log" and view.p_fall_real == 0.05


def test_the_history_is_what_the_proposal_saw(study):
    # the second of two trials asked at once did not see the first (it was running), and both saw the same
    first, second = PAIRS[0]
    assert study.model_at(second).history == study.model_at(first).history
    assert first not in study.model_at(second).history and first in study.model_after(None).history
    # fallen trials are in the history (fall data) but not in the cost data
    view = study.model_after(None)
    fallen = [t.number for t in study.complete_trials() if fell(t.x)]
    assert fallen and set(fallen) <= set(view.history) and sorted(fallen) == view.fallen
    assert len(view.y) == len(view.history) - len(fallen)
    assert np.all(view.y < 1.0)  # no J_max-like placeholder among the costs


def test_a_trial_excluded_later_stays_in_earlier_snapshots(tmp_path):
    st = constraint_study(tmp_path / "x.db", n=8)
    last = _proposed(st)[-1]
    before = st.model_at(last.number)
    victim = next(n for n in before.history if n not in before.fallen)
    st.exclude(victim, "test: a cable was loose")
    again = st.model_at(last.number)
    assert victim in again.history
    x = np.array([last.params[n] for n in NAMES])
    assert again.cost(x)["mean"][0] == pytest.approx(last.info["predicted"]["real"][0], rel=1e-9)
    assert victim not in st.model_after(None).history
    st.close()


def test_after_n_trials_is_the_next_proposals_model(study):
    props = _proposed(study)
    for t in props[-3:]:
        n = len(study.model_at(t.number).history)
        view = study.model_after(n)
        if view.number is not None:
            assert view.number == t.number or len(study.model_at(view.number).history) == n
    # the present: the newest stored hyperparameters on all complete trials (what Study.recommend uses)
    now = study.model_after(None)
    assert now.history == [t.number for t in study.complete_trials()]
    X, delta, y, falls = study.model_data()
    spec = study.fitted_model()
    ref = Models(Problem(study.bounds, dict(study.sources), study.model, X, delta, y, np.random.default_rng(9),
                         falls, spec), study.model_options)
    P = np.random.default_rng(0).uniform(0, 1, (20, 2))
    np.testing.assert_allclose(now.cost(P)["mean"], ref.cost(P, 1.0)["mean"], rtol=1e-12)
    rec = study.recommend()
    assert now.cost(np.array(rec["x"]))["mean"][0] == pytest.approx(rec["mean"], rel=1e-9)
