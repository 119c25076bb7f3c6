"""Motion primitives, control interface and the engine's corrective actions against their formulas."""

import math

import pytest

from mfgait.gait.config import GaitConfig
from mfgait.gait.control import ControlInterface, GaitCommand, limit_to_unit_pnorm, wrap_pi
from mfgait.gait.engine import GaitEngine
from mfgait.gait.feedback import FeedbackActions
from mfgait.gait.motion import (
    MotionGenerator,
    PhaseMarks,
    coerce_soft,
    leg_lift,
    support_coefficient,
    support_foot_fade,
    support_half_sine,
    swing_angle,
)
from mfgait.gait.poses import JOINT_NAMES, JointLegPose, leg_joint_to_inverse

CFG = GaitConfig()
M = PhaseMarks.from_config(CFG)


def test_phase_marks_igus():
    assert M.ds == 0.6 and M.swing_start == 0.6
    assert M.swing_stop == pytest.approx(math.pi - 0.25)
    assert M.supp_trans_start == pytest.approx(-0.25)
    assert M.supp_trans_stop == pytest.approx(0.6)
    assert M.supp_phase_len == pytest.approx(math.pi + 0.85)


def test_swing_angle_formula():
    a, b = M.swing_start, M.swing_stop
    assert swing_angle(a, M) == pytest.approx(-1.0)
    assert swing_angle(b, M) == pytest.approx(1.0)
    assert swing_angle(0.5 * (a + b), M) == pytest.approx(0.0, abs=1e-12)
    mu = a + 0.3 * (b - a)
    assert swing_angle(mu, M) == pytest.approx(-math.cos(math.pi * 0.3))
    # linear return over the rest of the cycle: halfway back is 0
    rest = 2 * math.pi - (b - a)
    assert swing_angle(wrap_pi(b + 0.5 * rest), M) == pytest.approx(0.0, abs=1e-12)
    assert swing_angle(wrap_pi(b + 0.25 * rest), M) == pytest.approx(0.5)


def test_leg_lift_formula():
    h = 0.07
    assert leg_lift(0.3, M, h) == 0.0
    assert leg_lift(-1.0, M, h) == 0.0
    mid = 0.5 * (M.ds + math.pi)
    assert leg_lift(mid, M, h) == pytest.approx(h)
    mu = 1.7
    assert leg_lift(mu, M, h) == pytest.approx(h * math.sin(math.pi * (mu - M.ds) / (math.pi - M.ds)))


def test_support_coefficients_complement_and_ramp():
    for k in range(200):
        mu = -math.pi + 2 * math.pi * k / 200 + 1e-9
        left = support_coefficient(mu, M)
        right = support_coefficient(wrap_pi(mu + math.pi), M)
        assert 0.0 <= left <= 1.0
        assert left + right == pytest.approx(1.0, abs=1e-9)
    assert support_coefficient(1.5, M) == 0.0  # in swing
    assert support_coefficient(-1.5, M) == 1.0  # in support
    assert support_coefficient(0.5 * (M.supp_trans_start + M.supp_trans_stop), M) == pytest.approx(0.5)


def test_lateral_hip_swing_half_sines():
    # left support half-sine peaks in the middle of the left support phase
    start = math.pi + M.supp_trans_start
    peak = wrap_pi(start + 0.5 * M.supp_phase_len)
    assert support_half_sine(peak, M) == pytest.approx(1.0)
    assert support_half_sine(1.5, M) == 0.0  # swing
    mg = MotionGenerator(CFG)
    # trunk over the left foot in left support: both legs' angle X shifted by -latHipSwingMag
    pl, pr = peak, wrap_pi(peak + math.pi)
    left = mg.leg(1.0, pl, pl, pr, (0.0, 0.0, 0.0))
    right = mg.leg(-1.0, pr, pl, pr, (0.0, 0.0, 0.0))
    assert left.angle_x == pytest.approx(CFG.halt.leg_angle_x - CFG.lat_hip_swing_mag)
    assert right.angle_x == pytest.approx(-CFG.halt.leg_angle_x - CFG.lat_hip_swing_mag)


