"""Known per-trial covariates of the cost: the disturbance class a trial drew, with its effect on the cost.

Under a trial protocol (``[protocol]``) every trial draws a disturbance (none, a strip, a push). A disturbed
trial costs several times an undisturbed one, so a cost GP that does not see the class takes that spread for
observation noise, and one real trial then says more about the disturbance it drew than about the gains. The
class is known for every trial, so the cost model takes it as an input:

    z_i = h(x_i, delta_i) + sum_c c_ic [beta_c + g_c(x_i) + delta_i (beta'_c + g'_c(x_i))] + noise_i,

``h`` the multi-fidelity GP (4.20) of the protocol's expected cost, ``c_i`` the trial's covariates (per class:
the share of the trial's costed runs that drew it, minus the protocol's weight of the class, so that ``c = 0``
is the protocol's expectation) and independent priors: offsets ``beta_c ~ N(0, s_sim^2)``,
``beta'_c ~ N(0, s_err^2)`` (the real robot's own; the GP's signal stds: a class may move the cost as much as
the gains do) and class landscapes ``g_c``, ``g'_c``, GPs with ``h``'s kernel times ``INTERACTION^2``: how
the gains change a class's cost (a strip makes stiff gains trip where undisturbed they walk best) may differ
from the average landscape as much as that varies. Without the landscapes (``interaction=0``) this is a GP
with explicit basis functions (Rasmussen and Williams, "Gaussian Processes for Machine Learning", 2006, Sec.
2.7); with them, a multi-output GP whose outputs are the classes (intrinsic coregionalization, Alvarez,
Rosasco and Lawrence 2012, Sec. 4.2).

The class terms vanish at ``c = 0``, where the objective is, so for the GP of ``h`` they are correlated
observation noise with covariance ``M = (C C') o (S + INTERACTION^2 K)`` (``K`` the multi-fidelity Gram
matrix, ``S = s_sim^2 + delta delta' s_err^2``), absent at the points predicted:
:meth:`mfgait.bo.gp.MultiFidelityGP.fit` takes it as ``noise_cov``, so the posterior of ``h`` (mean and
variance) is exact. The hyperparameter fit sees the data less the class terms' posterior mean,
``z - M (K + N + M)^-1 (z - m)`` (a GP on those adjusted data has the same posterior mean of ``h``, since
``(K + N)^-1 (r - M (K + N + M)^-1 r) = (K + N + M)^-1 r``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mfgait.bo.gp import MultiFidelityGP
from mfgait.bo.spec import ModelSpec


@dataclass(frozen=True)
class CovariateOffsets:
    """The class terms' posterior mean: the offsets ``beta_sim`` and ``beta_real`` (one per covariate, GP
    units), ``shift`` (all class terms at each observation: what the hyperparameter fit's data leave out),
    ``noise_cov``, the terms' prior covariance M at the observations (the cost GP's correlated noise), and
    ``gp``, the objective's GP conditioned on the data with that noise."""

    beta_sim: np.ndarray
    beta_real: np.ndarray
    shift: np.ndarray
    noise_cov: np.ndarray
    gp: MultiFidelityGP

    def info(self) -> dict[str, list[float]]:
        return {"sim": [float(v) for v in self.beta_sim], "real": [float(v) for v in self.beta_real]}


def check_covariates(C: np.ndarray | None, n: int) -> np.ndarray | None:
    """``C`` as a finite (n, m) array, or None (no covariates, or none with a column)."""
    if C is None:
        return None
    C = np.asarray(C, dtype=float)
    if C.ndim != 2 or C.shape[0] != n:
        raise ValueError(f"covariates: expected {n} rows (one per observation), got shape {C.shape}")
    if not np.all(np.isfinite(C)):
        raise ValueError("covariates must be finite")
    return C if C.shape[1] else None


#: the class landscapes' std relative to the cost model's (module docstring): as large, a wide prior the data
#: narrow (a choice made before any learning run with it, for the reason given there)
INTERACTION = 1.0


def nuisance_cov(gp: MultiFidelityGP, X: np.ndarray, delta: np.ndarray, C: np.ndarray, std_sim: float,
                 std_err: float, interaction: float = INTERACTION) -> np.ndarray:
    """``M = (C C') o (s_sim^2 + delta delta' s_err^2 + interaction^2 K)`` (module docstring), K the prior
    covariance of ``gp`` at (X, delta)."""
    X = np.asarray(X, dtype=float).reshape(-1, gp.dim)
    delta = np.asarray(delta, dtype=float).reshape(-1)
    C = np.asarray(C, dtype=float)
    M = float(std_sim) ** 2 + np.outer(delta, delta) * float(std_err) ** 2
    if interaction:
        M = M + float(interaction) ** 2 * gp.kernel(X, delta, X, delta)
    M *= C @ C.T
    return M


def fit_offsets(gp: MultiFidelityGP, X: np.ndarray, delta: np.ndarray, z: np.ndarray, C: np.ndarray,
                std_sim: float, std_err: float, interaction: float = INTERACTION) -> CovariateOffsets:
    """``gp`` (unconditioned) conditioned on (X, delta, z) with the class terms as its ``noise_cov`` M, and the
    terms' posterior mean: ``shift = M S^-1 (z - m)`` at the observations and the offsets
    ``beta = b A' S^-1 (z - m)`` (``A = [C, delta C]``, ``S = K + N + M``; ``S^-1 (z - m)`` is the GP's
    ``alpha``)."""
    X = np.asarray(X, dtype=float).reshape(-1, gp.dim)
    delta = np.asarray(delta, dtype=float).reshape(-1)
    C = np.asarray(C, dtype=float)
    m = C.shape[1]
    M = nuisance_cov(gp, X, delta, C, std_sim, std_err, interaction)
    w = gp.fit(X, delta, z, noise_cov=M).alpha
    A = np.hstack([C, delta[:, None] * C])
    b = np.concatenate([np.full(m, float(std_sim) ** 2), np.full(m, float(std_err) ** 2)])
    beta = b * (A.T @ w)
    return CovariateOffsets(beta[:m], beta[m:], M @ w, M, gp)


def offsets_under(spec: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, z: np.ndarray,
                  C: np.ndarray) -> CovariateOffsets:
    """:func:`fit_offsets` under the GP of ``spec`` (GP units), with its signal stds as the offsets' prior stds."""
    return fit_offsets(spec.build_gp(bounds), X, delta, z, C, spec.std_sim, spec.std_err)
