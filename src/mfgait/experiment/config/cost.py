"""``[cost]``: the penalty (thesis Eq. 5.6) and its scale, the fall handling (5.11, 5.12) and the trial protocol
(Sec. 6.1)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mfgait.bo.choices import FALL_MODES
from mfgait.cost.penalty import Penalty
from mfgait.experiment.config.table import Table
from mfgait.sim.protocol import TrialConfig

THESIS_DEFAULT_COST = 16.28  # the thesis's real cost of the hand-tuned gains (Sec. 6.2.3), the unit of s and psi_J
THESIS_S = Penalty.s  # the thesis's penalty magnitude s (Fig. 5.2)
THESIS_PSI_J = 25.0  # and its admissible distance psi_J
S_RATIO = THESIS_S / THESIS_DEFAULT_COST
PSI_J_RATIO = THESIS_PSI_J / THESIS_DEFAULT_COST


@dataclass
class CostConfig:
    """[cost]: penalty (5.6), fall clip (5.11, 5.12) and the trial protocol (Sec. 6.1).

    ``s`` and ``psi_j`` are the resolved values: given absolutely, or ``s_ratio`` / ``psi_j_ratio`` times
    ``default_cost`` (the real cost of the default gains, measured by ``mfgait calibrate``); without a
    default cost the ratios apply to the thesis's 16.28 (its own units: s = 7.5, psi_J = 25).
    ``scaled_by`` says which: ``"default_cost"``, ``"thesis"`` or ``"absolute"`` (both given absolutely).
    """

    s: float = THESIS_S
    gamma: float = Penalty.gamma
    lam: float = Penalty.lam
    theta_max: list[float] | None = None  # None: the upper bounds
    psi_j: float = THESIS_PSI_J
    s_ratio: float = S_RATIO
    psi_j_ratio: float = PSI_J_RATIO
    default_cost: float | None = None
    scaled_by: str = "thesis"
    absolute: tuple[str, ...] = ()  # the keys among s, psi_j given absolutely (not scaled by default_cost)
    walk_in_place: float = TrialConfig.walk_in_place
    walk_forward: float = TrialConfig.walk_forward
    falls: str = "constraint"  # "constraint": a fall is a learned constraint (cost unknown); "clip": J_max (5.12)


def parse_cost(data: Any, path: Path, n_parameters: int) -> CostConfig:
    d = CostConfig()
    ct = Table(path, "cost", data)
    cost = CostConfig(
        gamma=ct.number("gamma", d.gamma, positive=True),
        lam=ct.number("lambda", d.lam, nonneg=True),
        theta_max=ct.finite_list("theta_max", n_parameters, positive=True),
        walk_in_place=ct.number("walk_in_place", d.walk_in_place, nonneg=True),
        walk_forward=ct.number("walk_forward", d.walk_forward, positive=True),
        falls=ct.string("falls", d.falls, FALL_MODES),
    )
    _penalty_scale(ct, cost)
    if cost.lam > 1:
        raise ct.error("lambda", cost.lam, "must be in [0, 1] (Eq. 5.6)")
    ct.finish()
    return cost


def scale_penalty(cost: CostConfig, default_cost: float) -> None:
    """Set ``default_cost`` and the s, psi_J not given absolutely to ratio x default_cost (calibrate)."""
    cost.default_cost = float(default_cost)
    if "s" not in cost.absolute:
        cost.s = cost.s_ratio * cost.default_cost
    if "psi_j" not in cost.absolute:
        cost.psi_j = cost.psi_j_ratio * cost.default_cost
    cost.scaled_by = "absolute" if len(cost.absolute) == 2 else "default_cost"


def _penalty_scale(ct: Table, cost: CostConfig) -> None:
    """Resolve s and psi_J: absolute, or ratio x default_cost (the measured real cost at the default gains)."""
    cost.default_cost = ct.number("default_cost", None, positive=True)
    absolute = []
    for key, ratio_key, thesis_ratio in (("s", "s_ratio", S_RATIO), ("psi_j", "psi_j_ratio", PSI_J_RATIO)):
        if ct.has(key) and ct.has(ratio_key):
            raise ct.error(ratio_key, ct.data[ratio_key], f"give either {key} (absolute) or {ratio_key} (times "
                                                          "default_cost), not both")
        ratio = ct.number(ratio_key, thesis_ratio, nonneg=(key == "s"), positive=(key == "psi_j"))
        setattr(cost, ratio_key, ratio)
        if ct.has(key):
            setattr(cost, key, ct.number(key, None, nonneg=(key == "s"), positive=(key == "psi_j")))
            absolute.append(key)
        else:
            setattr(cost, key, ratio * (cost.default_cost if cost.default_cost is not None else THESIS_DEFAULT_COST))
    cost.absolute = tuple(absolute)
    if len(absolute) == 2:
        cost.scaled_by = "absolute"
    elif cost.default_cost is not None:
        cost.scaled_by = "default_cost"
    else:
        cost.scaled_by = "thesis"
