"""``Problem``: everything an optimization method sees (:mod:`mfgait.bo.methods`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mfgait.bo.fall_model import FallData
from mfgait.bo.spec import ModelSpec


@dataclass
class Problem:
    """Everything a method sees: the box, the source costs u_i, the cost model's spec (cost units), the
    known-cost history (X, delta, y), the rng, and the fall outcomes (None: no fall model). The settings are
    the method's (its options object), not the problem's."""

    bounds: np.ndarray
    costs: dict[str, float]
    spec: ModelSpec
    X: np.ndarray
    delta: np.ndarray
    y: np.ndarray
    rng: np.random.Generator
    falls: FallData | None = None
    gp_spec: ModelSpec | None = None  # hyperparameters already in GP units (no transform, no refit)
    pending: tuple[np.ndarray, np.ndarray] | None = None  # (X_p, delta_p) still out: kriging believer
    # (n, m) known covariates of the observations (the trial's disturbance class under a protocol), the
    # objective at covariates 0 (mfgait.bo.covariate_offsets); None: none
    covariates: np.ndarray | None = None
