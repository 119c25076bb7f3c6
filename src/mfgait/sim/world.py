"""World configurations: the simulation world and the reality proxy.

A world is the robot model plus everything that differs between a simulator run and a real robot: sensor
noise and latency, servo stiffness and backlash, mass and CoM offsets, friction, floor compliance, and the
per-trial randomness (seeded). ``sim`` is the nominal MuJoCo world; ``proxy`` is "reality": the same robot
with systematic differences. Every field is documented below and can be overridden from a dict or a TOML
table (``[world]`` keys equal to the field names; nested ``push`` table), so a user can make the gap harder
or easier.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from mfgait.errors import ConfigError
from mfgait.gait.feedback import ExpectedAngles
from mfgait.sim import disturbances as _dist
from mfgait.sim.disturbances import PushSequence, SoftGround


@dataclass(frozen=True)
class Push:
    """A push on the trunk: ``force`` newtons for ``duration`` seconds at ``time`` seconds after walking starts,
    horizontal, in direction ``direction_deg`` (0 = +x, a push from behind; 90 = +y, from the right side)."""

    time: float = 6.0
    force: float = 25.0
    duration: float = 0.15
    direction_deg: float = 0.0


@dataclass(frozen=True)
class Obstacle:
    """A small box on the floor (thesis Fig. 6.11): centre (x, y) in m, full size (sx, sy), height in m."""

    x: float
    y: float
    sx: float = 0.02
    sy: float = 0.5
    height: float = 0.005


@dataclass(frozen=True)
class WorldConfig:
    """Physical and sensing properties of one world (sim or proxy). All fields are documented inline."""

    name: str = "sim"
    robot: str = "igus_hop"  # the robot: a shipped name or the path of a robot directory (mfgait.sim.robot_description)
    # --- sensing
    imu_noise: float = 0.002  # std of white noise on the measured fused pitch/roll per tick (rad)
    imu_bias_std: float = 0.002  # std of a per-trial constant offset on the fused pitch/roll (rad)
    imu_mount_pitch: float = 0.0  # systematic IMU mounting error, pitch (rad)
    imu_mount_roll: float = 0.0  # systematic IMU mounting error, roll (rad)
    # fused angles reach the gait this many 10 ms ticks late; (lo, hi): drawn per trial, uniform integers in
    # [lo, hi], from the stream [seed, world_seed, 103] (the other draws do not move)
    sensor_latency: int | tuple[int, int] = 0
    # --- actuation
    actuation_latency: int | tuple[int, int] = 0  # joint targets reach the servos this many ticks late (or a range)
    servo_kp_scale: float = 1.0  # servo stiffness relative to effort * kp_full (MX-106 54, MX-64 30 Nm/rad)
    servo_damping_scale: float = 1.0  # joint damping (back-EMF + viscous) relative to the BAM values
    servo_torque_scale: float = 1.0  # servo torque limit relative to the robot's servo classes (MX-106 11.1 Nm)
    servo_backlash: float = 0.0  # half-width of the gear backlash / position deadband (rad)
    joint_offset_std: float = 0.0  # std of fixed joint calibration offsets, drawn from world_seed (rad)
    # --- body
    trunk_mass_offset: float = 0.0  # kg added to the trunk
    trunk_com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # shift of the trunk CoM (m)
    # --- contact
    foot_friction: float = 1.0  # sliding friction coefficient of the soles
    friction_jitter: float = 0.05  # per-trial uniform relative jitter of the friction (+-)
    contact_timeconst: float = 0.006  # contact solref time constant (s); larger = softer floor
    contact_dampratio: float = 1.0  # contact solref damping ratio
    # --- per-trial randomness
    init_joint_noise: float = 0.005  # std of the initial joint angle perturbation (rad)
    init_tilt_noise: float = 0.005  # std of the initial trunk pitch/roll perturbation (rad)
    world_seed: int = 12345  # seed of the fixed (systematic) draws such as the joint offsets
    # --- the gait's calibration on this robot: expected fused angles (keys of mfgait.gait.feedback.ExpectedAngles,
    # rad) replacing the robot's [expected] ones key by key; None = the robot's. An override's keys layer over
    # the world's own; an empty table clears them. ``expected_robot``: the robot
    # they were fitted for (the table's ``robot`` key); another robot in this world is a ConfigError. Refit with
    # ``mfgait sim fit-expected`` (mfgait.sim.expected_fit), as an operator refits them on a real robot.
    expected: dict[str, float] | None = None
    expected_robot: str | None = None
    # --- disturbances
    push: Push | None = None
    obstacles: tuple[Obstacle, ...] = field(default_factory=tuple)
    # --- disturbance protocols (mfgait.sim.disturbances: random pushes, slope, soft ground, named bundles)
    protocol: str | None = None  # a named bundle (e.g. "robustness"); explicit keys override its values
    pushes: PushSequence | None = None  # seeded random push sequence
    slope_deg: float = 0.0  # ground slope (degrees; made by rotating gravity), rising towards ...
    slope_direction_deg: float = 0.0  # ... this direction (0 = uphill when walking forward)
    soft_ground: SoftGround | None = None  # floor contact solref/solimp
    # --- sensing model (mfgait.sim.imu): "estimator" = gyro + accelerometer -> complementary filter (the
    # fused angles of its estimate); "true+noise" = true orientation + imu_noise/imu_bias_std (the old model).
    # Still "true+noise" by default: the robots' expected angles and the reference gains were fitted to the true
    # orientation, and the estimator's mean pitch offset (~-0.017 rad while walking) counts as deviation unless a
    # world's expected angles are refitted to it (``mfgait sim fit-expected --imu estimator``; the shipped
    # proxy_lab world is); changing the default would move every calibrated example and running study.
    imu: str = "true+noise"
    gyro_noise: float = 0.001  # rad/s white noise per 10 ms sample (MPU-6050 class: 0.05 deg/s rms at 100 Hz)
    gyro_bias_std: float = 0.005  # rad/s per-trial constant gyro bias per axis (residual after calibration)
    acc_noise: float = 0.04  # m/s^2 white noise per sample (MPU-6050 class: 400 ug/sqrt(Hz) at 100 Hz)
    acc_bias_std: float = 0.02  # m/s^2 per-trial accelerometer bias per axis (~0.002 rad of tilt, as imu_bias_std)
    # attitude filter P gain (1/s). NimbRo's attEstPIGains Kp is 2.2; 0.25 was chosen AFTER seeing results
    # (docs/SIM.md "Sensing"): this model's trunk rocks +-0.12 rad (2.5x the OP2's) and a push accelerates it,
    # which the accelerometer mistakes for tilt. With 2.2 the reference gains fall unpushed (3 of 3 sim
    # trials); with 1.0 / 0.5 a 10 N push costs more with them than with feedback off (0.50 / 0.28 vs 0.31 /
    # 0.29); with 0.25 they lower it as with true sensing (0.28 -> 0.10). Measured again on the merge with
    # main's new soles (roll +-0.057 rad): 2.2 still falls, 0.25 still keeps the benefit (benchmarks/RESULTS.md).
    att_kp: float = 0.25
    att_ti: float = 2.65  # s attitude filter integral time (NimbRo Ti)
    att_kp_quick: float = 10.0  # 1/s quick-learning P gain (NimbRo KpQuick)
    att_ti_quick: float = 1.25  # s quick-learning integral time (NimbRo TiQuick)
    att_quick_time: float = 0.0  # s of quick learning after the filter starts (0: the robot is not booting)

    def validate(self, source: str = "<world>") -> None:
        nonneg = ("imu_noise", "imu_bias_std", "servo_backlash", "joint_offset_std", "friction_jitter",
                  "init_joint_noise", "init_tilt_noise")
        for n in nonneg:
            v = getattr(self, n)
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"{source}: world.{n} must be a finite number >= 0, got {v!r}")
        for n in ("sensor_latency", "actuation_latency"):
            latency_range(getattr(self, n), f"{source}: world.{n}")
        for n in ("servo_kp_scale", "servo_damping_scale", "servo_torque_scale", "foot_friction",
                  "contact_timeconst", "contact_dampratio"):
            v = getattr(self, n)
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{source}: world.{n} must be a finite number > 0, got {v!r}")
        if self.contact_timeconst < 0.004:
            raise ConfigError(f"{source}: world.contact_timeconst must be >= 0.004 s (2 physics steps), got "
                              f"{self.contact_timeconst!r}")
        for n in ("imu_mount_pitch", "imu_mount_roll", "trunk_mass_offset", "world_seed"):
            v = getattr(self, n)
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v)):
                raise ConfigError(f"{source}: world.{n} must be a finite number, got {v!r}")
        if isinstance(self.world_seed, float) or self.world_seed < 0:
            raise ConfigError(f"{source}: world.world_seed must be an integer >= 0, got {self.world_seed!r}")
        if self.trunk_mass_offset <= -1.5:
            raise ConfigError(f"{source}: world.trunk_mass_offset must be > -1.5 kg, got {self.trunk_mass_offset!r}")
        _dist.validate_disturbances(self, source)
        from mfgait.sim.imu import validate_sensing

        validate_sensing(self, source)
        if self.push is not None:
            p = self.push
            if p.duration <= 0 or p.time < 0 or not math.isfinite(p.force):
                raise ConfigError(f"{source}: world.push needs time >= 0, duration > 0 and a finite force, got {p!r}")

    def with_overrides(self, values: dict[str, Any], source: str = "<overrides>") -> WorldConfig:
        """A copy with fields replaced from a dict (e.g. a TOML table); unknown keys raise ConfigError."""
        names = {f.name for f in fields(self)}
        values = _dist.expand_protocol(values, source)
        out: dict[str, Any] = {}
        for k, v in values.items():
            if k not in names:
                raise ConfigError(f"{source}: unknown world parameter {k!r}; known: {', '.join(sorted(names))}")
            if k == "push":
                if v is None or v is False:
                    out[k] = None
                else:
                    if not isinstance(v, dict):
                        raise ConfigError(f"{source}: world.push must be a table, got {v!r}")
                    try:
                        out[k] = Push(**{pk: float(pv) for pk, pv in v.items()})
                    except TypeError as exc:
                        raise ConfigError(f"{source}: world.push: {exc}") from None
            elif k == "obstacles":
                try:
                    out[k] = tuple(Obstacle(**o) if isinstance(o, dict) else Obstacle(*o) for o in v)
                except TypeError as exc:
                    raise ConfigError(f"{source}: world.obstacles: {exc}") from None
            elif k == "pushes":
                out[k] = _dist.parse_pushes(v, source)
            elif k == "soft_ground":
                out[k] = _dist.parse_soft_ground(v, source)
            elif k == "trunk_com_offset":
                if (not isinstance(v, list | tuple) or len(v) != 3
                        or not all(isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                                   for x in v)):
                    raise ConfigError(f"{source}: world.trunk_com_offset must be 3 finite numbers (m), got {v!r}")
                out[k] = tuple(float(x) for x in v)
            elif k in ("sensor_latency", "actuation_latency"):
                lo, hi = latency_range(v, f"{source}: world.{k}")
                out[k] = lo if lo == hi and not isinstance(v, list | tuple) else (lo, hi)
            elif k == "expected":  # layered over this world's own (a child world file refines its base's)
                exp, exp_robot = parse_expected(v, source)
                if exp is None:
                    out["expected"], out["expected_robot"] = None, None
                else:
                    out["expected"] = {**(self.expected or {}), **exp}
                    out["expected_robot"] = exp_robot or self.expected_robot
            elif k == "expected_robot":
                if v is not None and not isinstance(v, str):
                    raise ConfigError(f"{source}: world.expected_robot must be a robot name, got {v!r}")
                out[k] = v
            elif k == "name":
                out[k] = str(v)
            elif k == "robot":
                if not isinstance(v, str) or not v:
                    raise ConfigError(f"{source}: world.robot must be a robot name or directory path, got {v!r}")
                out[k] = v
            else:
                cur = getattr(self, k)
                if isinstance(cur, int) and not isinstance(cur, bool) and not isinstance(v, bool):
                    if isinstance(v, float) and v.is_integer():
                        v = int(v)
                out[k] = v
        w = replace(self, **out)
        w.validate(source)
        return w

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def expected_for(self, robot_name: str, robot_expected: ExpectedAngles) -> ExpectedAngles:
        """The expected fused angles of this world for a robot: its ``expected`` keys over the robot's.

        Raises ConfigError when they were fitted for another robot (``expected_robot``)."""
        if not self.expected:
            return robot_expected
        if self.expected_robot is not None and self.expected_robot != robot_name:
            raise ConfigError(
                f"world {self.name!r}: its expected angles were fitted for robot {self.expected_robot!r}, but the "
                f"world runs robot {robot_name!r}; refit them (mfgait sim fit-expected --robot {robot_name} ...) or "
                "drop them (expected = {})")
        return replace(robot_expected, **self.expected)


def latency_range(v: Any, source: str = "world.sensor_latency") -> tuple[int, int]:
    """``(lo, hi)`` ticks of a latency given as an integer or ``[lo, hi]`` (0 <= lo <= hi <= 20)."""
    def tick(x: Any) -> int:
        if isinstance(x, float) and x.is_integer():
            x = int(x)
        if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= 20:
            raise ConfigError(f"{source} must be an integer number of ticks in [0, 20] or a range [lo, hi] of them, "
                              f"got {v!r}")
        return x

    if isinstance(v, list | tuple):
        if len(v) != 2:
            raise ConfigError(f"{source} must be an integer number of ticks or a range [lo, hi], got {v!r}")
        lo, hi = tick(v[0]), tick(v[1])
        if lo > hi:
            raise ConfigError(f"{source}: range [lo, hi] needs lo <= hi, got {v!r}")
        return lo, hi
    t = tick(v)
    return t, t


def parse_expected(v: Any, source: str) -> tuple[dict[str, float] | None, str | None]:
    """A world's ``expected`` table: keys of :class:`ExpectedAngles` (rad) and optionally ``robot`` (the robot
    they were fitted for). ``{}``, ``false`` or ``none`` mean the robot's own expected angles."""
    if v is None or v is False or v == "none":
        return None, None
    if not isinstance(v, dict):
        raise ConfigError(f"{source}: world.expected must be a table of expected-angle constants, got {v!r}")
    v = dict(v)
    robot = v.pop("robot", None)
    if robot is not None and (not isinstance(robot, str) or not robot):
        raise ConfigError(f"{source}: world.expected.robot must be a robot name, got {robot!r}")
    for k, x in v.items():
        if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
            raise ConfigError(f"{source}: world.expected.{k} must be a finite number (rad), got {x!r}")
    ExpectedAngles.from_dict(v, f"{source}: world.expected")  # unknown keys
    return ({k: float(x) for k, x in v.items()} or None), (robot if v else None)


