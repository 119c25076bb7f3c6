"""``[safety]``: the thresholds of the fall constraint (mfgait.bo.safety)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mfgait.bo.options import ModelOptions  # light: no scipy (FallSpec in mfgait.bo.fall_spec)
from mfgait.experiment.config.table import Table


@dataclass
class SafetyConfig:
    """[safety]: the fall constraint (``[cost] falls = "constraint"``): a real trial only where the predicted
    P_real(fall) <= p_fall_real; the recommendation only where P_real(fall) <= p_fall_recommend; with
    robustness probes ([sim] probes) both also need P_probe(fall) <= p_probe_fall (mfgait.bo.safety); Entropy
    Search's representers only where P_real(fall) <= p_safe."""

    p_fall_real: float = ModelOptions.p_fall_real  # the fall constraint's thresholds are bo's (mfgait.bo.options)
    p_fall_recommend: float = ModelOptions.p_fall_recommend
    p_probe_fall: float = ModelOptions.p_probe_fall
    p_safe: float = ModelOptions.p_safe
    fit_fall_model: bool = False  # type-II MAP fit of the fall classifier's lengthscales (mfgait.bo.fall_fit)
    # expected real falls over the whole study (mfgait.bo.fall_budget; why 0.5: docs/config.md); None ("none"):
    # the per-trial gate p_fall_real alone, as before the budget
    fall_budget: float | None = 0.5
    fit_fall_error: bool = True  # fit the fall classifier's sim-to-real error latent (mfgait.bo.fall_error_fit)


def parse_safety(data: Any, path: Path) -> SafetyConfig:
    d = SafetyConfig()
    sf = Table(path, "safety", data)
    safety = SafetyConfig(p_fall_real=sf.number("p_fall_real", d.p_fall_real, positive=True),
                          p_fall_recommend=sf.number("p_fall_recommend", d.p_fall_recommend, positive=True),
                          p_probe_fall=sf.number("p_probe_fall", d.p_probe_fall, positive=True),
                          p_safe=sf.number("p_safe", d.p_safe, positive=True),
                          fit_fall_model=sf.boolean("fit_fall_model", d.fit_fall_model),
                          fall_budget=sf.number("fall_budget", d.fall_budget, positive=True, allow_none=True),
                          fit_fall_error=sf.boolean("fit_fall_error", d.fit_fall_error))
    for key in ("p_fall_real", "p_fall_recommend", "p_probe_fall", "p_safe"):
        if getattr(safety, key) > 1.0:
            raise sf.error(key, getattr(safety, key), "a probability must be in (0, 1]")
    sf.finish()
    return safety
