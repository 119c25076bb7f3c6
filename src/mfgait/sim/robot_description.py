"""A robot is a data directory: its MJCF plus a ``robot.toml`` (loaded and validated here).

``robot.toml`` maps the model's joints, trunk body, IMU site and sensors, and soles to the gait's roles
(:data:`mfgait.gait.poses.JOINT_NAMES`; leg roles are required, arm and head roles optional), gives the leg
dimensions the gait's leg interface needs (checked against the compiled MJCF in the zero pose), the servo
classes (stiffness, torque limit, damping, armature, friction loss and the roles they drive), the halt pose,
the gait parameters that differ from :class:`mfgait.gait.config.GaitConfig`'s defaults, the expected fused
angles and the fall height. The shipped robots live in ``mfgait/sim/robots/<name>/``; any directory (or its
``robot.toml``) can be named by path instead.

The model is built with MuJoCo's model editing API (``mujoco.MjSpec``): the loader sets the servo classes on
the mapped joints, adds one position actuator per mapped joint (in role order) and adds world geoms such as
obstacles before compiling. Every problem raises :class:`mfgait.errors.ConfigError` naming the file, the
field and the value.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from mfgait.errors import ConfigError
from mfgait.gait.config import GaitConfig, HaltPose
from mfgait.gait.feedback import ExpectedAngles
from mfgait.gait.poses import JOINT_NAMES

DEFAULT_ROBOT = "igus_hop"
LEG_ROLES = JOINT_NAMES[:12]
#: expected joint axes in the zero pose (trunk upright): the leg interface's chain z x y y y x
ROLE_AXES = {"hip_yaw": (0, 0, 1), "hip_roll": (1, 0, 0), "hip_pitch": (0, 1, 0), "knee_pitch": (0, 1, 0),
             "ankle_pitch": (0, 1, 0), "ankle_roll": (1, 0, 0)}
_SECTIONS = ("robot", "bodies", "feet", "joints", "kinematics", "servos", "halt", "gait", "expected", "trial")
KIN_TOL = 1e-6  # m: how closely [kinematics] must match the MJCF


@dataclass(frozen=True)
class ServoClass:
    """One servo model: full-effort stiffness (Nm/rad), torque limit (Nm), damping (Nms/rad), armature (kg m^2),
    Coulomb friction loss (Nm)."""

    name: str
    kp_full: float
    torque_limit: float
    damping: float
    armature: float
    frictionloss: float


@dataclass
class RobotDescription:
    """A loaded and validated ``robot.toml`` (see the module docstring)."""

    name: str
    path: Path  # the robot.toml
    mjcf: Path
    description: str
    trunk: str
    imu_site: str
    imu_quat: str
    imu_gyro: str
    soles: tuple[str, str]
    sole_sites: tuple[str, str]
    joints: dict[str, str]  # role -> MJCF joint name, in JOINT_NAMES order (present roles only)
    servo_of: dict[str, ServoClass]  # role -> servo class
    kinematics: dict[str, Any]
    halt: HaltPose
    gait: GaitConfig
    expected: ExpectedAngles
    fall_height: float
    servo_classes: dict[str, ServoClass] = field(default_factory=dict)

    @property
    def roles(self) -> tuple[str, ...]:
        """The gait roles this robot has, in :data:`JOINT_NAMES` order."""
        return tuple(self.joints)

    @property
    def role_index(self) -> list[int]:
        """Index into :data:`JOINT_NAMES` (the gait's 20 outputs) of each present role."""
        return [JOINT_NAMES.index(r) for r in self.joints]

    @property
    def kp_full(self) -> list[float]:
        return [self.servo_of[r].kp_full for r in self.joints]

    def spec(self) -> mujoco.MjSpec:
        """The MJCF as an ``MjSpec`` with the servo classes applied and the actuators added."""
        try:
            spec = mujoco.MjSpec.from_file(str(self.mjcf))
        except Exception as exc:  # mujoco raises ValueError with the parser's message
            raise ConfigError(f"{self.path}: [robot] mjcf = {self.mjcf.name!r}: cannot load the MJCF: {exc}") from None
        mapped = set(self.joints.values())
        for a in spec.actuators:
            if a.target in mapped:
                raise ConfigError(f"{self.mjcf}: actuator {a.name!r} drives joint {a.target!r}; remove it: the "
                                  f"servos of mapped joints come from {self.path.name} [servos]")
        for role, jname in self.joints.items():
            j = spec.joint(jname)
            if j is None:
                raise ConfigError(f"{self.path}: [joints] {role} = {jname!r}: the MJCF has no joint of that name")
            s = self.servo_of[role]
            j.damping[0] = s.damping
            j.armature = s.armature
            j.frictionloss = s.frictionloss
            act = spec.add_actuator(name=role, target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=s.kp_full)
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.ctrlrange = (-3.14, 3.14)
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = (-s.torque_limit, s.torque_limit)
        return spec

    def compile(self, obstacles: Sequence[Any] = ()) -> mujoco.MjModel:
        """Compile the model; ``obstacles`` (objects with x, y, sx, sy, height) become colliding world boxes."""
        spec = self.spec()
        for i, o in enumerate(obstacles):
            spec.worldbody.add_geom(name=f"obstacle{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                    pos=(o.x, o.y, o.height / 2), size=(o.sx / 2, o.sy / 2, o.height / 2),
                                    contype=1, conaffinity=1, rgba=(0.8, 0.2, 0.2, 1.0))
        try:
            m = spec.compile()
        except Exception as exc:
            raise ConfigError(f"{self.mjcf}: the model does not compile: {exc}") from None
        return m

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "path": str(self.path.parent),
            "description": self.description,
            "roles": list(self.roles),
            "missing_roles": [r for r in JOINT_NAMES if r not in self.joints],
            "kinematics": dict(self.kinematics),
            "servos": {n: {k: v for k, v in vars(s).items() if k != "name"} for n, s in self.servo_classes.items()},
            "fall_height": self.fall_height,
        }


