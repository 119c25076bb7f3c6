"""Fused Feedback pipeline, gain matrix and actions against the formulas of thesis Ch. 3 / notes Sec. 3."""

import math

import numpy as np
import pytest

from mfgait.errors import ConfigError
from mfgait.gait.feedback import (
    ACTIONS,
    BIAS_NAMES,
    E_LABELS,
    GAIN_NAMES,
    ExpectedAngles,
    FeedbackActions,
    FeedbackConfig,
    FusedFeedback,
    GainMatrix,
    feedback_offline,
    fit_sinusoid,
    parse_gain_name,
)


def sd(x, r):
    return math.copysign(x * x / (4 * r), x) if abs(x) < 2 * r else x - math.copysign(r, x)


def walk_signals(n=1500, seed=0):
    rng = np.random.default_rng(seed)
    dt = 0.01
    t = np.arange(n) * dt
    phase = np.angle(np.exp(1j * (math.pi * 2.0 * t)))  # 2 steps/s -> mu advances pi*f*dt
    pitch = 0.02 + 0.03 * np.sin(2 * phase) + 0.04 * np.sin(0.7 * t) + 0.005 * rng.normal(size=n)
    roll = 0.05 * np.sin(phase - 0.4) + 0.03 * np.sin(1.3 * t + 1) + 0.005 * rng.normal(size=n)
    return t, phase, pitch, roll


def test_names_and_ordering():
    assert len(GAIN_NAMES) == 30 and len(set(GAIN_NAMES)) == 30
    assert E_LABELS == ("P_pitch", "P_roll", "I_pitch", "I_roll", "D_pitch", "D_roll")
    assert parse_gain_name("FootAngleY.P") == (3, 1, 0)
    assert parse_gain_name("FootAngleCtsX.I") == (2, 0, 1)
    assert parse_gain_name("ComShiftX.D") == (4, 0, 2)
    with pytest.raises(ConfigError, match=r"unknown gain name 'Foo\.P'; known: ArmAngleX\.P, ") as ei:
        parse_gain_name("Foo.P")
    assert "ComShiftY.D" in str(ei.value)
    for bad in ("FootAngleZ.P", "footangley.p", "FootAngleY.Q", "FootAngleY", "ArmAngleY.P "):
        with pytest.raises(ConfigError):
            parse_gain_name(bad)
    with pytest.raises(ConfigError, match="cfg.toml: unknown gain name"):
        GainMatrix.from_dict({"Bar.D": 1.0}, source="cfg.toml")
    with pytest.raises(ConfigError, match="finite number"):
        GainMatrix.from_dict({"ArmAngleY.P": float("nan")})
    with pytest.raises(ConfigError, match="finite number"):
        GainMatrix.from_dict({"ArmAngleY.P": "abc"})
    with pytest.raises(ConfigError, match="unknown bias name"):
        GainMatrix.from_dict(bias={"ArmAngleY.P": 0.1})
    with pytest.raises(ConfigError, match="unknown action"):
        GainMatrix.from_dict(enabled={"Arm": True})


def test_config_validation():
    FeedbackConfig()
    with pytest.raises(ConfigError, match="p_filter_n"):
        FeedbackConfig(p_filter_n=0)
    with pytest.raises(ConfigError, match="i_half_life"):
        FeedbackConfig(i_half_life=0.0)
    with pytest.raises(ConfigError, match="x.toml: unknown feedback key 'p_filter'"):
        FeedbackConfig.from_dict({"p_filter": 3}, source="x.toml")
    with pytest.raises(ConfigError, match=r"x.toml: feedback.p_deadband_pitch must be >= 0, got -1"):
        FeedbackConfig.from_dict({"p_deadband_pitch": -1}, source="x.toml")
    c = FeedbackConfig.from_dict({"p_filter_n": 5, "dt": 0.005})
    assert c.p_filter_n == 5 and c.dt == 0.005 and c.d_filter_n == FeedbackConfig().d_filter_n
    assert FeedbackConfig.from_dict(c.to_dict()) == c


def test_fit_sinusoid_recovers_constants():
    rng = np.random.default_rng(3)
    mu = rng.uniform(-math.pi, math.pi, 2000)
    y = 0.01 + 0.0485 * np.sin(mu + 0.5)
    off, mag, ph = fit_sinusoid(mu, y)
    assert (off, mag, ph) == pytest.approx((0.01, 0.0485, -0.5), abs=1e-12)
    ex = ExpectedAngles.fit(mu, y + 0.001 * rng.normal(size=mu.size), 0.02 * np.sin(mu - 2.0))
    assert (ex.pitch_offset, ex.pitch_mag, ex.pitch_phase) == pytest.approx((0.01, 0.0485, -0.5), abs=2e-3)
    assert (ex.roll_offset, ex.roll_mag, ex.roll_phase) == pytest.approx((0.0, 0.02, 2.0), abs=1e-10)
    assert ex.pitch(0.3) == pytest.approx(ex.pitch_offset + ex.pitch_mag * math.sin(0.3 - ex.pitch_phase))
    assert ex.roll(np.array([0.3]))[0] == pytest.approx(ex.roll(0.3))
    with pytest.raises(ValueError):
        fit_sinusoid([0.0, 0.0, 0.0], [1.0, 2.0, 3.0])


