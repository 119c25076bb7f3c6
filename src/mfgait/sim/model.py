"""Loading the igus HOP MJCF (package data) and the robot's index maps."""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources

import mujoco
import numpy as np

from mfgait.gait.poses import JOINT_NAMES

MODEL_FILE = "igus_hop.xml"
#: Full-effort servo stiffness (Nm/rad) per joint: MX-106 on the legs, MX-64 on arms and head (BAM, P = 32).
KP_FULL = (54.0,) * 12 + (30.0,) * 8


def model_xml() -> str:
    """The MJCF text shipped with the package."""
    return resources.files("mfgait.sim").joinpath("models", MODEL_FILE).read_text()


def load_model(extra_world_xml: str = "") -> mujoco.MjModel:
    """Compile the robot model; ``extra_world_xml`` is inserted into the worldbody (obstacles)."""
    xml = model_xml()
    if extra_world_xml:
        xml = xml.replace("<!-- world extras -->", extra_world_xml)
    return mujoco.MjModel.from_xml_string(xml)


@dataclass
class RobotIndex:
    """Addresses of the robot's joints, bodies, sites and sensors in a compiled model."""

    qpos: np.ndarray  # (20,) qpos address per actuated joint, JOINT_NAMES order
    dof: np.ndarray  # (20,) dof address per actuated joint
    actuator: np.ndarray  # (20,) actuator id per joint
    trunk: int
    soles: tuple[int, int]  # geom ids (left, right)
    sole_sites: tuple[int, int]
    quat_adr: int  # sensordata address of the IMU framequat
    gyro_adr: int

    @classmethod
    def of(cls, m: mujoco.MjModel) -> RobotIndex:
        def jid(n: str) -> int:
            return mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)

        def oid(t, n: str) -> int:
            i = mujoco.mj_name2id(m, t, n)
            if i < 0:
                raise ValueError(f"model has no {t} named {n!r}")
            return i

        act = np.array([oid(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in JOINT_NAMES])
        return cls(
            qpos=np.array([m.jnt_qposadr[jid(n)] for n in JOINT_NAMES]),
            dof=np.array([m.jnt_dofadr[jid(n)] for n in JOINT_NAMES]),
            actuator=act,
            trunk=oid(mujoco.mjtObj.mjOBJ_BODY, "trunk"),
            soles=(oid(mujoco.mjtObj.mjOBJ_GEOM, "left_sole"), oid(mujoco.mjtObj.mjOBJ_GEOM, "right_sole")),
            sole_sites=(oid(mujoco.mjtObj.mjOBJ_SITE, "left_sole_site"),
                        oid(mujoco.mjtObj.mjOBJ_SITE, "right_sole_site")),
            quat_adr=int(m.sensor_adr[oid(mujoco.mjtObj.mjOBJ_SENSOR, "imu_quat")]),
            gyro_adr=int(m.sensor_adr[oid(mujoco.mjtObj.mjOBJ_SENSOR, "imu_gyro")]),
        )


def place_in_pose(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex, joints, tilt=(0.0, 0.0),
                  yaw: float = 0.0, clearance: float = 0.0005) -> None:
    """Set the joints, orient the trunk so that the feet are (on average) level, then lower the robot until the
    lower sole is ``clearance`` above the floor. ``tilt`` = extra (pitch, roll) of the trunk in rad."""
    mujoco.mj_resetData(m, d)
    d.qpos[idx.qpos] = joints
    d.qpos[0:3] = (0.0, 0.0, 1.0)
    d.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    mujoco.mj_kinematics(m, d)
    pitches, rolls = [], []
    for s in idx.sole_sites:
        R = d.site_xmat[s].reshape(3, 3)
        pitches.append(math.atan2(-R[2, 0], R[2, 2]))
        rolls.append(math.atan2(R[2, 1], R[2, 2]))
    pitch = -float(np.mean(pitches)) + tilt[0]
    roll = -float(np.mean(rolls)) + tilt[1]
    q = np.zeros(4)
    mujoco.mju_euler2Quat(q, np.array([roll, pitch, yaw]), "xyz")
    d.qpos[3:7] = q
    mujoco.mj_kinematics(m, d)
    zmin = min(_sole_bottom(m, d, g) for g in idx.soles)
    d.qpos[2] -= zmin - clearance
    d.ctrl[idx.actuator] = joints
    mujoco.mj_forward(m, d)


def _sole_bottom(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> float:
    """Lowest z of a box geom's corners."""
    R = d.geom_xmat[g].reshape(3, 3)
    half = m.geom_size[g]
    return float(d.geom_xpos[g][2] - abs(R[2, 0]) * half[0] - abs(R[2, 1]) * half[1] - abs(R[2, 2]) * half[2])


def standing_height(m: mujoco.MjModel, d: mujoco.MjData) -> float:
    """Height of the highest point of any geom's bounding sphere above the floor (a rough robot height)."""
    top = 0.0
    for g in range(m.ngeom):
        if m.geom_bodyid[g] == 0:
            continue
        top = max(top, float(d.geom_xpos[g][2] + _vertical_half_extent(m, d, g)))
    return top


def _vertical_half_extent(m: mujoco.MjModel, d: mujoco.MjData, g: int) -> float:
    R = d.geom_xmat[g].reshape(3, 3)
    s = m.geom_size[g]
    t = m.geom_type[g]
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return float(abs(R[2, 0]) * s[0] + abs(R[2, 1]) * s[1] + abs(R[2, 2]) * s[2])
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return float(abs(R[2, 2]) * s[1] + s[0])
    return float(m.geom_rbound[g])