def test_sagittal_swing_and_arm_swing():
    mg = MotionGenerator(CFG)
    g = (0.8, 0.0, 0.0)
    mu = 1.2
    s = swing_angle(mu, M)
    leg = mg.leg(1.0, mu, mu, wrap_pi(mu + math.pi), g)
    lift = leg_lift(mu, M, 0.07 + 0.8 * 0.025)
    expect = CFG.halt.leg_angle_y + CFG.ext_to_angle_y_gain * lift - s * 0.8 * CFG.sag_swing_mag_grad_x_fwd
    assert leg.angle_y == pytest.approx(expect)
    arm = mg.arm(1.0, mu, g)
    assert arm.angle_y == pytest.approx(CFG.halt.arm_angle_y - s * 0.8 * CFG.arm_sag_swing_mag_grad_x)


def test_support_foot_fade():
    T = CFG.foot_angle_transition_phase_len
    assert support_foot_fade(1.0, M, T) == 0.0  # swing
    assert support_foot_fade(-math.pi + 0.25 * T, M, T) == pytest.approx(0.25)
    assert support_foot_fade(-1.0, M, T) == 1.0
    assert support_foot_fade(M.ds - 0.2 * T, M, T) == pytest.approx(0.2)


def test_coerce_soft_is_continuous_and_bounded():
    lo, hi, buf = -0.2, 0.5, 0.1
    assert coerce_soft(0.1, lo, hi, buf) == 0.1
    assert coerce_soft(hi - buf, lo, hi, buf) == pytest.approx(hi - buf)
    assert coerce_soft(hi - buf + 1e-7, lo, hi, buf) == pytest.approx(hi - buf, abs=1e-6)
    assert coerce_soft(0.6, lo, hi, buf) == pytest.approx(hi - buf * math.exp(-(0.6 - 0.4) / buf))
    assert coerce_soft(0.6, lo, hi, buf) < hi
    assert coerce_soft(-0.5, lo, hi, buf) == pytest.approx(lo + buf * math.exp(-(-0.1 + 0.5) / buf))
    assert coerce_soft(1e3, lo, hi, buf) <= hi


def test_control_interface_phase_rate_accel_limit_and_blend():
    ci = ControlInterface(CFG, dt=0.01)
    ci.update(GaitCommand(1.0, 0.0, 0.0, walk=True))
    assert ci.phase == pytest.approx(math.pi * CFG.gait_frequency * 0.01)
    assert ci.gcv[0] == pytest.approx(CFG.gcv_acc_forwards * 0.01)
    # blend: sin^2 of the start-blend fraction
    for _ in range(9):
        ci.update(GaitCommand(1.0, 0.0, 0.0, walk=True))
    frac = 10 * math.pi * CFG.gait_frequency * 0.01 / CFG.start_blend_phase_len
    assert ci.blend == pytest.approx(math.sin(0.5 * math.pi * frac) ** 2)
    assert ci.gcv[0] == pytest.approx(10 * CFG.gcv_acc_forwards * 0.01)
    v = limit_to_unit_pnorm((1.0, 1.0, 0.0), 2.0)
    assert math.hypot(v[0], v[1]) == pytest.approx(1.0)


def test_engine_halt_pose_when_not_walking_and_walking_moves():
    eng = GaitEngine()
    out = eng.step(0.0, 0.0, 0.0)
    assert out.positions == pytest.approx(eng.halt_positions)
    assert len(out.positions) == len(JOINT_NAMES) == 20
    eng.set_command(1.0, walk=True)
    outs = [eng.step(0.01 * k, 0.0, 0.0) for k in range(200)]
    knees = [o.positions[3] for o in outs]
    assert max(knees) - min(knees) > 0.2  # leg lifting


