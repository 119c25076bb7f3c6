"""Known per-trial covariates of the cost with a linear effect: the disturbance class a trial drew.

Under a trial protocol (``[protocol]``) every trial draws a disturbance (none, a strip, a push). A disturbed
trial costs several times an undisturbed one, so a cost GP that does not see the class takes that spread for
observation noise, and one real trial then says more about the disturbance it drew than about the gains. The
class is known for every trial, so the cost model takes it as an input, additively:

    z_i = f(x_i, delta_i) + c_i' beta_sim + delta_i c_i' beta_real + noise_i,

``f`` the multi-fidelity GP (4.20), ``c_i`` the trial's covariates (per class: the share of the trial's costed
runs that drew it, minus the protocol's weight of the class) and independent priors
``beta_sim ~ N(0, s_sim^2 I)``, ``beta_real ~ N(0, s_err^2 I)`` with the GP's own signal stds (a class may move
the cost as much as the gains do; the real robot's offsets may differ from the simulation's as much as its
costs do). This is a GP with explicit basis functions (Rasmussen and Williams, "Gaussian Processes for Machine
Learning", 2006, Sec. 2.7; O'Hagan 1978): marginalizing beta adds ``A B A'`` to the Gram matrix,
``A = [C, delta C]``, ``B = diag(s_sim^2, ..., s_err^2, ...)``.

The objective is the protocol's expected cost, the covariates 0 (each class at its weight), where the basis
terms vanish. The posterior mean of ``f`` there equals the plain GP's posterior mean conditioned on the
adjusted data ``z - A beta_hat``, ``beta_hat = B A' (K + A B A')^-1 (z - m)`` the posterior mean of beta,
because ``K^-1 (r - A beta_hat) = (K + A B A')^-1 r``. So Entropy Search, the source rule and the
recommendation use the cost GP unchanged, on adjusted data. The posterior variance of ``f`` leaves out beta's
own uncertainty (a plug-in of its posterior mean), which with tens of trials per class is small against the
GP's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import cho_solve

from mfgait.bo.gp import MultiFidelityGP, robust_cholesky
from mfgait.bo.spec import ModelSpec


@dataclass(frozen=True)
class CovariateOffsets:
    """The posterior mean of the covariates' effects: ``beta_sim`` and ``beta_real`` (one per covariate, GP
    units), and ``shift`` = ``A beta_hat`` per observation, what :func:`fit_offsets` takes off the data."""

    beta_sim: np.ndarray
    beta_real: np.ndarray
    shift: np.ndarray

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


def fit_offsets(gp: MultiFidelityGP, X: np.ndarray, delta: np.ndarray, z: np.ndarray, C: np.ndarray,
                std_sim: float, std_err: float) -> CovariateOffsets:
    """The posterior mean of beta (module docstring) under the prior of ``gp`` (its kernel, means and noises;
    the same Gram diagonal as :meth:`MultiFidelityGP.fit`), with prior stds ``std_sim`` (shared effect) and
    ``std_err`` (the real source's own effect)."""
    X = np.asarray(X, dtype=float).reshape(-1, gp.dim)
    delta = np.asarray(delta, dtype=float).reshape(-1)
    z = np.asarray(z, dtype=float).reshape(-1)
    C = np.asarray(C, dtype=float)
    m = C.shape[1]
    if X.shape[0] == 0:
        return CovariateOffsets(np.zeros(m), np.zeros(m), np.zeros(0))
    K = gp.kernel(X, delta, X, delta)
    floor = gp.noise_floor_rel * float(np.mean(np.diag(K)))
    K[np.diag_indices_from(K)] += np.maximum(gp.noise_var(delta), floor)
    A = np.hstack([C, delta[:, None] * C])
    b = np.concatenate([np.full(m, float(std_sim) ** 2), np.full(m, float(std_err) ** 2)])
    L, _ = robust_cholesky(K + (A * b) @ A.T)
    beta = b * (A.T @ cho_solve((L, True), z - gp.prior_mean(delta)))
    return CovariateOffsets(beta[:m], beta[m:], A @ beta)


def offsets_under(spec: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, z: np.ndarray,
                  C: np.ndarray) -> CovariateOffsets:
    """:func:`fit_offsets` under the GP of ``spec`` (GP units), with its signal stds as the effects' prior stds."""
    return fit_offsets(spec.build_gp(bounds), X, delta, z, C, spec.std_sim, spec.std_err)
