"""``--set SECTION.KEY=VALUE``: single config values given on the command line, set into the parsed TOML
document before it is validated (so they are checked like the file's own values)."""

from __future__ import annotations

import copy
import tomllib
from collections.abc import Sequence
from typing import Any

from mfgait.errors import ConfigError


def apply_overrides(data: dict, overrides: Sequence[str]) -> dict:
    """``data`` with each ``KEY=VALUE`` set, KEY a TOML dotted key of at least two parts (``safety.p_fall_real``,
    ``sim.world.friction``, ``parameters."FootAngleY.P"`` for a gain name with its dot).

    VALUE is read as a TOML value (``0.01``, ``true``, ``[0.0, 1.5]``, ``"operator"``); what is not valid TOML is
    taken as a string (``real.backend=operator``). The result is validated like the file itself, so an unknown
    key or a bad value is refused with the key's name."""
    out = copy.deepcopy(data)
    for item in overrides:
        key, sep, text = item.partition("=")
        path = _key_path(key.strip()) if sep else None
        if path is None or len(path) < 2:
            raise ConfigError(f"--set {item!r}: expected SECTION.KEY=VALUE, e.g. safety.p_fall_real=0.01")
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        table = out
        for k in path[:-1]:
            table = table.setdefault(k, {})
            if not isinstance(table, dict):
                raise ConfigError(f"--set {item!r}: {k!r} is a value in the config, not a table")
        table[path[-1]] = value
    return out


def _key_path(key: str) -> list[str] | None:
    """The parts of a TOML dotted key (quoted parts may hold dots), or None if it is not one."""
    if not key or "\n" in key:
        return None
    try:
        d: Any = tomllib.loads(f"{key} = 0")
    except tomllib.TOMLDecodeError:
        return None
    path = []
    while isinstance(d, dict):
        (k, d), = d.items()
        path.append(k)
    return path