class _ConstFeedback:
    def __init__(self, **kw):
        self.a = FeedbackActions(**kw)

    def update(self, pitch, roll, phase):
        return self.a


def _walk_pair(actions, ticks=150):
    ref, fb = GaitEngine(), GaitEngine(feedback=_ConstFeedback(**actions))
    for e in (ref, fb):
        e.set_command(0.0, walk=True)
    for k in range(ticks):
        a = ref.step(0.01 * k, 0.0, 0.0)
        b = fb.step(0.01 * k, 0.0, 0.0)
    assert a.blend == 1.0
    return a, b


def test_arm_angle_action_on_both_arms():
    a, b = _walk_pair({"arm_angle_y": 0.1, "arm_angle_x": 0.05})
    ls, rs = JOINT_NAMES.index("left_shoulder_pitch"), JOINT_NAMES.index("right_shoulder_pitch")
    lr, rr = JOINT_NAMES.index("left_shoulder_roll"), JOINT_NAMES.index("right_shoulder_roll")
    assert b.positions[ls] - a.positions[ls] == pytest.approx(0.1)
    assert b.positions[rs] - a.positions[rs] == pytest.approx(0.1)
    assert b.positions[lr] - a.positions[lr] == pytest.approx(0.05)
    assert b.positions[rr] - a.positions[rr] == pytest.approx(0.05)


def test_hip_angle_action_keeps_feet_level():
    a, b = _walk_pair({"hip_angle_y": 0.05})
    for side in ("left", "right"):
        hp, ap = JOINT_NAMES.index(f"{side}_hip_pitch"), JOINT_NAMES.index(f"{side}_ankle_pitch")
        assert b.positions[hp] - a.positions[hp] == pytest.approx(0.05)
        assert b.positions[ap] - a.positions[ap] == pytest.approx(0.0, abs=1e-12)


def test_continuous_and_support_foot_angle_actions():
    a, b = _walk_pair({"foot_angle_cts_y": 0.02, "foot_angle_y": 0.1}, ticks=150)
    mg = MotionGenerator(CFG)
    ph_l, ph_r = mg.limb_phases(b.phase)
    T = CFG.foot_angle_transition_phase_len
    for side, ph in (("left", ph_l), ("right", ph_r)):
        ap = JOINT_NAMES.index(f"{side}_ankle_pitch")
        expect = 0.02 + 0.1 * support_foot_fade(ph, mg.marks, T)
        assert b.positions[ap] - a.positions[ap] == pytest.approx(expect, abs=1e-9)


def test_com_shift_moves_both_feet_in_the_inverse_space():
    a, b = _walk_pair({"com_shift_y": 0.01, "com_shift_x": 0.004})
    for k in (0, 6):
        ja = JointLegPose(*a.positions[k:k + 6])
        jb = JointLegPose(*b.positions[k:k + 6])
        pa, pb = leg_joint_to_inverse(ja, 0.2), leg_joint_to_inverse(jb, 0.2)
        assert pb.foot_pos[0] - pa.foot_pos[0] == pytest.approx(0.01, abs=1e-9)
        assert pb.foot_pos[1] - pa.foot_pos[1] == pytest.approx(-0.004, abs=1e-9)
        assert pb.foot_pos[2] == pytest.approx(pa.foot_pos[2], abs=1e-9)


def test_config_overrides_and_errors():
    from mfgait.errors import ConfigError

    c = CFG.with_overrides({"gait_frequency": 2.0, "halt.leg_angle_x": 0.1})
    assert c.gait_frequency == 2.0 and c.halt.leg_angle_x == 0.1
    with pytest.raises(ConfigError, match="unknown gait parameter"):
        CFG.with_overrides({"no_such": 1})
    with pytest.raises(ConfigError, match="gait_frequency"):
        CFG.with_overrides({"gait_frequency": -1.0})
