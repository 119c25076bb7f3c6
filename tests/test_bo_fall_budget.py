"""The fall budget's rule (mfgait.bo.fall_budget) against its explicit formulas, and what it promises: a
study that spends it as allowed expects at most the budget in falls (plus the "nearly certain" tail)."""

from __future__ import annotations

import numpy as np
import pytest

from mfgait.bo.fall_budget import certain, even_share, reference, risk_limit, spent, state
from mfgait.bo.fall_calibration import check


def test_spent_is_the_predictions_while_the_model_is_calibrated():
    p = np.array([0.02, 0.03, 0.05, 0.01])
    s, surprise = spent(p, [False, False, True, False])  # one fall where 0.11 were expected: P = 0.107
    assert not check(p, [False, False, True, False]).under_predicts
    assert s == pytest.approx(0.11) and surprise == 0.0


def test_spent_adds_the_surprise_when_the_model_under_predicts():
    p = np.full(10, 0.01)
    fell = np.zeros(10, bool)
    fell[[3, 7]] = True  # 2 falls where 0.1 were expected: P(X >= 2) = 0.0043
    assert check(p, fell).under_predicts
    s, surprise = spent(p, fell)
    assert surprise == pytest.approx(2 - 0.1)
    assert s == pytest.approx(2.0)  # the observed falls replace the expectation


def test_state_even_share_and_certain_level():
    st = state(0.5, [0.02, 0.03], [False, False], left=18, horizon=20)
    assert st.spent == pytest.approx(0.05) and st.remaining == pytest.approx(0.45)
    assert st.share == pytest.approx(0.45 / 18) == even_share(0.45, 18)
    assert st.p_certain == pytest.approx(0.1 * 0.5 / 20) == certain(0.5, 20)
    assert not st.exhausted
    # no stop rule on real trials: the default horizon of 20
    assert state(0.5, [0.1] * 5, [False] * 5, left=None, horizon=None).left == 15
    with pytest.raises(ValueError, match="fall budget must be > 0"):
        state(0.0, [], [], 10, 10)


def test_risk_limit_formula():
    st = state(0.5, [], [], left=20, horizon=20)  # a = 0.025
    info = np.array([1.0, 2.0, 4.0, 0.5, 3.0])
    p = np.array([0.02, 0.024, 0.2, 0.001, 0.03])
    ref = reference(st, info, p)
    assert ref == 2.0  # the best gain among p <= 0.025
    rho = risk_limit(st, info, ref)
    np.testing.assert_allclose(rho, 0.025 * info / 2.0)
    # the cap and what is left bound it
    np.testing.assert_allclose(risk_limit(st, info, ref, cap=0.04), np.minimum(0.04, 0.025 * info / 2.0))
    st2 = state(0.5, [0.2, 0.2], [False, False], left=1, horizon=3)  # 0.1 left, a = 0.1
    assert risk_limit(st2, np.array([10.0]), 1.0)[0] == pytest.approx(0.1)
    # no candidate within the even share: rho = a
    np.testing.assert_allclose(risk_limit(st, info, reference(st, info, np.ones(5))), 0.025)


def test_exhausted_budget_allows_only_nearly_certain_trials():
    st = state(0.5, [0.1] * 5, [False] * 5, left=5, horizon=10)
    assert st.exhausted and st.share == st.p_certain == pytest.approx(0.005)
    assert reference(st, [1.0], [0.0]) is None
    np.testing.assert_allclose(risk_limit(st, np.array([5.0, 1.0]), None), 0.005)


def test_a_study_that_spends_as_allowed_expects_at_most_the_budget():
    """Monte Carlo over random studies: each real trial takes the largest risk its limit allows at a
    candidate with random information; the predicted falls add up to at most B + the certain tail."""
    rng = np.random.default_rng(0)
    B, T = 0.5, 20
    for _ in range(200):
        ps, fell = [], []
        for t in range(T):
            st = state(B, ps, fell, left=T - t, horizon=T)
            info = rng.gamma(2.0, size=64)
            p = rng.uniform(0, 0.2, size=64)
            rho = risk_limit(st, info, reference(st, info, p), cap=0.05)
            ok = p <= rho
            if not ok.any():
                continue
            i = np.flatnonzero(ok)[np.argmax(info[ok])]
            ps.append(float(p[i]))
            fell.append(bool(rng.random() < p[i]))
        assert sum(ps) <= B + T * certain(B, T) + 1e-12


