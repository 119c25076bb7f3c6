"""Cost pieces of thesis Sec. 5.1 against their formulas: penalty (5.6), averaging (5.9/5.10), clip (5.11/5.12),
integral of |e_P| (5.7/5.8) and the one-code-path property (cost e_P == controller e_P)."""

import math

import numpy as np
import pytest

from mfgait.cost import (
    Penalty,
    average_trials,
    averaged_cost,
    clip_cost,
    feedback_integral,
    j_max,
    log_feedback,
    log_integral,
    penalty,
    plane_angle,
    proportional_feedback,
    resample_to_grid,
    trial_cost,
)
from mfgait.errors import ConfigError
from mfgait.gait.feedback import ExpectedAngles, FeedbackConfig, FusedFeedback, GainMatrix
from mfgait.gait.trial_log import TrialLog

FIG52 = dict(s=7.5, gamma=6.0, lam=0.75, theta_max=4.0)


def test_penalty_at_fig_5_2_parameters():
    # steepest point, value s/2, at ||theta|| = lambda * theta_max = 3
    assert penalty([3.0], **FIG52) == pytest.approx(3.75, abs=1e-12)
    assert penalty([3.0 / math.sqrt(2)] * 2, **FIG52) == pytest.approx(3.75, abs=1e-12)
    for r in (0.0, 1.0, 2.5, 3.5, 4.0, 6.0):
        want = 7.5 / (1.0 + math.exp(-6.0 * (r - 3.0)))
        assert penalty(np.array([0.0, r]), **FIG52) == pytest.approx(want, rel=1e-12)
    assert penalty([0.0], **FIG52) < 1e-6 and penalty([4.0], **FIG52) == pytest.approx(7.4815, abs=1e-4)
    # slope is maximal at ||theta|| = 3: numerical derivative s*gamma/4
    h = 1e-6
    d = (penalty([3.0 + h], **FIG52) - penalty([3.0 - h], **FIG52)) / (2 * h)
    assert d == pytest.approx(7.5 * 6.0 / 4.0, rel=1e-6)
    # theta_max as a vector: the midpoint is lambda * ||theta_max||
    assert penalty([3.75, 0.0], s=2.0, gamma=6.0, lam=0.75, theta_max=[4.0, 3.0]) == pytest.approx(1.0)
    batch = penalty(np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 5.0]]), **FIG52)
    assert batch == pytest.approx([penalty([0.0, 0.0]), 3.75, penalty([5.0])])
    assert Penalty()([3.0]) == pytest.approx(3.75)
    assert penalty([50.0]) == pytest.approx(7.5) and penalty([-50.0, 0.0]) == pytest.approx(7.5)  # no overflow


def test_penalty_validation():
    with pytest.raises(ConfigError, match="lam"):
        Penalty(lam=1.5)
    with pytest.raises(ConfigError, match="theta_max"):
        Penalty(theta_max=(4.0, -1.0))
    with pytest.raises(ConfigError, match="gamma"):
        Penalty(gamma=float("nan"))


def test_averaging_and_penalty_once():
    ints = [10.0, 12.0, 50.0]
    assert average_trials(ints) == pytest.approx(24.0)
    assert average_trials(ints, "median") == 12.0
    nu = penalty([2.0, 1.0])
    assert averaged_cost(ints, nu) == pytest.approx(24.0 + nu)  # (5.9): mean of integrals + nu once
    assert averaged_cost(ints, nu, "median") == pytest.approx(12.0 + nu)
    assert averaged_cost([7.0], nu) == pytest.approx(7.0 + nu)  # N = 1: the real cost (5.7)
    with pytest.raises(ValueError):
        average_trials([])
    with pytest.raises(ValueError):
        average_trials([1.0, float("nan")])
    with pytest.raises(ValueError):
        average_trials([1.0], "mode")


def test_clip():
    jm = j_max(53.35, 20.0)
    assert jm == pytest.approx(73.35)
    assert clip_cost(80.0, jm) == pytest.approx(73.35)
    assert clip_cost(10.0, jm) == 10.0
    assert clip_cost(float("inf"), jm) == pytest.approx(73.35)
    with pytest.raises(ValueError):
        clip_cost(float("nan"), jm)


def make_log(t, pitch, roll, exp_pitch=None, exp_roll=None, phase=None):
    z = np.zeros_like(t)
    return TrialLog(t=t, fused_pitch=pitch, fused_roll=roll, exp_pitch=z if exp_pitch is None else exp_pitch,
                    exp_roll=z if exp_roll is None else exp_roll, phase=phase)