def test_pipeline_terms_match_formulas():
    t, phase, pitch, roll = walk_signals()
    cfg = FeedbackConfig(p_deadband_pitch=0.01, p_deadband_roll=0.015, p_gain_all_pitch=1.3, p_gain_all_roll=0.7,
                         d_deadband_pitch=0.05, d_deadband_roll=0.03, d_gain_all_pitch=0.2, d_gain_all_roll=0.5,
                         i_filter_n=3, i_gain_all_pitch=2.0, i_gain_all_roll=1.5, i_half_life=1.0)
    ex = ExpectedAngles(0.02, 0.01, 0.3, 0.0, 0.05, 0.4)
    fb = FusedFeedback(cfg, GainMatrix.from_dict({"FootAngleCtsY.I": 1.0, "FootAngleCtsX.I": 1.0}), ex)
    E = np.array([(fb.update(float(p), float(r), float(m)), fb.e)[1] for p, r, m in zip(pitch, roll, phase,
                                                                                     strict=True)])
    dp = pitch - (ex.pitch_offset + ex.pitch_mag * np.sin(phase - ex.pitch_phase))
    dr = roll - (ex.roll_offset + ex.roll_mag * np.sin(phase - ex.roll_phase))
    a = 0.5 ** (cfg.dt / cfg.i_half_life)
    for col_p, col_i, col_d, d, r, g, rd, gd, gi in (
        (0, 2, 4, dp, 0.01, 1.3, 0.05, 0.2, 2.0),
        (1, 3, 5, dr, 0.015, 0.7, 0.03, 0.5, 1.5),
    ):
        acc, accs = 0.0, []
        for k in range(d.size):
            w = d[max(0, k - 9) : k + 1]
            assert E[k, col_p] == pytest.approx(g * sd(w.mean(), r), abs=1e-12)
            s = max(0, k - 34)
            slope = np.polyfit(t[s : k + 1], d[s : k + 1], 1)[0] if k > 0 else 0.0
            assert E[k, col_d] == pytest.approx(gd * sd(slope, rd), abs=1e-8)
            acc = d[k] + a * acc
            accs.append(acc)
            assert E[k, col_i] == pytest.approx(1e-3 * gi * np.mean(accs[max(0, k - 2) :]), abs=1e-12)
    assert np.abs(E).max() > 0.01  # the signals really excite the pipeline
    # offline version: identical
    off = feedback_offline(pitch, roll, phase, cfg, ex, i_used=(True, True))
    assert off == pytest.approx(E, abs=1e-10)
    off2 = feedback_offline(pitch, roll, None, cfg, exp_pitch=pitch - dp, exp_roll=roll - dr)
    assert off2 == pytest.approx(E, abs=1e-10)


def test_integrator_gating_follows_gain_usage():
    t, phase, pitch, roll = walk_signals(n=600)
    cfg = FeedbackConfig(i_time_to_freeze=0.1, i_time_to_decay=2.0)
    fb = FusedFeedback(cfg, GainMatrix(), ExpectedAngles())  # no I gain anywhere: the integrator freezes
    for p, r, m in zip(pitch, roll, phase, strict=True):
        fb.update(float(p), float(r), float(m))
    frozen = fb.i_pitch
    off = feedback_offline(pitch, roll, phase, cfg, ExpectedAngles(), i_used=(False, False))
    assert off[-1, 2] == pytest.approx(frozen, abs=1e-12)
    # only the first 10 ticks (u <= 0.1 s) integrate, then hold until 2 s, then decay
    acc = 0.0
    a = 0.5 ** (0.01 / cfg.i_half_life)
    for k in range(10):
        acc = pitch[k] + a * acc
    assert off[199, 2] == pytest.approx(1e-3 * acc, abs=1e-12)
    assert frozen == pytest.approx(1e-3 * acc * a ** (600 - 200), rel=1e-9)
    g = GainMatrix.from_dict({"ComShiftX.I": 0.5})
    assert g.i_used() == (False, True)
    g.enabled[ACTIONS.index("ComShift")] = False
    assert g.i_used() == (False, False)