#: The nominal simulation world.
SIM_WORLD = WorldConfig(name="sim")

#: The reality proxy: the same robot with the systematic differences of a real one.
PROXY_WORLD = WorldConfig(
    name="proxy",
    imu_noise=0.004,
    imu_bias_std=0.003,
    imu_mount_pitch=0.01,
    imu_mount_roll=-0.005,
    sensor_latency=2,
    actuation_latency=1,
    servo_kp_scale=0.85,
    servo_damping_scale=1.2,
    servo_backlash=0.006,
    joint_offset_std=0.008,
    trunk_mass_offset=0.15,
    trunk_com_offset=(0.008, 0.004, 0.0),
    foot_friction=0.8,
    friction_jitter=0.1,
    contact_timeconst=0.015,
    contact_dampratio=0.8,
    init_joint_noise=0.008,
    init_tilt_noise=0.008,
    gyro_noise=0.002,
    gyro_bias_std=0.01,
    acc_noise=0.08,
    acc_bias_std=0.03,
)

WORLDS: dict[str, WorldConfig] = {"sim": SIM_WORLD, "proxy": PROXY_WORLD}

#: Where the shipped world files live (``<name>.toml``; docs/SIM.md "Reality gallery").
WORLDS_DIR = Path(__file__).resolve().parent / "worlds"


