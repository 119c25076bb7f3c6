"""``[calibrate]`` (how many evaluations ``mfgait calibrate`` makes, thesis Sec. 5.2) and the calibration file
it writes next to the config, ``<config>.calibration.toml`` (a ``[model]`` table and ``[cost] default_cost``),
which :func:`mfgait.experiment.config.load_config` merges over the config's own values."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mfgait.errors import ConfigError
from mfgait.experiment.config.table import Table

#: the [model] keys a calibration file may set
CALIBRATION_KEYS = ("mu_sim", "mu_eps", "noise_sim", "noise_real", "s_tot")


@dataclass
class CalibrateConfig:
    """[calibrate]: how many evaluations ``mfgait calibrate`` makes (Sec. 5.2)."""

    sim_evals: int = 5
    real_evals: int = 5
    spread_evals: int = 8  # sim evaluations at random points in the box, for the signal std


def parse_calibrate(data: Any, path: Path) -> CalibrateConfig:
    d = CalibrateConfig()
    ca = Table(path, "calibrate", data)
    calibrate = CalibrateConfig(
        sim_evals=ca.integer("sim_evals", d.sim_evals, minimum=2),
        real_evals=ca.integer("real_evals", d.real_evals, minimum=2),
        spread_evals=ca.integer("spread_evals", d.spread_evals, minimum=0),
    )
    ca.finish()
    return calibrate


def calibration_path_for(config_path: str | Path) -> Path:
    """Where ``mfgait calibrate`` writes, and ``mfgait learn`` reads, a config's calibration."""
    p = Path(config_path)
    return p.with_name(p.stem + ".calibration.toml")


def merge_calibration(data: dict, cal: Path) -> dict:
    """``data`` (a parsed config) with the calibration file ``cal``'s [model] and [cost] values over its own."""
    try:
        with cal.open("rb") as fh:
            cdata = tomllib.load(fh)
    except (tomllib.TOMLDecodeError, OSError) as exc:
        raise ConfigError(f"{cal}: cannot read the calibration file: {exc}") from None
    top = Table(cal, "calibration", {k: v for k, v in cdata.items() if k not in ("model", "cost")})
    top.raw("measured")
    top.finish()
    model = Table(cal, "model", cdata.get("model", {}))
    for key in CALIBRATION_KEYS:
        model.number(key, None)
    model.finish()
    cost = Table(cal, "cost", cdata.get("cost", {}))
    cost.number("default_cost", None, positive=True)
    cost.finish()
    merged: dict[str, Any] = dict(data)
    merged["model"] = {**dict(data.get("model", {})), **cdata.get("model", {})}
    if cdata.get("cost"):
        merged["cost"] = {**dict(data.get("cost", {})), **cdata["cost"]}
    return merged