# ------------------------------------------------------------------------------------------------ parsing
class _T:
    """A TOML table with error messages that name file, section, key and value."""

    def __init__(self, path: Path, section: str, data: Any):
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: [{section}] must be a table, got {data!r}")
        self.path, self.section, self.data = path, section, data

    def err(self, key: str, value: Any, msg: str) -> ConfigError:
        return ConfigError(f"{self.path}: [{self.section}] {key} = {value!r}: {msg}")

    def string(self, key: str, default: str | None = None) -> str:
        if key not in self.data:
            if default is None:
                raise ConfigError(f"{self.path}: [{self.section}] {key}: missing (a string)")
            return default
        v = self.data[key]
        if not isinstance(v, str) or not v:
            raise self.err(key, v, "expected a non-empty string")
        return v

    def number(self, key: str, default: float | None = None, *, positive: bool = False,
               nonneg: bool = False) -> float:
        if key not in self.data:
            if default is None:
                raise ConfigError(f"{self.path}: [{self.section}] {key}: missing (a number)")
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.err(key, v, "expected a finite number")
        if positive and not v > 0:
            raise self.err(key, v, "must be > 0")
        if nonneg and v < 0:
            raise self.err(key, v, "must be >= 0")
        return float(v)

    def vec3(self, key: str) -> tuple[float, float, float]:
        v = self.data.get(key, [0.0, 0.0, 0.0])
        if (not isinstance(v, list) or len(v) != 3
                or not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
            raise self.err(key, v, "expected 3 finite numbers (m)")
        return (float(v[0]), float(v[1]), float(v[2]))

    def finish(self, known: Sequence[str]) -> None:
        for k in self.data:
            if k not in known:
                raise ConfigError(f"{self.path}: [{self.section}] {k}: unknown key (known: {', '.join(known)})")


def robot_path(robot: str | Path) -> Path:
    """The ``robot.toml`` of a shipped robot name or of a directory / file path."""
    s = str(robot)
    if "/" not in s and "\\" not in s and not s.endswith(".toml") and s not in (".", ".."):
        pkg = resources.files("mfgait.sim.robots").joinpath(s, "robot.toml")
        if pkg.is_file():
            return Path(str(pkg))
        if not Path(s).exists():
            raise ConfigError(f"unknown robot {s!r}: not a shipped robot ({', '.join(shipped_robots())}) "
                              "and no directory of that name")
    p = Path(s)
    if p.is_dir():
        p = p / "robot.toml"
    if not p.is_file():
        raise ConfigError(f"robot {s!r}: {p} not found (a robot is a directory with a robot.toml)")
    return p


def shipped_robots() -> list[str]:
    root = resources.files("mfgait.sim.robots")
    return sorted(d.name for d in root.iterdir() if d.is_dir() and d.joinpath("robot.toml").is_file())


_CACHE: dict[tuple[str, float], RobotDescription] = {}


def load_robot(robot: str | Path | RobotDescription | None = None) -> RobotDescription:
    """Load and validate a robot (shipped name, directory or robot.toml path; ``None``: the default)."""
    if isinstance(robot, RobotDescription):
        return robot
    path = robot_path(DEFAULT_ROBOT if robot is None else robot).resolve()
    key = (str(path), path.stat().st_mtime)
    if key not in _CACHE:
        _CACHE[key] = _parse(path)
    return _CACHE[key]


def _joints(path: Path, data: Any) -> dict[str, str]:
    """[joints]: gait role -> MJCF joint name (the 12 leg roles required, each joint for one role)."""
    jt = _T(path, "joints", data)
    for role in jt.data:
        if role not in JOINT_NAMES:
            raise ConfigError(f"{path}: [joints] {role}: unknown gait role (roles: {', '.join(JOINT_NAMES)})")
    joints = {r: jt.string(r) for r in JOINT_NAMES if r in jt.data}
    missing = [r for r in LEG_ROLES if r not in joints]
    if missing:
        raise ConfigError(f"{path}: [joints] {missing[0]}: missing (all 12 leg roles are required; arm and head "
                          "roles are optional)")
    dup = {v for v in joints.values() if list(joints.values()).count(v) > 1}
    if dup:
        raise ConfigError(f"{path}: [joints]: joint {sorted(dup)[0]!r} is mapped to more than one role")
    return joints


def _servos(path: Path, data: Any, joints: dict[str, str]) -> tuple[dict[str, ServoClass], dict[str, ServoClass]]:
    """[servos.CLASS]: the servo classes, and the class of each mapped role (every role driven by one)."""
    st = _T(path, "servos", data)
    classes: dict[str, ServoClass] = {}
    servo_of: dict[str, ServoClass] = {}
    for cname, cdata in st.data.items():
        ct = _T(path, f"servos.{cname}", cdata)
        sc = ServoClass(cname, ct.number("kp_full", positive=True), ct.number("torque_limit", positive=True),
                        ct.number("damping", nonneg=True), ct.number("armature", nonneg=True),
                        ct.number("frictionloss", nonneg=True))
        roles = ct.data.get("joints")
        if not isinstance(roles, list) or not roles or not all(isinstance(r, str) for r in roles):
            raise ct.err("joints", roles, "expected a non-empty list of gait roles")
        for r in roles:
            if r not in joints:
                raise ct.err("joints", r, "not a role mapped in [joints]")
            if r in servo_of:
                raise ct.err("joints", r, f"already driven by servo class {servo_of[r].name!r}")
            servo_of[r] = sc
        ct.finish(("kp_full", "torque_limit", "damping", "armature", "frictionloss", "joints"))
        classes[cname] = sc
    unserved = [r for r in joints if r not in servo_of]
    if unserved:
        raise ConfigError(f"{path}: [servos]: role {unserved[0]!r} has no servo class (list it in a class's joints)")
    return classes, servo_of


def _halt(path: Path, data: Any) -> HaltPose:
    """[halt]: the halt pose's fields (efforts in [0, 1])."""
    halt_t = _T(path, "halt", data)
    try:
        halt = HaltPose(**{k: halt_t.number(k) for k in halt_t.data})
    except TypeError:
        known = list(HaltPose.__dataclass_fields__)
        bad = next(k for k in halt_t.data if k not in known)
        raise ConfigError(f"{path}: [halt] {bad}: unknown halt pose field (known: {', '.join(known)})") from None
    for k, v in vars(halt).items():
        if k.startswith("effort_") and not 0.0 <= v <= 1.0:
            raise halt_t.err(k, v, "an effort must be in [0, 1]")
    return halt


def _gait(path: Path, data: Any, kin: dict[str, Any], halt: HaltPose) -> GaitConfig:
    """[gait]: overrides of the gait parameters on top of the legs of [kinematics] and the halt pose."""
    gt = _T(path, "gait", data)
    if "leg_link_length" in gt.data or "shank_length" in gt.data or "hip_width" in gt.data:
        raise ConfigError(f"{path}: [gait]: leg dimensions belong in [kinematics], not [gait]")
    base = GaitConfig(leg_link_length=kin["thigh"],
                      shank_length=None if kin["shank"] == kin["thigh"] else kin["shank"],
                      hip_yaw_to_roll=kin["hip_yaw_to_roll"], hip_roll_to_pitch=kin["hip_roll_to_pitch"],
                      hip_width=kin["hip_width"], halt=halt)
    try:
        gait = base.with_overrides(dict(gt.data), source=f"{path}: [gait]")
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{path}: [gait]: {exc}") from None
    return gait


def _parse(path: Path) -> RobotDescription:
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the robot description: {exc}") from None
    for k in data:
        if k not in _SECTIONS:
            raise ConfigError(f"{path}: unknown section [{k}] (known: {', '.join(_SECTIONS)})")
    for k in ("robot", "bodies", "feet", "joints", "kinematics", "servos"):
        if k not in data:
            raise ConfigError(f"{path}: missing section [{k}]")
    rt = _T(path, "robot", data["robot"])
    name = rt.string("name")
    mjcf_name = rt.string("mjcf")
    description = rt.string("description", name)
    rt.finish(("name", "mjcf", "description"))
    mjcf = path.parent / mjcf_name
    if not mjcf.is_file():
        raise rt.err("mjcf", mjcf_name, f"file {mjcf} not found")

    bt = _T(path, "bodies", data["bodies"])
    trunk, imu_site = bt.string("trunk"), bt.string("imu_site")
    imu_quat, imu_gyro = bt.string("imu_quat"), bt.string("imu_gyro")
    bt.finish(("trunk", "imu_site", "imu_quat", "imu_gyro"))
    ft = _T(path, "feet", data["feet"])
    soles = (ft.string("left_sole"), ft.string("right_sole"))
    sole_sites = (ft.string("left_sole_site"), ft.string("right_sole_site"))
    ft.finish(("left_sole", "right_sole", "left_sole_site", "right_sole_site"))

    joints = _joints(path, data["joints"])

    kt = _T(path, "kinematics", data["kinematics"])
    kin = {
        "thigh": kt.number("thigh", positive=True),
        "shank": kt.number("shank", positive=True),
        "hip_width": kt.number("hip_width", positive=True),
        "hip_yaw_to_roll": kt.vec3("hip_yaw_to_roll"),
        "hip_roll_to_pitch": kt.vec3("hip_roll_to_pitch"),
        "foot_height": kt.number("foot_height", positive=True),
    }
    kt.finish(tuple(kin))

    classes, servo_of = _servos(path, data["servos"], joints)

    halt = _halt(path, data.get("halt", {}))

    gait = _gait(path, data.get("gait", {}), kin, halt)

    et = _T(path, "expected", data.get("expected", {}))
    names = list(ExpectedAngles.__dataclass_fields__)
    et.finish(names)
    expected = ExpectedAngles(**{k: et.number(k, 0.0) for k in names})
    tt = _T(path, "trial", data.get("trial", {}))
    fall_height = tt.number("fall_height", positive=True)
    tt.finish(("fall_height",))

    desc = RobotDescription(name=name, path=path, mjcf=mjcf, description=description, trunk=trunk,
                            imu_site=imu_site, imu_quat=imu_quat, imu_gyro=imu_gyro, soles=soles,
                            sole_sites=sole_sites, joints=joints, servo_of=servo_of, kinematics=kin, halt=halt,
                            gait=gait, expected=expected, fall_height=fall_height, servo_classes=classes)
    _check_model(desc)
    return desc


# ------------------------------------------------------------------------------------------------ model checks
def _check_model(r: RobotDescription) -> None:
    """Names exist; the leg chains have the gait's axes and the [kinematics] dimensions; the trunk is free."""
    m = r.compile()
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)

    def oid(kind: mujoco.mjtObj, name: str, section: str, key: str) -> int:
        i = mujoco.mj_name2id(m, kind, name)
        if i < 0:
            raise ConfigError(f"{r.path}: [{section}] {key} = {name!r}: the MJCF has no "
                              f"{kind.name.removeprefix('mjOBJ_').lower()} of that name")
        return i

    trunk = oid(mujoco.mjtObj.mjOBJ_BODY, r.trunk, "bodies", "trunk")
    if m.body_jntnum[trunk] != 1 or m.jnt_type[m.body_jntadr[trunk]] != mujoco.mjtJoint.mjJNT_FREE \
            or m.body_jntadr[trunk] != 0:
        raise ConfigError(f"{r.path}: [bodies] trunk = {r.trunk!r}: must be the body with the model's (first) "
                          "free joint")
    site = oid(mujoco.mjtObj.mjOBJ_SITE, r.imu_site, "bodies", "imu_site")
    if m.site_bodyid[site] != trunk:
        raise ConfigError(f"{r.path}: [bodies] imu_site = {r.imu_site!r}: must be on the trunk body")
    for key, name, typ in (("imu_quat", r.imu_quat, mujoco.mjtSensor.mjSENS_FRAMEQUAT),
                           ("imu_gyro", r.imu_gyro, mujoco.mjtSensor.mjSENS_GYRO)):
        s = oid(mujoco.mjtObj.mjOBJ_SENSOR, name, "bodies", key)
        if m.sensor_type[s] != typ:
            raise ConfigError(f"{r.path}: [bodies] {key} = {name!r}: expected a {typ.name} sensor")
    for side, g, s in zip(("left", "right"), r.soles, r.sole_sites, strict=True):
        gi = oid(mujoco.mjtObj.mjOBJ_GEOM, g, "feet", f"{side}_sole")
        if m.geom_type[gi] != mujoco.mjtGeom.mjGEOM_BOX:
            raise ConfigError(f"{r.path}: [feet] {side}_sole = {g!r}: must be a box geom")
        oid(mujoco.mjtObj.mjOBJ_SITE, s, "feet", f"{side}_sole_site")
    for role, jname in r.joints.items():
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, jname)
        if m.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            raise ConfigError(f"{r.path}: [joints] {role} = {jname!r}: must be a hinge joint")
    # leg geometry in the zero pose (trunk at its MJCF position, upright)
    k = r.kinematics
    tol = KIN_TOL
    anchors: dict[str, np.ndarray] = {}
    for role, jname in r.joints.items():
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, jname)
        anchors[role] = d.xanchor[j].copy()
        part = role.split("_", 1)[1]
        if role in LEG_ROLES:
            axis = d.xaxis[j]
            want = np.array(ROLE_AXES[part], dtype=float)
            if np.abs(axis - want).max() > 1e-6:
                raise ConfigError(f"{r.path}: [joints] {role} = {jname!r}: axis {np.round(axis, 6).tolist()} in the "
                                  f"zero pose, the gait needs {want.tolist()} (leg chain z x y y y x)")
    for side, sign in (("left", 1.0), ("right", -1.0)):
        a = {p: anchors[f"{side}_{p}"] for p in ROLE_AXES}
        checks = {
            "hip_yaw_to_roll": (a["hip_roll"] - a["hip_yaw"]) * (1.0, sign, 1.0),
            "hip_roll_to_pitch": (a["hip_pitch"] - a["hip_roll"]) * (1.0, sign, 1.0),
        }
        for key, got in checks.items():
            want = np.array(k[key])
            if np.abs(got - want).max() > tol:
                raise ConfigError(f"{r.path}: [kinematics] {key} = {list(k[key])}: the MJCF's {side} leg has "
                                  f"{np.round(got, 6).tolist()}")
        for key, lo, hi in (("thigh", "hip_pitch", "knee_pitch"), ("shank", "knee_pitch", "ankle_pitch")):
            v = a[lo] - a[hi]
            if abs(v[0]) > tol or abs(v[1]) > tol or abs(v[2] - k[key]) > tol:
                raise ConfigError(f"{r.path}: [kinematics] {key} = {k[key]!r}: the MJCF's {side} leg has "
                                  f"{np.round(v, 6).tolist()} from {lo} to {hi} (must be straight down, "
                                  f"{k[key]!r} m)")
        if np.abs(a["ankle_roll"] - a["ankle_pitch"]).max() > tol:
            raise ConfigError(f"{r.path}: [joints] {side}_ankle_roll: the ankle axes must intersect (MJCF anchors "
                              f"{np.round(a['ankle_pitch'], 6).tolist()} and {np.round(a['ankle_roll'], 6).tolist()})")
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, r.soles[0 if side == "left" else 1])
        bottom = d.geom_xpos[g][2] - m.geom_size[g][2]
        fh = a["ankle_pitch"][2] - bottom
        if abs(fh - k["foot_height"]) > tol:
            raise ConfigError(f"{r.path}: [kinematics] foot_height = {k['foot_height']!r}: the MJCF's {side} sole "
                              f"bottom is {fh:.6f} m below the ankle")
    hw = anchors["left_hip_yaw"][1] - anchors["right_hip_yaw"][1]
    if abs(hw - k["hip_width"]) > tol:
        raise ConfigError(f"{r.path}: [kinematics] hip_width = {k['hip_width']!r}: the MJCF's hip yaw axes are "
                          f"{hw:.6f} m apart")
