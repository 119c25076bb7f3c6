"""Termination criteria, thesis Sec. 5.3.

The expected KL divergence of an iteration is the expected change of entropy of p_min at the chosen
query, E[dH(theta_t)]. It is smoothed by the saturated filter (5.14), (5.15) (by default with the weight
v on the previous filtered value, as the thesis's text means; see :func:`kld_filter_update`); the study stops when the
filtered value falls below ``eps_kld`` after a minimum number of iterations, or when a hard budget
(iterations, real experiments, total cost) is used up. The reason for a stop is returned as text.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

FILTER_FORMS = ("smooth", "literal")


def kld_filter_update(previous: float | None, raw: float, v: float, form: str = "smooth") -> float:
    """One step of the saturated KLD filter.

    ``KLD_1 = E[dH(theta_1)]`` (5.14) when there is no previous value, otherwise

    - ``form="smooth"`` (default): ``KLD_t = v KLD_{t-1} + (1 - v) E[dH(theta_t)]``, the weight ``v`` on
      the previous filtered value. This is what the thesis's text and Fig. 5.3 describe (the filter smooths
      outliers out, so one small raw value cannot stop the run early, and "the filter saturates");
    - ``form="literal"``: (5.15) as printed, ``KLD_t = (1 - v) KLD_{t-1} + v E[dH(theta_t)]``, which with
      the thesis's v = 0.9 gives the newest raw value the weight 0.9 (the filtered curve follows the raw
      one).

    Velocity factor ``0 < v < 1``.
    """
    if not 0.0 < v < 1.0:
        raise ValueError(f"KLD filter velocity v must be in (0, 1), got {v}")
    if not math.isfinite(raw):
        raise ValueError(f"expected KL divergence must be finite, got {raw}")
    if form not in FILTER_FORMS:
        raise ValueError(f"KLD filter form must be one of {', '.join(FILTER_FORMS)}, got {form!r}")
    if previous is None:
        return float(raw)
    w_prev = v if form == "smooth" else 1.0 - v
    return float(w_prev * previous + (1.0 - w_prev) * raw)


def kld_filter(values: list[float], v: float, form: str = "smooth") -> list[float]:
    """The filtered sequence KLD_1..KLD_T for raw values E[dH(theta_1)]..E[dH(theta_T)]."""
    out: list[float] = []
    prev: float | None = None
    for raw in values:
        prev = kld_filter_update(prev, raw, v, form)
        out.append(prev)
    return out


@dataclass
class StopRule:
    """A composition of termination criteria (Sec. 5.3). ``None`` disables a criterion.

    eps_kld: stop when the filtered KLD is below this threshold ...
    min_iter: ... but only after this many iterations (the filter is not saturated at first),
    min_real: ... and, in a study with a real source, only after this many real experiments. Before its first
    one, a two-source study's belief about the *real* optimum is the simulation's and the sim-to-real prior's:
    a small KLD then says that the simulations the study may still make teach little (e.g. while the fall
    constraint allows no real trial), not that the real optimum is found, and the stop would end a study
    that never tried the robot with an untried recommendation.
    v: the filter's velocity factor (thesis: 0.9).
    filter: ``"smooth"`` (weight v on the previous filtered value, the thesis's stated intent) or
    ``"literal"`` ((5.15) as printed); see :func:`kld_filter_update`.
    max_iter, max_real, max_cost: hard budgets on iterations, real experiments and total cost.
    """

    eps_kld: float | None = None
    min_iter: int = 10
    min_real: int = 1
    v: float = 0.9
    max_iter: int | None = None
    max_real: int | None = None
    max_cost: float | None = None
    filter: str = "smooth"

    def __post_init__(self) -> None:
        if self.filter not in FILTER_FORMS:
            raise ValueError(f"stop rule: filter must be one of {', '.join(FILTER_FORMS)}, got {self.filter!r}")
        if not 0.0 < self.v < 1.0:
            raise ValueError(f"stop rule: v must be in (0, 1), got {self.v}")
        if self.eps_kld is not None and not self.eps_kld > 0:
            raise ValueError(f"stop rule: eps_kld must be > 0, got {self.eps_kld}")
        for name in ("min_iter", "min_real", "max_iter", "max_real"):
            val = getattr(self, name)
            if val is not None and (int(val) != val or val < 0):
                raise ValueError(f"stop rule: {name} must be a non-negative integer, got {val}")
        if self.max_cost is not None and not self.max_cost > 0:
            raise ValueError(f"stop rule: max_cost must be > 0, got {self.max_cost}")

    def check(self, n_iter: int, n_real: int, total_cost: float, kld_filtered: float | None,
              real_source: bool = True) -> str | None:
        """The reason to stop now, or ``None`` to go on; ``real_source``: the study has a real source (then the
        KLD stop waits for ``min_real`` real experiments)."""
        if self.max_iter is not None and n_iter >= self.max_iter:
            return f"max_iter reached ({n_iter} >= {self.max_iter})"
        if self.max_real is not None and n_real >= self.max_real:
            return f"max_real reached ({n_real} real experiments >= {self.max_real})"
        if self.max_cost is not None and total_cost >= self.max_cost:
            return f"max_cost reached (total cost {total_cost:g} >= {self.max_cost:g})"
        if (
            self.eps_kld is not None
            and kld_filtered is not None
            and n_iter >= self.min_iter
            and (not real_source or n_real >= self.min_real)
            and kld_filtered < self.eps_kld
        ):
            return f"KLD below threshold (filtered KLD {kld_filtered:.4g} < {self.eps_kld:g} after {n_iter} iterations)"
        return None

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> StopRule:
        return cls(**d)