def test_integral_of_known_signal():
    # identity pipeline (N = 1, no deadband, gain 1): int_0^1 |sin(2 pi t)| dt = 2/pi
    cfg = FeedbackConfig(p_filter_n=1, p_deadband_pitch=0.0, p_deadband_roll=0.0)
    t = np.arange(101) * 0.01
    log = make_log(t, np.sin(2 * np.pi * t), 0.5 * np.sin(2 * np.pi * t))
    j = log_integral(log, "sagittal", cfg)
    assert j == pytest.approx(0.01 * np.abs(np.sin(2 * np.pi * t)).sum(), rel=1e-12)
    assert j == pytest.approx(2 / np.pi, abs=1e-3)
    assert log_integral(log, "lateral", cfg) == pytest.approx(j / 2, rel=1e-12)
    # a constant deviation above the deadband: e_P = d - r after the mean filter fills
    cfg2 = FeedbackConfig(p_filter_n=10, p_deadband_pitch=0.02, p_gain_all_pitch=2.0)
    t = np.arange(1000) * 0.01
    log = make_log(t, np.full(t.size, 0.1), np.zeros(t.size), exp_pitch=np.full(t.size, 0.03))
    _, ep = log_feedback(log, "pitch", cfg2)
    assert ep == pytest.approx(2.0 * (0.07 - 0.02))
    assert log_integral(log, "Y", cfg2) == pytest.approx(0.01 * 1000 * 0.1)
    # window: only samples with 2 <= t <= 4 count (201 samples)
    assert log_integral(log, "alpha", cfg2, t_start=2.0, t_end=4.0) == pytest.approx(0.01 * 201 * 0.1)
    assert log_integral(log, "roll", cfg2) == 0.0


def test_cost_e_p_equals_controller_e_p():
    # one code path: the cost's e_P of a 100 Hz log is exactly the controller's P term
    rng = np.random.default_rng(0)
    n = 1300
    t = 0.01 * np.arange(1, n + 1)
    phase = np.angle(np.exp(1j * np.pi * 2.4 * t))
    ex = ExpectedAngles(0.01, 0.02, 0.1, 0.0, 0.04, -0.3)
    pitch = ex.pitch(phase) + 0.06 * np.sin(0.9 * t) + 0.01 * rng.normal(size=n)
    roll = ex.roll(phase) + 0.04 * np.sin(1.7 * t) + 0.01 * rng.normal(size=n)
    fb = FusedFeedback(FeedbackConfig(), GainMatrix(), ex)
    ctl = []
    for p, r, m in zip(pitch, roll, phase, strict=True):
        fb.update(float(p), float(r), float(m))
        ctl.append((fb.p_pitch, fb.p_roll, fb.exp_pitch, fb.exp_roll))
    ctl = np.array(ctl)
    log = make_log(t, pitch, roll, ctl[:, 2], ctl[:, 3], phase)
    for plane, col in (("sagittal", 0), ("lateral", 1)):
        tg, ep = log_feedback(log, plane)
        assert np.array_equal(tg, t)
        assert ep == pytest.approx(ctl[:, col], abs=1e-14)
        assert np.abs(ep).max() > 0.01
        assert log_integral(log, plane) == pytest.approx(0.01 * np.abs(ctl[:, col]).sum(), rel=1e-12)
    nu = penalty([1.0, 2.0])
    assert trial_cost(log, "sagittal", [1.0, 2.0], Penalty()) == pytest.approx(log_integral(log, "sagittal") + nu)
    assert trial_cost(log, "sagittal") == pytest.approx(log_integral(log, "sagittal"))


def test_resampling_any_rate():
    # the same smooth trial logged at 1 kHz, 100 Hz, 50 Hz and irregularly gives nearly the same cost
    def sig(t):
        return 0.08 * np.sin(2 * np.pi * 0.7 * t) + 0.03 * np.sin(2 * np.pi * 2.1 * t + 1)

    ref_t = np.arange(0, 10.0 + 1e-9, 0.01)
    ref = feedback_integral(ref_t, sig(ref_t), np.zeros_like(ref_t), "sagittal")
    assert ref > 0.1
    for t in (np.arange(0, 10.0 + 1e-9, 0.001), np.arange(0, 10.0 + 1e-9, 0.02),
              np.sort(np.concatenate([[0.0, 10.0], np.random.default_rng(1).uniform(0, 10, 3000)]))):
        j = feedback_integral(t, sig(t), np.zeros_like(t), "sagittal")
        assert j == pytest.approx(ref, rel=0.01)
    tg, v = resample_to_grid(np.array([0.0, 0.015, 0.04]), np.array([0.0, 1.5, 4.0]), dt=0.01)
    assert tg == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04]) and v == pytest.approx([0, 1, 2, 3, 4])
    tg, e = proportional_feedback(np.arange(5) * 0.01, np.ones(5), np.zeros(5), "pitch",
                                  FeedbackConfig(p_deadband_pitch=0.0))
    assert e == pytest.approx(np.ones(5))


def test_plane_names():
    assert plane_angle("sagittal") == "pitch" and plane_angle("lateral") == "roll"
    with pytest.raises(ConfigError, match="unknown plane 'frontal'"):
        plane_angle("frontal")