def test_actions_formula_enable_and_bias():
    rng = np.random.default_rng(9)
    gains = {name: float(rng.normal()) for name in GAIN_NAMES}
    bias = {name: float(rng.normal()) for name in BIAS_NAMES}
    g = GainMatrix.from_dict(gains, bias=bias)
    e = rng.normal(size=6)
    P, I, D = {"Y": e[0], "X": e[1]}, {"Y": e[2], "X": e[3]}, {"Y": e[4], "X": e[5]}
    acts = g.actions(e)
    for a in ACTIONS:
        for p in "XY":
            want = bias[a + p] + gains[f"{a}{p}.P"] * P[p] + gains[f"{a}{p}.I"] * I[p] + gains[f"{a}{p}.D"] * D[p]
            assert acts.get(a + p) == pytest.approx(want, abs=1e-12)
    # 5x6 K_a: rows actions, columns e's order
    M = g.matrix()
    assert M.shape == (5, 6)
    assert M[ACTIONS.index("FootAngle"), 0] == gains["FootAngleY.P"]
    assert M[ACTIONS.index("FootAngle"), 1] == gains["FootAngleX.P"]
    assert M[ACTIONS.index("ArmAngle"), 5] == gains["ArmAngleX.D"]
    G = g.expanded()
    assert acts.as_array() == pytest.approx(g.bias.reshape(-1) + G @ e)
    # block-diagonal: X rows only see roll columns, Y rows only pitch columns
    assert np.all(G[0::2][:, [0, 2, 4]] == 0) and np.all(G[1::2][:, [1, 3, 5]] == 0)
    # disable one action: its outputs (bias included) are zero, others unchanged
    g2 = GainMatrix.from_dict(gains, bias=bias, enabled={"HipAngle": False})
    a2 = g2.actions(e)
    assert a2.hip_angle_x == 0.0 and a2.hip_angle_y == 0.0
    assert a2.arm_angle_y == acts.arm_angle_y
    assert GainMatrix.from_dict(gains, bias=bias, enabled=["FootAngle"]).actions(e).arm_angle_x == 0.0
    g3 = GainMatrix.from_dict(gains, bias=bias, global_enable=False)
    assert np.all(g3.actions(e).as_array() == 0.0)
    assert g.to_dict() == pytest.approx(gains)


def test_streaming_actions_equal_matrix_actions():
    t, phase, pitch, roll = walk_signals(n=300, seed=4)
    rng = np.random.default_rng(5)
    g = GainMatrix.from_dict({n: float(rng.normal()) for n in GAIN_NAMES},
                             bias={n: float(rng.normal()) for n in BIAS_NAMES}, enabled={"ComShift": False})
    fb = FusedFeedback(FeedbackConfig(), g, ExpectedAngles(0.0, 0.02, 0.0, 0.0, 0.04, 0.0))
    ref = FeedbackActions()
    for p, r, m in zip(pitch, roll, phase, strict=True):
        out = fb.update(float(p), float(r), float(m))
        assert out is fb.actions
        assert out.as_array() == pytest.approx(g.actions(fb.e, ref).as_array(), abs=1e-12)
    assert out.com_shift_x == 0.0 and out.com_shift_y == 0.0
    assert fb.dev_pitch == pytest.approx(pitch[-1] - fb.exp_pitch)
    fb.reset()
    assert fb.e == (0.0,) * 6 and fb.actions.arm_angle_y == 0.0


@pytest.mark.parametrize("i_n", [1, 4])
def test_zero_deadbands_and_filter_lengths_online_equals_offline(i_n):
    t, phase, pitch, roll = walk_signals(n=700, seed=11)
    cfg = FeedbackConfig(p_filter_n=1, p_deadband_pitch=0.0, p_deadband_roll=0.0, d_filter_n=2,
                         d_deadband_pitch=0.0, d_deadband_roll=0.0, i_filter_n=i_n, i_half_life=0.3)
    fb = FusedFeedback(cfg, GainMatrix.from_dict({"HipAngleY.I": 1.0}), ExpectedAngles())
    E = []
    for p, r, m in zip(pitch, roll, phase, strict=True):
        fb.update(float(p), float(r), float(m))
        E.append(fb.e)
    E = np.array(E)
    assert E[:, 0] == pytest.approx(pitch, abs=1e-15)  # N = 1, r = 0: P is the deviation itself
    assert E[1:, 4] == pytest.approx(0.2 * np.diff(pitch) / 0.01, abs=1e-9)  # 2-point slope
    off = feedback_offline(pitch, roll, phase, cfg, ExpectedAngles(), i_used=(True, False))
    assert off == pytest.approx(E, abs=1e-10)