def test_toy_study_spends_its_budget_as_stated_and_shows_it(tmp_path):
    """tests/test_experiment_falls.py's toy study (sim falls beyond |theta| > 3.2, the 'robot' beyond 3.0)
    with ``[safety] fall_budget`` and the error-latent fit: every real proposal stores the budget's state
    before it, its P(fall) is within the budget's risk limit, the stored spent budget is the sum of the
    earlier real trials' predictions, the predicted falls add up to at most the budget, and the progress
    line and the summary show it."""
    import io

    from mfgait.study import Study
    from toy_fall_study import learn_toy_fall_study

    out = io.StringIO()
    learn_toy_fall_study(tmp_path, max_real=8, safety={"fall_budget": 0.2, "fit_fall_error": True}, out=out)
    text = out.getvalue()
    s = Study.load(tmp_path / "toy.db")
    assert s.options["fall_budget"] == 0.2 and s.options["real_teach"] is True
    done = s.complete_trials()
    real = [t for t in done if t.source == "real" and t.origin == "proposed"]
    assert real
    p_before = []
    for t in real:
        fb = t.info["fall_budget"]
        assert fb["budget"] == 0.2
        assert fb["spent"] == pytest.approx(sum(p_before))
        assert t.info["p_fall"] <= max(fb["remaining"], fb["p_certain"]) + 1e-12
        assert "real_why" in t.info and "error_fit" in t.info["fall_model"]
        p_before.append(t.info["p_fall"])
    assert sum(p_before) <= 0.2 + 8 * certain(0.2, 8) + 1e-12
    assert "fall budget of 0.2 expected real falls" in text
    assert "budget " in text and "spent, " in text
    assert "fall budget: " in text.split("stopped:")[-1]
    st = s.fall_budget()
    assert st is not None and st.spent == pytest.approx(sum(p_before))
    n_real = sum(1 for t in done if t.source == "real")
    assert st.left == 8 - n_real and st.share == pytest.approx(st.remaining / max(1, st.left)) or st.exhausted
    # the dashboard's model document and the report's summary table carry it
    from mfgait.dashboard.model import model_view
    from mfgait.report.html import _summary_rows

    doc, _ = model_view(s)
    assert doc["fall_budget"]["spent"] == pytest.approx(st.spent)
    rows = "".join(_summary_rows(s.param_names, {"fall_budget": st.to_dict()}))
    assert "fall budget" in rows and f"{st.spent:.2g}"[:3] in rows


def test_real_only_es_never_proposes_a_trial_its_budget_does_not_cover(tmp_path):
    """Real-only ES has no simulation to fall back on. Under a fall budget its real trials stay within what the
    budget still covers (the sum of their predicted P_real(fall) at most the budget plus the certain tail), and
    when no candidate is covered the study stops with that reason instead of proposing one (it used to take the
    least risky candidate, at any risk)."""
    import io

    from mfgait.study import Study
    from toy_fall_study import learn_toy_fall_study

    out = io.StringIO()
    learn_toy_fall_study(tmp_path, max_real=30, safety={"fall_budget": 0.5}, out=out, method="es", real_fall_norm=4.5)
    s = Study.load(tmp_path / "toy.db")
    real = [t for t in s.complete_trials() if t.source == "real" and t.origin == "proposed"]
    p = [float(t.info["p_fall"]) for t in real]
    for t in real[1:]:  # the first one is the uniform first point of an empty history
        fb = t.info["fall_budget"]
        assert t.info["p_fall"] <= max(fb["remaining"], fb["p_certain"]) + 1e-12, t.info["real_reason"]
    assert len(real) >= 3 and sum(p[1:]) <= 0.5 + 30 * certain(0.5, 30) + 1e-12
    assert len(real) < 30 and s.stop_reason.startswith("the fall budget allows no real trial"), s.stop_reason
    assert "stopped: the fall budget allows no real trial" in out.getvalue()
