"""Checks of the worlds and robots a configuration names, made when it is read (a clear ConfigError naming
where the value came from, instead of a failure at the first trial)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mfgait.errors import ConfigError
from mfgait.sim.disturbances import PROTOCOLS
from mfgait.sim.imu import IMU_MODES
from mfgait.sim.robot_description import load_robot, shipped_robots
from mfgait.sim.world import WorldConfig, get_world

#: the sensing and protocol choices a world takes as its ``imu`` and ``protocol`` keys
WORLD_CHOICES: dict[str, tuple[str, ...]] = {"imu": tuple(IMU_MODES), "protocol": tuple(PROTOCOLS)}


def check_world(default: str, overrides: dict[str, Any], where: str) -> WorldConfig:
    """The world ``default`` with ``overrides`` (which may name a ``base``); a bad world fails, named by ``where``."""
    return get_world(default, overrides, source=where)


def check_world_robot(default: str, overrides: dict[str, Any], where: str) -> None:
    """A world's own expected angles (a ``base`` world or an ``expected`` table) must be those of the robot it
    runs."""
    if "base" in overrides or "expected" in overrides:
        world = get_world(default, overrides, source=where)
        rd = load_robot(world.robot)
        try:
            world.expected_for(rd.name, rd.expected)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None


def resolve_robot(robot: str, where: str, base: Path | None = None) -> str:
    """``robot`` as a shipped name or a robot directory (a relative one is taken relative to ``base`` if it exists
    there), checked by loading it."""
    if not robot:
        raise ConfigError(f"{where} = {robot!r}: expected a robot name or a directory")
    if robot not in shipped_robots() and base is not None and not Path(robot).is_absolute():
        robot = str((base / robot).resolve()) if (base / robot).exists() else robot
    try:
        load_robot(robot)
    except ConfigError as exc:
        raise ConfigError(f"{where} = {robot!r}: {exc}") from None
    return robot