def shipped_worlds() -> list[str]:
    """The names of all shipped worlds: ``sim``, ``proxy`` and the world files of :data:`WORLDS_DIR`."""
    files = sorted(p.stem for p in WORLDS_DIR.glob("*.toml")) if WORLDS_DIR.is_dir() else []
    return list(WORLDS) + [f for f in files if f not in WORLDS]


def get_world(name: str | Path | WorldConfig, overrides: dict[str, Any] | None = None,
              source: str = "<overrides>") -> WorldConfig:
    """The world ``name`` (``sim``, ``proxy``, a shipped world file's name or the path of a world TOML),
    optionally with overrides. An override ``base`` (a world name or a world TOML's path) replaces ``name``:
    that is how a config's ``[real.world] base = "proxy_lab"`` picks a shipped reality."""
    overrides = dict(overrides or {})
    if "base" in overrides:
        name = overrides.pop("base")
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{source}: world.base must be a world name ({', '.join(shipped_worlds())}) or the "
                              f"path of a world TOML, got {name!r}")
    w = _resolve(name, source, ())
    return w.with_overrides(overrides, source) if overrides else w


def _resolve(name: str | Path | WorldConfig, source: str, chain: tuple[str, ...]) -> WorldConfig:
    if isinstance(name, WorldConfig):
        return name
    key = str(name)
    if key in WORLDS:
        return WORLDS[key]
    if key in chain:
        raise ConfigError(f"{source}: world {key!r} extends itself (base chain: {' -> '.join((*chain, key))})")
    shipped = WORLDS_DIR / f"{key}.toml"
    if "/" not in key and not key.endswith(".toml") and shipped.is_file():
        return _load(shipped, "sim", (*chain, key))
    p = Path(key)
    if p.suffix == ".toml":
        if not p.is_file():
            raise ConfigError(f"{source}: world file {key!r} not found")
        return _load(p, "proxy", (*chain, key))
    raise ConfigError(f"{source}: unknown world {key!r}; known: {', '.join(shipped_worlds())} (or the path of a "
                      "world TOML)")


def load_world_toml(path: str | Path, base: str = "proxy") -> WorldConfig:
    """Load a world from a TOML file: top-level keys (or a ``[world]`` table) override world ``base`` (the
    file's own ``base`` key wins: a world name, or a world TOML relative to this file)."""
    return _load(Path(path), base, (str(path),))


def _load(path: Path, base: str, chain: tuple[str, ...]) -> WorldConfig:
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read world config: {exc}") from None
    data = data.get("world", data)
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: [world] must be a table, got {data!r}")
    data = dict(data)
    base = data.pop("base", base)
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{path}: base = {base!r}: expected a world name ({', '.join(shipped_worlds())}) or the "
                          "path of a world TOML")
    if base.endswith(".toml") and not Path(base).is_absolute():
        base = str(path.parent / base)  # a world file relative to this one
    robot = data.get("robot")
    if isinstance(robot, str) and not Path(robot).is_absolute() and (path.parent / robot).is_dir():
        data["robot"] = str((path.parent / robot).resolve())  # a robot directory relative to the TOML file
    w = _resolve(base, str(path), chain)
    return w.with_overrides(data, source=str(path)) if data else w
