import pytest

from mfgait.bo.stopping import StopRule, kld_filter, kld_filter_update


def test_kld_filter_default_weights_the_previous_value_by_v():
    raw = [1.0, 0.5, 0.2, 0.0, 0.3]
    v = 0.9
    expected = [1.0]  # (5.14), then KLD_t = v KLD_{t-1} + (1 - v) E[dH_t] (the thesis's stated intent)
    for r in raw[1:]:
        expected.append(v * expected[-1] + (1 - v) * r)
    assert kld_filter(raw, v) == pytest.approx(expected, rel=1e-15)
    assert kld_filter(raw, v) == pytest.approx([1.0, 0.95, 0.875, 0.7875, 0.73875], rel=1e-12)  # by hand
    assert kld_filter_update(None, 0.7, 0.5) == 0.7
    assert kld_filter_update(2.0, 0.0, 0.25) == pytest.approx(0.5)
    assert kld_filter_update(2.0, 0.0, 0.25, "literal") == pytest.approx(1.5)


def test_kld_filter_literal_form_is_5_15_as_printed():
    raw = [1.0, 0.5, 0.2, 0.0, 0.3]
    v = 0.9
    expected = [1.0]  # KLD_t = (1 - v) KLD_{t-1} + v E[dH_t]
    for r in raw[1:]:
        expected.append((1 - v) * expected[-1] + v * r)
    assert kld_filter(raw, v, "literal") == pytest.approx(expected, rel=1e-15)
    with pytest.raises(ValueError, match="form"):
        kld_filter_update(1.0, 1.0, 0.5, "median")
    with pytest.raises(ValueError, match="filter"):
        StopRule(filter="median")


def test_one_outlier_stops_the_literal_filter_but_not_the_smooth_one():
    rule = StopRule(eps_kld=0.01, min_iter=5)
    raw = [0.05, 0.04, 0.03, 0.035, 0.03, 0.0001, 0.03, 0.028]  # one outlier at t = 6
    lit = kld_filter(raw, 0.9, "literal")
    smooth = kld_filter(raw, 0.9, "smooth")
    assert lit[5] < 0.01 < smooth[5]
    assert rule.check(6, 1, 0.0, lit[5]) is not None and rule.check(6, 1, 0.0, smooth[5]) is None


def test_kld_filter_rejects_bad_velocity_and_nan():
    with pytest.raises(ValueError, match="velocity"):
        kld_filter_update(1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="finite"):
        kld_filter_update(1.0, float("nan"), 0.5)


def test_stop_rule_kld_after_min_iter_only():
    rule = StopRule(eps_kld=0.01, min_iter=5)
    assert rule.check(3, 1, 3.0, 0.001) is None  # below threshold, but too early
    reason = rule.check(5, 1, 5.0, 0.001)
    assert reason is not None and "KLD" in reason
    assert rule.check(50, 1, 50.0, 0.02) is None


def test_kld_stop_waits_for_a_real_experiment_in_a_study_with_a_real_source():
    """A two-source study that never ran the robot is not stopped by the KLD (min_real, default 1): its belief
    about the real optimum is the simulation's. A sim-only study and min_real = 0 stop as before; the hard
    budgets do not wait."""
    rule = StopRule(eps_kld=0.01, min_iter=5)
    assert rule.min_real == 1
    assert rule.check(60, 0, 60.0, 0.001) is None
    assert "KLD" in rule.check(60, 1, 62.0, 0.001)
    assert "KLD" in rule.check(60, 0, 60.0, 0.001, real_source=False)
    assert "KLD" in StopRule(eps_kld=0.01, min_iter=5, min_real=0).check(60, 0, 60.0, 0.001)
    assert "KLD" not in (StopRule(eps_kld=0.01, min_iter=5, min_real=3).check(60, 2, 64.0, 0.001) or "")
    assert "max_iter" in StopRule(eps_kld=0.01, max_iter=60).check(60, 0, 60.0, 0.001)
    with pytest.raises(ValueError, match="min_real"):
        StopRule(min_real=-1)


def test_stop_rule_budgets_and_their_reasons():
    rule = StopRule(max_iter=10, max_real=3, max_cost=20.0)
    assert rule.check(9, 2, 19.9, None) is None
    assert "max_iter" in rule.check(10, 0, 0.0, None)
    assert "max_real" in rule.check(4, 3, 9.0, None)
    assert "max_cost" in rule.check(4, 0, 20.0, None)


def test_stop_rule_validation():
    with pytest.raises(ValueError, match="eps_kld"):
        StopRule(eps_kld=-1)
    with pytest.raises(ValueError, match="max_real"):
        StopRule(max_real=-2)
    assert StopRule.from_dict(StopRule(eps_kld=0.01).to_dict()) == StopRule(eps_kld=0.01)
