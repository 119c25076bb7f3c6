"""A fall budget per study: the expected number of real falls a lab accepts, spent trial by trial.

After Marco, von Rohr, Baumann, Hernandez-Lobato and Trimpe, "Excursion search for constrained Bayesian
optimization under a limited budget of failures" (arXiv:2005.07443, 2020): there a budget B of failures over
T iterations is spent by a controller on the required probability of safety, driven by the remaining budget
per remaining iteration (their Delta B / Delta T) and pulled towards caution by each failure. Here the same
quantities set an explicit per-trial risk limit on the predicted real fall probability ``p(x) = P_real(fall |
x)`` of the fall classifier (:mod:`mfgait.bo.fall_model`):

- **Spent** (:func:`spent`): ``S = sum_i p_i`` over the real trials made, each ``p_i`` the prediction stored
  when the trial was proposed (its expected contribution to the falls), plus the falls' *surprise* when the
  fall check (:mod:`mfgait.bo.fall_calibration`) shows the model under-predicts: then the observed falls
  ``k`` replace the expectation, ``S = sum_i p_i + (k - sum_i p_i)``. A calibrated model's falls cost their
  predictions; a model the robot contradicts pays for what really happened.
- **Even share** (:func:`even_share`): ``a = (B - S) / R`` with ``R`` the real trials left (at least 1), the
  risk each remaining trial may take if all are equally useful.
- **Risk limit of a trial** (:func:`risk_limit`): ``rho(x) = min(cap, B - S, a * I(x) / I_ref)`` with ``I(x)``
  what the trial is expected to teach (the Entropy Search gain dH_real(x), 4.18) and ``I_ref`` the largest
  gain among the candidates the even share allows (``p <= a``): a trial that teaches twice as much as the
  best even-share trial may take twice the risk, one that teaches less takes less; never more than is left,
  nor more than the optional per-trial ``cap`` (``[safety] p_fall_real``). Without such a candidate
  (``I_ref`` undefined) ``rho = min(cap, B - S, a)``.
- **Spent budget** (``B - S <= p_certain``): real trials only where the model is nearly certain the robot
  walks, ``rho = p_certain = 0.1 B / R_0`` (``R_0`` the study's real trials, :func:`certain`): all the
  trials of a study at that level together add at most a tenth of the budget.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mfgait.bo.fall_calibration import check

CERTAIN_SHARE = 0.1  # the share of the budget all trials at the "nearly certain" level may add together
DEFAULT_HORIZON = 20  # real trials assumed left when no stop rule bounds them (the examples' max_real)


@dataclass(frozen=True)
class BudgetState:
    """The budget ``budget`` (expected real falls over the study), what is ``spent`` (predicted falls of the
    real trials made plus any surprise), the ``surprise`` part, the real trials made (``n``), the falls
    observed, the real trials ``left`` (at least 1), and the "nearly certain" level ``p_certain``."""

    budget: float
    spent: float
    surprise: float
    n: int
    falls: int
    left: int
    p_certain: float

    @property
    def remaining(self) -> float:
        return max(0.0, self.budget - self.spent)

    @property
    def exhausted(self) -> bool:
        return self.remaining <= self.p_certain

    @property
    def share(self) -> float:
        """The even share ``a`` of the remaining budget per real trial left (``p_certain`` when exhausted)."""
        return self.p_certain if self.exhausted else even_share(self.remaining, self.left)

    def to_dict(self) -> dict:
        return {"budget": self.budget, "spent": self.spent, "surprise": self.surprise, "remaining": self.remaining,
                "n": self.n, "falls": self.falls, "left": self.left, "share": self.share,
                "p_certain": self.p_certain, "exhausted": self.exhausted}

    @classmethod
    def from_dict(cls, d: dict) -> BudgetState:
        return cls(float(d["budget"]), float(d["spent"]), float(d["surprise"]), int(d["n"]), int(d["falls"]),
                   int(d["left"]), float(d["p_certain"]))


def spent(p_fall: np.ndarray, fell: np.ndarray) -> tuple[float, float]:
    """``(S, surprise)`` of the real trials with stored predictions ``p_fall`` and outcomes ``fell`` (module
    docstring): ``S = sum p + surprise``, ``surprise = k - sum p`` if the fall check under-predicts, else 0."""
    c = check(p_fall, fell)
    surprise = max(0.0, c.observed - c.expected) if c.under_predicts else 0.0
    return c.expected + surprise, surprise


def even_share(remaining: float, left: int) -> float:
    """``a = remaining / max(1, left)``."""
    return max(0.0, float(remaining)) / max(1, int(left))


def certain(budget: float, horizon: int) -> float:
    """``p_certain = CERTAIN_SHARE * budget / max(1, horizon)``."""
    return CERTAIN_SHARE * float(budget) / max(1, int(horizon))


def state(budget: float, p_fall: np.ndarray, fell: np.ndarray, left: int | None, horizon: int | None) -> BudgetState:
    """The budget's state after the real trials (``p_fall``, ``fell``), with ``left`` real trials to go and
    ``horizon`` real trials in the whole study (None: :data:`DEFAULT_HORIZON`)."""
    if not (np.isfinite(budget) and budget > 0):
        raise ValueError(f"fall budget must be > 0, got {budget!r}")
    p = np.asarray(p_fall, dtype=float).reshape(-1)
    f = np.asarray(fell, dtype=bool).reshape(-1)
    s, surprise = spent(p, f)
    h = DEFAULT_HORIZON if horizon is None else max(1, int(horizon))
    lft = max(0, h - p.size) if left is None else max(0, int(left))
    return BudgetState(float(budget), s, surprise, int(p.size), int(f.sum()), lft, certain(budget, h))


def reference(st: BudgetState, info: np.ndarray, p: np.ndarray) -> float | None:
    """``I_ref``: the largest ``info`` among the candidates with ``p <= a`` (None without one, or when the
    budget is spent)."""
    info = np.asarray(info, dtype=float).reshape(-1)
    ok = np.asarray(p, dtype=float).reshape(-1) <= st.share
    if st.exhausted or not np.any(ok) or not np.nanmax(info[ok]) > 0:
        return None
    return float(np.nanmax(info[ok]))


def risk_limit(st: BudgetState, info: np.ndarray, ref: float | None, cap: float | None = None) -> np.ndarray:
    """``rho(x)`` (module docstring) for candidates with expected information ``info`` (dH_real), given
    ``I_ref`` (:func:`reference`) and the optional per-trial ``cap``."""
    info = np.asarray(info, dtype=float).reshape(-1)
    if st.exhausted:
        return np.full(info.size, st.p_certain)
    top = st.remaining if cap is None else min(cap, st.remaining)
    if ref is None:
        return np.full(info.size, min(top, st.share))
    return np.minimum(top, st.share * np.maximum(info, 0.0) / ref)
