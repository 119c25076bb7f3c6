"""Fantasized observations for points whose evaluation is still out (asynchronous Bayesian optimization).

The *kriging believer* of Ginsbourger, Le Riche and Carraro (2010, "Kriging is well-suited to parallelize
optimization", Sec. 3.2): a pending query ``(x_p, delta_p)`` is added to the history as if it had been
observed at the GP's posterior mean ``m(x_p, delta_p)`` given the complete data, one pending point after
the other (each conditioned on the previous fantasies), with the hyperparameters kept as they are (the
believer never refits them on its own fantasies). The posterior mean is unchanged by such an observation
while the variance near ``x_p`` shrinks as if it had been observed, so an information-based acquisition
such as MF-ES (4.21) no longer expects to learn what the pending trial will tell, and looks elsewhere.

Everything here is in the units of the cost GP (:mod:`mfgait.bo.cost_transform`: log J under the log
transform, so a believed value is the predicted median cost ``exp(m)``), with the hyperparameters of the
proposal's model (fitted on the complete data, :class:`mfgait.bo.methods.Models`). A pending trial adds a
cost observation only: the fall model sees the complete trials only.
"""

from __future__ import annotations

import numpy as np

from mfgait.bo.gp import MultiFidelityGP
from mfgait.bo.spec import ModelSpec


def kriging_believer(
    gp_spec: ModelSpec,
    bounds: np.ndarray,
    X: np.ndarray,
    delta: np.ndarray,
    z: np.ndarray,
    X_pending: np.ndarray,
    delta_pending: np.ndarray,
    gp: MultiFidelityGP | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The history (X, delta, z) in GP units extended by the pending points at their believed values.

    ``gp_spec`` is used as it is (no fit). ``gp`` (optional): the GP of ``gp_spec`` already conditioned on
    (X, delta, z), used for the first pending point instead of conditioning it again. Returns
    ``(X', delta', z', believed)`` with ``believed[k]`` the posterior mean (GP units) of source
    ``delta_pending[k]`` at ``X_pending[k]`` given the data and the earlier fantasies.
    """
    bounds = np.asarray(bounds, dtype=float)
    d = bounds.shape[0]
    X = np.asarray(X, dtype=float).reshape(-1, d)
    delta = np.asarray(delta, dtype=int).reshape(-1)
    z = np.asarray(z, dtype=float).reshape(-1)
    Xp = np.asarray(X_pending, dtype=float).reshape(-1, d)
    dp = np.asarray(delta_pending, dtype=int).reshape(-1)
    if Xp.shape[0] != dp.shape[0]:
        raise ValueError(f"{Xp.shape[0]} pending points but {dp.shape[0]} source indicators")
    if np.any((dp != 0) & (dp != 1)):
        raise ValueError(f"pending source indicators must be 0 (sim) or 1 (real), got {dp.tolist()}")
    believed = np.zeros(Xp.shape[0])
    for k in range(Xp.shape[0]):
        if k or gp is None:
            gp = gp_spec.build_gp(bounds).fit(X, delta, z)
        m, _ = gp.predict(Xp[k:k + 1], dp[k:k + 1])
        believed[k] = float(m[0])
        X = np.vstack([X, Xp[k:k + 1]])
        delta = np.concatenate([delta, dp[k:k + 1]])
        z = np.concatenate([z, believed[k:k + 1]])
    return X, delta, z, believed
