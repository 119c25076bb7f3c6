"""``[sources]``: the cost u of one evaluation of each source (thesis Sec. 4.3) and MF-ES's source rule."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mfgait.bo.choices import SOURCE_RULES
from mfgait.bo.options import MFESOptions
from mfgait.errors import ConfigError
from mfgait.experiment.config.table import Table


@dataclass
class SourcesConfig:
    """[sources]: ``costs`` {"sim": u_sim, "real": u_real} (both required) and ``rule``."""

    costs: dict[str, float] = field(default_factory=dict)
    rule: str = MFESOptions.source_rule  # MF-ES's source rule (mfgait.bo.methods.MultiFidelityES)


def parse_sources(data: Any, path: Path) -> SourcesConfig:
    d = SourcesConfig()
    so = Table(path, "sources", data)
    costs = {}
    for src in ("sim", "real"):
        if not so.has(src):
            raise ConfigError(
                f"{path}: [sources] {src}: missing source cost u_{src} (time per evaluation, e.g. {src} = 1.0)"
            )
        costs[src] = so.number(src, None, positive=True)
    sources = SourcesConfig(costs=costs, rule=so.string("rule", d.rule, SOURCE_RULES))
    so.finish()
    return sources
