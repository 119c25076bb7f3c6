"""Random Search, thesis Algorithm 1.

The algorithm keeps the best point seen so far and proposes a uniform random perturbation of it
within ``+-rho`` (here: a fraction of each dimension's range), clipped to the bounds. The first
proposal is uniform in the box. The state (``theta_best``) is derived from the history, so the
method is stateless and resumes exactly from stored data.
"""

from __future__ import annotations

import numpy as np


def random_search_step(
    bounds: np.ndarray,
    X: np.ndarray,
    y: np.ndarray,
    rng: np.random.Generator,
    rho: float = 0.125,
) -> np.ndarray:
    """Next point of Algorithm 1 given the evaluations so far.

    Parameters
    ----------
    bounds: (d, 2) array of (low, high).
    X, y: evaluated points (n, d) and their costs (n,). With n = 0 the point is uniform in the box.
    rho: search granularity as a fraction of each dimension's width (thesis: rho = 0.125).
    """
    bounds = np.asarray(bounds, dtype=float)
    low, high = bounds[:, 0], bounds[:, 1]
    if rho <= 0:
        raise ValueError(f"random search granularity rho must be > 0, got {rho}")
    X = np.asarray(X, dtype=float).reshape(-1, bounds.shape[0])
    y = np.asarray(y, dtype=float).reshape(-1)
    if X.shape[0] == 0:
        return low + rng.random(bounds.shape[0]) * (high - low)
    theta_best = X[int(np.argmin(y))]  # "if y < y_best then theta_best = theta": first minimum wins
    width = high - low
    theta = theta_best + rng.uniform(-rho, rho, size=bounds.shape[0]) * width
    return np.clip(theta, low, high)  # "Bound theta to X"
