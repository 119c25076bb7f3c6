"""``[stop]``: the KLD stop rule with its filter (thesis Eqs. 5.14, 5.15) and the hard budgets."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mfgait.bo.stopping import FILTER_FORMS as KLD_FILTERS
from mfgait.bo.stopping import StopRule
from mfgait.errors import ConfigError
from mfgait.experiment.config.table import Table


@dataclass
class StopConfig:
    """[stop]: KLD threshold with its filter (5.14, 5.15) and hard budgets."""

    eps_kld: float | None = 0.01
    v: float = StopRule.v
    min_iter: int = StopRule.min_iter
    min_real: int = StopRule.min_real  # the KLD stop waits for this many real experiments (two-source studies)
    max_iter: int | None = 100
    max_real: int | None = 20
    max_cost: float | None = None
    filter: str = StopRule.filter  # "smooth": weight v on the previous filtered KLD; "literal": (5.15) as printed


def parse_stop(data: Any, path: Path) -> StopConfig:
    d = StopConfig()
    sp = Table(path, "stop", data)
    stop = StopConfig(
        eps_kld=sp.number("eps_kld", d.eps_kld, positive=True, allow_none=True),
        v=sp.number("v", d.v),
        min_iter=sp.integer("min_iter", d.min_iter),
        min_real=sp.integer("min_real", d.min_real, minimum=0),
        max_iter=sp.integer("max_iter", d.max_iter, minimum=1, allow_none=True),
        max_real=sp.integer("max_real", d.max_real, minimum=1, allow_none=True),
        max_cost=sp.number("max_cost", d.max_cost, positive=True, allow_none=True),
        filter=sp.string("filter", d.filter, KLD_FILTERS),
    )
    if not 0.0 < stop.v < 1.0:
        raise sp.error("v", stop.v, "the KLD filter velocity must be in (0, 1) (Eq. 5.15)")
    if stop.eps_kld is None and stop.max_iter is None and stop.max_real is None and stop.max_cost is None:
        raise ConfigError(f"{path}: [stop]: no stop criterion left (set eps_kld, max_iter, max_real or max_cost)")
    if stop.max_iter is not None and stop.max_real is not None and stop.max_real > stop.max_iter:
        raise sp.error("max_real", stop.max_real, f"exceeds max_iter = {stop.max_iter}")
    sp.finish()
    return stop
