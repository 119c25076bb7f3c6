"""Leg/arm pose conversions of the gait engine against independent references."""

import math
import random

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mfgait.gait.poses import (
    AbstractArmPose,
    AbstractLegPose,
    JointLegPose,
    arm_abstract_to_joint,
    arm_joint_to_abstract,
    leg_abstract_to_inverse,
    leg_abstract_to_joint,
    leg_inverse_to_joint,
    leg_joint_to_abstract,
    leg_joint_to_inverse,
)

L = 0.2


def _random_joint_pose(rng: random.Random) -> JointLegPose:
    while True:
        j = JointLegPose(rng.uniform(-0.8, 0.8), rng.uniform(-0.5, 0.5), rng.uniform(-1.2, 0.6),
                         rng.uniform(0.02, 2.0), rng.uniform(-0.9, 0.7), rng.uniform(-0.5, 0.5))
        if abs(j.ankle_pitch + 0.5 * j.knee) < math.pi / 2 - 0.05:  # the IK's documented domain
            return j


def test_ik_round_trip_joint_abstract_inverse_joint():
    rng = random.Random(3)
    worst = 0.0
    for _ in range(3000):
        j = _random_joint_pose(rng)
        inv = leg_abstract_to_inverse(leg_joint_to_abstract(j), L)
        j2 = leg_inverse_to_joint(inv, L)
        worst = max(worst, max(abs(a - b) for a, b in zip(j.as_tuple(), j2.as_tuple(), strict=True)))
    assert worst < 1e-9


def test_abstract_joint_formulas_and_inverse():
    p = AbstractLegPose(extension=0.03, angle_x=0.14, angle_y=0.075, angle_z=0.02, foot_angle_x=-0.01,
                        foot_angle_y=-0.055)
    j = leg_abstract_to_joint(p)
    a = -math.acos(1 - 0.03)
    assert j.knee == pytest.approx(-2 * a)
    assert j.knee == pytest.approx(0.4900, abs=2e-3)  # "knee ~ 0.49 rad" of the igus halt pose
    assert j.hip_pitch == pytest.approx(0.075 + a)
    assert j.ankle_pitch == pytest.approx(-0.055 - 0.075 + a)
    assert j.ankle_roll == pytest.approx(-0.01 - 0.14)
    assert (j.hip_yaw, j.hip_roll) == (0.02, 0.14)
    back = leg_joint_to_abstract(j)
    for f in ("extension", "angle_x", "angle_y", "angle_z", "foot_angle_x", "foot_angle_y"):
        assert getattr(back, f) == pytest.approx(getattr(p, f), abs=1e-12)


def test_forward_kinematics_against_scipy_rotations():
    rng = random.Random(5)
    for _ in range(50):
        j = _random_joint_pose(rng)
        inv = leg_joint_to_inverse(j, L)
        hip = Rotation.from_euler("ZXY", [j.hip_yaw, j.hip_roll, j.hip_pitch]).as_matrix()
        shin = hip @ Rotation.from_euler("Y", j.knee).as_matrix()
        foot = shin @ Rotation.from_euler("YX", [j.ankle_pitch, j.ankle_roll]).as_matrix()
        ankle = hip @ [0, 0, -L] + shin @ [0, 0, -L]
        np.testing.assert_allclose(inv.foot_pos, ankle + [0, 0, 2 * L], atol=1e-12)
        np.testing.assert_allclose(np.array(inv.foot_rot), foot, atol=1e-12)


def test_stretched_leg_has_zero_foot_pos_and_leg_length_matches_extension():
    inv = leg_abstract_to_inverse(AbstractLegPose(), L)
    np.testing.assert_allclose(inv.foot_pos, 0.0, atol=1e-15)
    for eta in (0.0, 0.03, 0.2, 0.5):
        inv = leg_abstract_to_inverse(AbstractLegPose(extension=eta, angle_y=0.3, angle_x=0.1), L)
        ankle = np.array(inv.foot_pos) - [0, 0, 2 * L]
        assert np.linalg.norm(ankle) == pytest.approx(2 * L * (1 - eta), abs=1e-12)


def test_ik_clamps_unreachable_targets_to_a_stretched_leg():
    inv = leg_abstract_to_inverse(AbstractLegPose(), L)
    far = type(inv)((0.0, 0.0, -0.05), inv.foot_rot)  # 5 cm beyond the stretched leg
    j = leg_inverse_to_joint(far, L)
    assert j.knee == pytest.approx(0.0, abs=1e-6)


def test_arm_conversions():
    a = AbstractArmPose(extension=0.09, angle_x=0.17, angle_y=-0.15)
    sp, sr, el = arm_abstract_to_joint(a)
    h = math.acos(1 - 0.09)
    assert (sp, sr, el) == pytest.approx((-0.15 + h, 0.17, -2 * h))
    back = arm_joint_to_abstract(sp, sr, el)
    assert (back.extension, back.angle_x, back.angle_y) == pytest.approx((0.09, 0.17, -0.15), abs=1e-12)
