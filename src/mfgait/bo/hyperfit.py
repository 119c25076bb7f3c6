"""Optional MAP fit of the multi-fidelity GP hyperparameters (off by default, as in the thesis Sec. 5.2).

Maximizes ``log p(y | X, delta, h) + log p(h)`` over the log of: the shared lengthscales, ``std_sim``,
``std_err``, ``noise_sim`` and ``noise_real`` (constant means and RQ alpha stay fixed). The prior
``p(h)`` is log-normal around the given :class:`ModelSpec` (std ``prior_log_std`` in log units), so
unidentified parameters (e.g. the error part without real data) stay near the user's values.
L-BFGS-B in log space, box ``+-box`` around the prior centre, ``n_starts`` starts (the spec itself
plus deterministic perturbations).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.optimize import minimize

from mfgait.bo.spec import ModelSpec


def _unpack(spec: ModelSpec, theta: np.ndarray, d: int) -> ModelSpec:
    e = np.exp(theta)
    return replace(
        spec,
        lengthscales=e[:d].tolist(),
        std_sim=float(e[d]),
        std_err=float(e[d + 1]),
        noise_sim=float(e[d + 2]),
        noise_real=float(e[d + 3]),
        fit=False,
    )


def log_posterior(spec: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray) -> float:
    """log marginal likelihood of the data under ``spec`` (no prior term)."""
    return spec.build_gp(bounds).fit(X, delta, y).log_marginal_likelihood()


def fit_map(
    spec: ModelSpec,
    bounds: np.ndarray,
    X: np.ndarray,
    delta: np.ndarray,
    y: np.ndarray,
    n_starts: int = 3,
    prior_log_std: float = 1.0,
    box: float = 3.0,
    maxiter: int = 40,
    seed: int = 0,
) -> ModelSpec:
    """MAP hyperparameters as a new :class:`ModelSpec` (with ``fit=False``)."""
    bounds = np.asarray(bounds, dtype=float)
    d = bounds.shape[0]
    ls0 = spec.resolved_lengthscales(bounds)
    floor = 1e-6 * max(spec.std_sim, spec.std_err, 1e-12)
    centre = np.log(
        np.r_[
            ls0,
            max(spec.std_sim, floor),
            max(spec.std_err, floor),
            max(spec.noise_sim, floor),
            max(spec.noise_real, floor),
        ]
    )

    def objective(theta: np.ndarray) -> float:
        try:
            lml = log_posterior(_unpack(spec, theta, d), bounds, X, delta, y)
        except (np.linalg.LinAlgError, ValueError):
            return 1e300
        prior = -0.5 * np.sum(((theta - centre) / prior_log_std) ** 2)
        val = -(lml + prior)
        return float(val) if np.isfinite(val) else 1e300

    rng = np.random.default_rng(seed)
    starts = [centre] + [centre + 0.5 * rng.standard_normal(centre.size) for _ in range(max(n_starts - 1, 0))]
    box_b = [(c - box, c + box) for c in centre]
    best_theta, best_val = centre, objective(centre)
    for s in starts:
        res = minimize(
            objective,
            np.clip(s, centre - box, centre + box),
            method="L-BFGS-B",
            bounds=box_b,
            options={"maxiter": maxiter},
        )
        if res.fun < best_val:
            best_theta, best_val = res.x, float(res.fun)
    return _unpack(spec, best_theta, d)
