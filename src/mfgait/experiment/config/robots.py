"""The robot of an experiment (``[sim] robot``, the CLI's ``--robot``) in both worlds, and the check that each
world's expected angles are its robot's (mfgait.sim.checks; imported inside the functions, see
:mod:`mfgait.experiment.config.worlds`)."""

from __future__ import annotations

from pathlib import Path

from mfgait.experiment.config.real import RealConfig
from mfgait.experiment.config.sim import SimConfig


def set_robot(sim: SimConfig, real: RealConfig, robot: str, where: str, base: Path | None = None,
              force: bool = False) -> None:
    """Use ``robot`` (a shipped name, or a directory relative to ``base``) in the sim and the proxy world
    (``world.robot`` of both, unless a world table sets its own or ``force``). Raises ConfigError for a bad
    robot."""
    from mfgait.sim.checks import resolve_robot

    robot = resolve_robot(robot, where, base)
    sim.robot = robot
    for w in (sim.world, real.world):
        if force:
            w["robot"] = robot
        else:
            w.setdefault("robot", robot)
    if force:
        check_world_robots(sim, real, f"{where} {robot}: [sim] world", f"{where} {robot}: [real] world")


def check_world_robots(sim: SimConfig, real: RealConfig, where_sim: str, where_real: str) -> None:
    """A world's own expected angles must be those of the robot it runs (ConfigError now, not at the first trial)."""
    for where, w, default in ((where_sim, sim.world, "sim"), (where_real, real.world, "proxy")):
        if "base" in w or "expected" in w:
            from mfgait.sim.checks import check_world_robot

            check_world_robot(default, w, where)
