"""Averaging over simulated trials (thesis Eqs. 5.1, 5.9, 5.10) and the cost clip for falls (5.11, 5.12)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["average_trials", "averaged_cost", "j_max", "clip_cost", "AVERAGES"]

AVERAGES = ("mean", "median")


def average_trials(values: Sequence[float], how: str = "mean") -> float:
    """Mean (5.1) or median (robust to outliers) of per-trial values; NaN/inf or an empty list raise ValueError."""
    v = np.asarray(values, dtype=float).ravel()
    if v.size == 0:
        raise ValueError("average_trials: no trial values")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"average_trials: non-finite trial value in {v.tolist()!r}")
    if how == "mean":
        return float(v.mean())
    if how == "median":
        return float(np.median(v))
    raise ValueError(f"average_trials: how must be one of {AVERAGES}, got {how!r}")


def averaged_cost(integrals: Sequence[float], penalty_value: float = 0.0, how: str = "mean") -> float:
    """J_bar = (1/N) sum_i int |e_P| dt + nu(theta)   (5.9, 5.10; median instead of mean if ``how='median'``).

    The penalty is added once, after averaging the N trials' integrals. With N = 1 this is the real
    robot's cost (5.7, 5.8).
    """
    return average_trials(integrals, how) + float(penalty_value)


def j_max(mu: float, psi: float) -> float:
    """J_i,max = mu_i + psi_J   (5.11): the prior mean of source i plus the admissible distance."""
    if not (math.isfinite(mu) and math.isfinite(psi)):
        raise ValueError(f"j_max: mu and psi must be finite, got {mu!r}, {psi!r}")
    return float(mu) + float(psi)


def clip_cost(cost: float, jmax: float) -> float:
    """J_hat = min(J, J_max)   (5.12). Used for trials in which the robot fell (and for any outlier)."""
    if math.isnan(cost):
        raise ValueError("clip_cost: cost is NaN")
    return float(min(cost, jmax))
