"""The world keys of ``[sim]`` and ``[real]``: the ``world`` table (or a world's name) and the ``imu`` /
``protocol`` shorthands; the worlds are checked by :mod:`mfgait.sim.checks` when the config is read.

mfgait.sim is imported inside the functions: it loads MuJoCo, which reading a config without a world
(``[sim] runner``, a study's stored config) does not need.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mfgait.experiment.config.table import Table, show


def sensing_and_protocol(t: Table, world: dict[str, Any]) -> dict[str, Any]:
    """``imu = "estimator" | "true+noise"`` and ``protocol = "robustness"`` of [sim] / [real]: world keys
    (mfgait.sim.imu, mfgait.sim.disturbances), merged into the table's world overrides."""
    from mfgait.sim.checks import WORLD_CHOICES

    for key, choices in WORLD_CHOICES.items():
        value = t.string(key, None, choices)
        if value is not None:
            if key in world and world[key] != value:
                raise t.error(key, value, f"conflicts with {t.name}.world.{key} = {show(world[key])}")
            world = {key: value, **world}
    return world


def world_table(t: Table, base_dir: Path) -> dict[str, Any]:
    """``world``: a table of world overrides, or a string naming the world (a shipped world such as
    ``"proxy_lab"`` or a world TOML), the same as ``{base = "..."}``. A ``base`` that is a TOML path is taken
    relative to the config file (mfgait.sim.world.get_world)."""
    value = t.data.get("world")
    if isinstance(value, str):
        t.used.add("world")
        world: dict[str, Any] = {"base": value}
    else:
        world = t.table("world")
    base = world.get("base")
    if isinstance(base, str) and base.endswith(".toml") and not Path(base).is_absolute():
        world["base"] = str((base_dir / base).resolve())
    if "base" in world:
        from mfgait.sim.checks import check_world

        check_world("sim", {"base": world["base"]}, t.where("world"))  # a bad world fails here, named
    return world
