"""Motion pattern generator of the NimbRo gait in the abstract leg space (thesis Ch. 3, notes Sec. 2).

The generator starts from the halt pose and adds the rhythmic motion primitives: leg lifting, sagittal and
lateral swing, lateral pushout, lateral hip swing, rotation (V pushout and swing), leaning (a hip angle) and
arm swing. Everything is computed in the true frame (positive X = roll about +x); the halt pose and the
outward-positive terms use the limb sign (+1 left, -1 right). Plain floats and ``math``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mfgait.gait.config import GaitConfig
from mfgait.gait.control import TWO_PI, wrap_pi
from mfgait.gait.poses import AbstractArmPose, AbstractLegPose


@dataclass(frozen=True)
class PhaseMarks:
    """Phase marks of a limb cycle (cap_gait ``calcCommonMotionData``)."""

    ds: float  # double support phase length
    swing_start: float
    swing_stop: float
    supp_trans_start: float
    supp_trans_stop: float
    supp_phase_len: float

    @classmethod
    def from_config(cls, cfg: GaitConfig) -> PhaseMarks:
        ds = cfg.double_support_phase_len
        swing_start = ds + cfg.swing_start_phase_offset
        swing_stop = math.pi - cfg.swing_stop_phase_offset
        sts = -cfg.supp_trans_start_ratio * (math.pi - swing_stop)
        stp = ds + cfg.supp_trans_stop_ratio * (swing_start - ds)
        return cls(ds, swing_start, swing_stop, sts, stp, math.pi - sts + stp)


def swing_angle(limb_phase: float, marks: PhaseMarks) -> float:
    """Dimensionless swing angle S in [-1, 1]: -cos over the swing [swingStart, swingStop] (forward from -1 to
    +1), and a linear return from +1 to -1 over the rest of the cycle."""
    a, b = marks.swing_start, marks.swing_stop
    mu = limb_phase
    if a <= mu <= b:
        return -math.cos(math.pi * (mu - a) / (b - a))
    rest = TWO_PI - (b - a)
    x = mu - b if mu > b else mu + TWO_PI - b  # phase since swing stop, in (0, rest)
    return 1.0 - 2.0 * x / rest


def leg_lift(limb_phase: float, marks: PhaseMarks, height: float) -> float:
    """Leg lifting: extension added in the swing half, h sin(pi (mu_l - ds) / (pi - ds)) for mu_l in [ds, pi]."""
    ds = marks.ds
    if ds <= limb_phase <= math.pi:
        return height * math.sin(math.pi * (limb_phase - ds) / (math.pi - ds))
    return 0.0


def support_half_sine(limb_phase: float, marks: PhaseMarks) -> float:
    """A leg's support half-sine: max(0, sin(pi phi / suppPhaseLen)) starting at the leg's support transition
    start (mu_l = pi + suppTransStart, i.e. touch-down) and lasting suppPhaseLen."""
    phi = (limb_phase - (math.pi + marks.supp_trans_start)) % TWO_PI
    if phi >= marks.supp_phase_len:
        return 0.0
    return max(0.0, math.sin(math.pi * phi / marks.supp_phase_len))


def support_coefficient(limb_phase: float, marks: PhaseMarks) -> float:
    """Support coefficient of a leg in [0, 1]: ramps up linearly over [pi + suppTransStart, pi + suppTransStop]
    (touch-down), is 1 in support, ramps down over [suppTransStart, suppTransStop] (other leg's touch-down)."""
    sts, stp = marks.supp_trans_start, marks.supp_trans_stop
    width = stp - sts
    mu = limb_phase
    if sts <= mu <= stp:
        return 1.0 - (mu - sts) / width
    if stp < mu < math.pi + sts:
        return 0.0
    x = (mu - (math.pi + sts)) % TWO_PI
    if x <= width:
        return x / width
    return 1.0


def support_foot_fade(limb_phase: float, marks: PhaseMarks, transition: float) -> float:
    """Weight of the support foot angle action: 0 in swing; ramps up over ``transition`` after mu_l = -pi
    (touch-down side) and down to 0 at mu_l = ds (lift-off)."""
    mu = limb_phase
    ds = marks.ds
    if ds <= mu <= math.pi:
        return 0.0
    up = min(1.0, (mu + math.pi) / transition) if mu < 0.0 else 1.0
    down = min(1.0, (ds - mu) / transition) if mu > ds - transition else 1.0
    return max(0.0, min(up, down))


def coerce_soft(x: float, lo: float, hi: float, buf: float) -> float:
    """Soft limit: identity inside [lo + buf, hi - buf], exponential approach to lo/hi inside the buffer."""
    if x > hi - buf:
        return hi - buf * math.exp(-(x - (hi - buf)) / buf)
    if x < lo + buf:
        return lo + buf * math.exp(-((lo + buf) - x) / buf)
    return x


def apply_hip_angle(leg: AbstractLegPose, hip_x: float, hip_y: float, limb_sign: float, ext_gain: float) -> None:
    """Hip angle: leg angle and foot angle both += h (feet stay level while the trunk tilts); for X, the leg with
    sign(hX) == limb sign is shortened, eta += ext_gain |sin hX|."""
    leg.angle_x += hip_x
    leg.foot_angle_x += hip_x
    if hip_x * limb_sign > 0.0:
        leg.extension += ext_gain * abs(math.sin(hip_x))
    leg.angle_y += hip_y
    leg.foot_angle_y += hip_y


class MotionGenerator:
    """Abstract-space leg and arm poses for a gait phase and gcv (open loop, before feedback)."""

    def __init__(self, config: GaitConfig) -> None:
        self.cfg = config
        self.marks = PhaseMarks.from_config(config)

    def halt_leg(self, limb_sign: float) -> AbstractLegPose:
        h = self.cfg.halt
        return AbstractLegPose(h.leg_extension, limb_sign * h.leg_angle_x, h.leg_angle_y,
                               limb_sign * h.leg_angle_z, limb_sign * h.foot_angle_x, h.foot_angle_y)

    def halt_arm(self, limb_sign: float) -> AbstractArmPose:
        h = self.cfg.halt
        return AbstractArmPose(h.arm_extension, limb_sign * h.arm_angle_x, h.arm_angle_y)

    def limb_phases(self, phase: float) -> tuple[float, float]:
        """(left, right) limb phases: mu for the first leg, mu + pi for the other."""
        other = wrap_pi(phase + math.pi)
        return (phase, other) if self.cfg.left_leg_first else (other, phase)

    def hip_lean(self, gcv: tuple[float, float, float], acc_x: float) -> tuple[float, float]:
        """Leaning primitive as a hip angle (hX, hY)."""
        c = self.cfg
        gx, gz = gcv[0], gcv[2]
        fwd = gx >= 0.0
        hy = -(gx * (c.sag_lean_grad_vel_x_fwd if fwd else c.sag_lean_grad_vel_x_bwd)
               + abs(gz) * c.sag_lean_grad_vel_z_abs
               + acc_x * (c.sag_lean_grad_acc_x_fwd if acc_x >= 0.0 else c.sag_lean_grad_acc_x_bwd))
        hx = gx * gz * (c.lat_lean_grad_xz_fwd if fwd else c.lat_lean_grad_xz_bwd)
        return hx, hy

    def leg(self, limb_sign: float, limb_phase: float, abs_phase_left: float, abs_phase_right: float,
            gcv: tuple[float, float, float], swing: float | None = None) -> AbstractLegPose:
        """One leg's abstract pose: halt pose + lifting, swings, pushout, hip swing, rotation (``swing``: the
        precomputed swing angle S of ``limb_phase``)."""
        c, m = self.cfg, self.marks
        gx, gy, gz = gcv
        p = self.halt_leg(limb_sign)
        s = swing_angle(limb_phase, m) if swing is None else swing
        # leg lifting
        h = c.step_height + abs(gx) * c.step_height_grad_x + abs(gy) * c.step_height_grad_y
        d_ext = leg_lift(limb_phase, m, h)
        p.extension += d_ext
        p.angle_y += c.ext_to_angle_y_gain * d_ext
        # sagittal swing
        p.angle_y += -s * gx * (c.sag_swing_mag_grad_x_fwd if gx >= 0.0 else c.sag_swing_mag_grad_x_bwd)
        # lateral pushout and swing
        p.angle_x += limb_sign * (abs(gx) * c.lat_pushout_mag_grad_x + abs(gy) * c.lat_pushout_mag_grad_y
                                  + abs(gz) * c.lat_pushout_mag_grad_z)
        p.angle_x += s * gy * c.lat_swing_mag_grad_y
        # lateral hip swing (same value on both legs): H = H_R - H_L
        mag = c.lat_hip_swing_mag + abs(gx) * c.lat_hip_swing_mag_grad_x + abs(gy) * c.lat_hip_swing_mag_grad_y
        hip_swing = support_half_sine(abs_phase_right, m) - support_half_sine(abs_phase_left, m)
        p.angle_x += c.lat_hip_swing_bias + mag * hip_swing
        # rotation
        p.angle_z += limb_sign * abs(gz) * c.rot_v_pushout_mag_grad_z + s * gz * c.rot_swing_mag_grad_z
        return p

    def arm(self, limb_sign: float, opposite_leg_phase: float, gcv: tuple[float, float, float],
            swing: float | None = None) -> AbstractArmPose:
        """Arm swing with the opposite leg's phase: angleY += -S (sagSwingMag + gX sagSwingMagGradX)."""
        c = self.cfg
        a = self.halt_arm(limb_sign)
        s = swing_angle(opposite_leg_phase, self.marks) if swing is None else swing
        a.angle_y += -s * (c.arm_sag_swing_mag + gcv[0] * c.arm_sag_swing_mag_grad_x)
        return a

    def coerce_leg(self, p: AbstractLegPose, limb_sign: float) -> None:
        """Soft pose limits (the X limits are in the outward-positive sense)."""
        c = self.cfg
        b = c.limit_buffer  # coerce_soft is the identity inside the band; limb_sign is +-1
        p.angle_x = limb_sign * coerce_soft(limb_sign * p.angle_x, *c.limit_leg_angle_x, b)
        p.angle_y = coerce_soft(p.angle_y, *c.limit_leg_angle_y, b)
        p.foot_angle_x = limb_sign * coerce_soft(limb_sign * p.foot_angle_x, *c.limit_foot_angle_x, b)
        p.foot_angle_y = coerce_soft(p.foot_angle_y, *c.limit_foot_angle_y, b)
        if not 0.0 <= p.extension <= 0.9:
            p.extension = min(max(p.extension, 0.0), 0.9)

    def coerce_arm(self, a: AbstractArmPose, limb_sign: float) -> None:
        c = self.cfg
        b = c.limit_buffer
        lo, hi = c.limit_arm_angle_x
        x = limb_sign * a.angle_x
        if not lo + b <= x <= hi - b:
            a.angle_x = limb_sign * coerce_soft(x, lo, hi, b)
        lo, hi = c.limit_arm_angle_y
        if not lo + b <= a.angle_y <= hi - b:
            a.angle_y = coerce_soft(a.angle_y, lo, hi, b)
