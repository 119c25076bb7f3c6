"""Leg and arm poses in the three spaces of the NimbRo gait, and the conversions between them.

* abstract space: leg extension eta (0 = stretched, leg length 2L(1 - eta)), leg angles X/Y/Z (roll, pitch,
  yaw of the hip-to-ankle "virtual leg" relative to the trunk) and foot angles X/Y (relative to the trunk);
* inverse (Cartesian) space: ankle displacement ``foot_pos`` from the stretched-leg position (0, 0, -2L) in
  the hip frame, and the foot orientation as a rotation matrix;
* joint space: hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll (axes z, x, y, y, y, x; the same
  axes for both legs, so the right leg is not sign-flipped).

All angles are in the "true" frame (positive X rolls about +x, i.e. moves the foot to the left); the halt pose
is mirrored for the right limbs by the motion generator. Pure Python floats and ``math`` for speed (the gait
runs once per 10 ms tick).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "knee_pitch", "ankle_pitch", "ankle_roll")
ARM_JOINTS = ("shoulder_pitch", "shoulder_roll", "elbow_pitch")
HEAD_JOINTS = ("neck_yaw", "head_pitch")
#: The 20 actuated joints in controller order (matches the MJCF actuator order).
JOINT_NAMES: tuple[str, ...] = (
    tuple(f"left_{j}" for j in LEG_JOINTS)
    + tuple(f"right_{j}" for j in LEG_JOINTS)
    + tuple(f"left_{j}" for j in ARM_JOINTS)
    + tuple(f"right_{j}" for j in ARM_JOINTS)
    + HEAD_JOINTS
)

Mat3 = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
Vec3 = tuple[float, float, float]


@dataclass
class AbstractLegPose:
    extension: float = 0.0
    angle_x: float = 0.0
    angle_y: float = 0.0
    angle_z: float = 0.0
    foot_angle_x: float = 0.0
    foot_angle_y: float = 0.0


@dataclass
class AbstractArmPose:
    extension: float = 0.0
    angle_x: float = 0.0
    angle_y: float = 0.0


@dataclass
class JointLegPose:
    hip_yaw: float = 0.0
    hip_roll: float = 0.0
    hip_pitch: float = 0.0
    knee: float = 0.0
    ankle_pitch: float = 0.0
    ankle_roll: float = 0.0

    def as_tuple(self) -> tuple[float, float, float, float, float, float]:
        return (self.hip_yaw, self.hip_roll, self.hip_pitch, self.knee, self.ankle_pitch, self.ankle_roll)


@dataclass
class InverseLegPose:
    """Ankle displacement from the stretched-leg ankle position and the foot rotation (both in the hip frame)."""

    foot_pos: Vec3 = (0.0, 0.0, 0.0)
    foot_rot: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


# ---------------------------------------------------------------------------------------------- rotations
def rot_x(a: float) -> Mat3:
    c, s = math.cos(a), math.sin(a)
    return ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))


def rot_y(a: float) -> Mat3:
    c, s = math.cos(a), math.sin(a)
    return ((c, 0.0, s), (0.0, 1.0, 0.0), (-s, 0.0, c))


def rot_z(a: float) -> Mat3:
    c, s = math.cos(a), math.sin(a)
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


def matmul(a: Mat3, b: Mat3) -> Mat3:
    return tuple(  # type: ignore[return-value]
        tuple(a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j] for j in range(3)) for i in range(3)
    )


def transpose(a: Mat3) -> Mat3:
    return ((a[0][0], a[1][0], a[2][0]), (a[0][1], a[1][1], a[2][1]), (a[0][2], a[1][2], a[2][2]))


def matvec(a: Mat3, v: Vec3) -> Vec3:
    return (
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    )


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


# ---------------------------------------------------------------------------------------------- legs
def leg_abstract_to_joint(p: AbstractLegPose) -> JointLegPose:
    """Abstract -> joint: a = -acos(1 - eta) (knee bends forward), hip pitch = angleY + a, knee = -2a,
    ankle pitch = footAngleY - angleY + a, ankle roll = footAngleX - angleX."""
    a = -math.acos(_clamp(1.0 - p.extension, 0.0, 1.0))
    return JointLegPose(
        hip_yaw=p.angle_z,
        hip_roll=p.angle_x,
        hip_pitch=p.angle_y + a,
        knee=-2.0 * a,
        ankle_pitch=p.foot_angle_y - p.angle_y + a,
        ankle_roll=p.foot_angle_x - p.angle_x,
    )


def leg_joint_to_abstract(j: JointLegPose) -> AbstractLegPose:
    """Joint -> abstract, the exact inverse of :func:`leg_abstract_to_joint` for knee >= 0."""
    a = -0.5 * j.knee
    angle_y = j.hip_pitch - a
    return AbstractLegPose(
        extension=1.0 - math.cos(a),
        angle_x=j.hip_roll,
        angle_y=angle_y,
        angle_z=j.hip_yaw,
        foot_angle_x=j.ankle_roll + j.hip_roll,
        foot_angle_y=j.ankle_pitch + angle_y - a,
    )


def leg_joint_to_inverse(j: JointLegPose, link_length: float) -> InverseLegPose:
    """Forward kinematics of the leg with equal thigh and shank length L and intersecting hip axes.

    hipRot = Rz(yaw) Rx(roll) Ry(pitch), shinRot = hipRot Ry(knee), footRot = shinRot Ry(anklePitch) Rx(ankleRoll);
    foot_pos = -L (hipRot z + shinRot z) + (0, 0, 2L).
    """
    hip = matmul(matmul(rot_z(j.hip_yaw), rot_x(j.hip_roll)), rot_y(j.hip_pitch))
    shin = matmul(hip, rot_y(j.knee))
    foot = matmul(matmul(shin, rot_y(j.ankle_pitch)), rot_x(j.ankle_roll))
    L = link_length
    pos = (
        -L * (hip[0][2] + shin[0][2]),
        -L * (hip[1][2] + shin[1][2]),
        -L * (hip[2][2] + shin[2][2]) + 2.0 * L,
    )
    return InverseLegPose(foot_pos=pos, foot_rot=foot)


def leg_inverse_to_joint(p: InverseLegPose, link_length: float) -> JointLegPose:
    """Analytic leg inverse kinematics (the inverse of :func:`leg_joint_to_inverse`).

    With p the hip position seen from the ankle in the foot frame: knee = 2 acos(|p| / 2L),
    ankle roll = atan2(p_y, p_z), ankle pitch = -asin(p_x / |p|) - knee/2; the hip rotation
    hipRot = footRot Rx(-ankleRoll) Ry(-anklePitch - knee) is split into Rz(yaw) Rx(roll) Ry(pitch).
    The leg length is clamped to [1e-6, 2L]. Valid for |anklePitch + knee/2| < pi/2 (ankle below the hip
    in the foot frame), which holds for every walking pose.
    """
    L = link_length
    ankle = (p.foot_pos[0], p.foot_pos[1], p.foot_pos[2] - 2.0 * L)
    rt = transpose(p.foot_rot)
    v = matvec(rt, (-ankle[0], -ankle[1], -ankle[2]))
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    n = _clamp(n, 1e-6, 2.0 * L)
    knee = 2.0 * math.acos(_clamp(n / (2.0 * L), -1.0, 1.0))
    ankle_roll = math.atan2(v[1], v[2])
    ankle_pitch = -math.asin(_clamp(v[0] / n, -1.0, 1.0)) - 0.5 * knee
    hip = matmul(matmul(p.foot_rot, rot_x(-ankle_roll)), rot_y(-ankle_pitch - knee))
    hip_roll = math.asin(_clamp(hip[2][1], -1.0, 1.0))
    hip_pitch = math.atan2(-hip[2][0], hip[2][2])
    hip_yaw = math.atan2(-hip[0][1], hip[1][1])
    return JointLegPose(hip_yaw, hip_roll, hip_pitch, knee, ankle_pitch, ankle_roll)


def leg_abstract_to_inverse(p: AbstractLegPose, link_length: float) -> InverseLegPose:
    return leg_joint_to_inverse(leg_abstract_to_joint(p), link_length)


# ---------------------------------------------------------------------------------------------- arms
def arm_abstract_to_joint(p: AbstractArmPose) -> tuple[float, float, float]:
    """Arms: a = acos(1 - eta), shoulder pitch = angleY + a, shoulder roll = angleX, elbow = -2a."""
    a = math.acos(_clamp(1.0 - p.extension, 0.0, 1.0))
    return (p.angle_y + a, p.angle_x, -2.0 * a)


def arm_joint_to_abstract(shoulder_pitch: float, shoulder_roll: float, elbow: float) -> AbstractArmPose:
    a = -0.5 * elbow
    return AbstractArmPose(extension=1.0 - math.cos(a), angle_x=shoulder_roll, angle_y=shoulder_pitch - a)
