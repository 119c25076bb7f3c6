"""``[parameters]`` (the learned gains and their bounds) and ``[fixed_gains]`` (gains held at a value)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mfgait.errors import ConfigError
from mfgait.experiment.config.experiment import PLANES
from mfgait.experiment.config.table import Table, quote, show
from mfgait.gait.feedback import ACTIONS, GAIN_NAMES


@dataclass(frozen=True)
class Parameter:
    """One learned gain: its name, bounds and (optional) default value used by calibrate."""

    name: str
    low: float
    high: float
    default: float | None = None


def check_gain_name(t: Table, name: str, value: Any) -> None:
    if name not in GAIN_NAMES:
        raise ConfigError(
            f"{t.where(quote(name))} = {show(value)}: unknown gain name {name!r} "
            f"(gains are {{Action}}{{X|Y}}.{{P|I|D}} with Action in {', '.join(ACTIONS)}; e.g. 'FootAngleY.P')"
        )


def parse_parameters(data: Any, path: Path, plane: str) -> list[Parameter]:
    pt = Table(path, "parameters", data)
    if not pt.data:
        raise ConfigError(f"{path}: [parameters] is empty; name at least one gain with its [low, high] bounds")
    parameters: list[Parameter] = []
    for gname, spec in pt.data.items():
        pt.used.add(gname)
        check_gain_name(pt, gname, spec)
        parameters.append(_parse_parameter(pt, gname, spec, plane))
    return parameters


def parse_fixed_gains(data: Any, path: Path, learned: list[Parameter]) -> dict[str, float]:
    ft = Table(path, "fixed_gains", data)
    names = {p.name for p in learned}
    fixed: dict[str, float] = {}
    for gname, value in ft.data.items():
        ft.used.add(gname)
        check_gain_name(ft, gname, value)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(float(value)):
            raise ConfigError(f"{ft.where(quote(gname))} = {show(value)}: expected a finite number")
        if gname in names:
            raise ConfigError(f"{ft.where(quote(gname))} = {show(value)}: {gname} is also a learned parameter")
        fixed[gname] = float(value)
    return fixed


def _parse_parameter(pt: Table, gname: str, spec: Any, plane: str) -> Parameter:
    key = pt.where(quote(gname))
    default = None
    if isinstance(spec, dict):
        extra = sorted(set(spec) - {"bounds", "default"})
        if extra:
            raise ConfigError(f"{key}.{extra[0]} = {show(spec[extra[0]])}: unknown key (known: bounds, default)")
        if "bounds" not in spec:
            raise ConfigError(f"{key} = {show(spec)}: missing 'bounds = [low, high]'")
        default = spec.get("default")
        if default is not None and (isinstance(default, bool) or not isinstance(default, int | float)):
            raise ConfigError(f"{key}.default = {show(default)}: expected a number")
        bounds = spec["bounds"]
    else:
        bounds = spec
    if (
        not isinstance(bounds, list)
        or len(bounds) != 2
        or not all(isinstance(b, int | float) and not isinstance(b, bool) for b in bounds)
    ):
        raise ConfigError(f"{key} = {show(bounds)}: expected bounds [low, high] (two numbers)")
    low, high = float(bounds[0]), float(bounds[1])
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ConfigError(f"{key} = {show(bounds)}: bounds must be finite")
    if not low < high:
        raise ConfigError(f"{key} = {show(bounds)}: low must be < high")
    if default is not None:
        default = float(default)
        if not (math.isfinite(default) and low <= default <= high):
            raise ConfigError(f"{key}.default = {show(default)}: must lie within the bounds [{low:g}, {high:g}]")
    gplane = gname.split(".")[0][-1]  # the X or Y of {Action}{X|Y}.{P|I|D}
    if gplane != PLANES[plane]:
        raise ConfigError(
            f"{key} = {show(spec)}: gain of the {'sagittal' if gplane == 'Y' else 'lateral'} plane in a "
            f"{plane} experiment (the cost is measured in one plane, Sec. 5.1: use {PLANES[plane]}-plane gains)"
        )
    return Parameter(gname, low, high, default)
