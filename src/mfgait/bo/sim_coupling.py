"""Does the simulation help predict the real cost? The weight of the simulation and the independent model.

MF-ES models ``f_real = f_sim + eps`` (4.20): every simulation informs the real cost through the shared latent
``f_sim``. When the simulation is unrelated to the robot, that model still spends the budget on it and
recommends from a posterior that the simulation pulls toward its own optimum. With ``ModelSpec(coupling=
"fitted")`` (``[model] coupling``) the fit relaxes that assumption twice:

- the simulation's weight ``rho`` of Kennedy and O'Hagan's autoregressive model ``f_real = rho f_sim + eps``
  ("Predicting the output from a complex computer code when fast approximations are available", Biometrika
  2000) is fitted with the other hyperparameters (:mod:`mfgait.bo.hyperfit`, prior N(1, 1) on [0, 4]);
- then that model is compared with the independent one, ``rho = 0`` with the real cost a GP of its own
  (exactly the model that real-only ES fits; a simulation then carries no information about the real
  optimum, its dH for (4.21) is zero and MF-ES buys none), and the better one is kept.

Which of the two the data support is a question about the *real* observations only, so it is answered by how
well each model predicts them: the leave-one-out log predictive density of the real observations
(Rasmussen and Williams 2006, Sec. 5.4.2, eq. 5.10-5.12; as a criterion between Bayesian models: Geisser
and Eddy, JASA 1979; Vehtari, Gelman and Gabry, Statistics and Computing 2017), each real point predicted
from all the other data of its model (the simulations and the other real points for the shared model, the
other real points for the independent one), with each model's own MAP hyperparameters. Held-out prediction,
unlike the marginal likelihood at a MAP, does not reward the independent model for the extra
hyperparameters it tunes to the few real points. The shared model is kept when it predicts at least as well;
the choice is made again at every fit, so a simulation that starts to agree with the robot is used again.

Not the default (``"shared"``, the thesis's model, is): on the benchmark problems at budget 20 this option
lowered the harm of a wrong simulation (Branin 23 -> 6.4 times real-only ES's median regret) but cost where
the simulation is right (Park 0.01 -> 0.35, Hartmann-3 0.34 -> 0.91; benchmarks/RESULTS.md, "The
simulation must pay").

The closed form: with ``K`` the Gram matrix with noise and ``alpha = K^-1 (y - m)``, the held-out predictive
of observation i is ``N(y_i - alpha_i / [K^-1]_ii, 1 / [K^-1]_ii)`` (R&W eq. 5.12); tests compare it with
refitting the GP without point i.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.linalg import solve_triangular

from mfgait.bo.gp import MultiFidelityGP
from mfgait.bo.spec import COUPLING_FITTED, ModelSpec

__all__ = ["MIN_REAL", "loo_log_density", "independent_spec", "choose_coupling"]

#: real observations needed before the choice is made (one held out, at least one to predict it from)
MIN_REAL = 2


def loo_log_density(gp: MultiFidelityGP, rows: np.ndarray) -> np.ndarray:
    """Leave-one-out log predictive densities ``log p(y_i | y_-i)`` of the fitted ``gp``'s observations
    ``rows`` (indices into its data), R&W eq. (5.10)-(5.12)."""
    rows = np.asarray(rows, dtype=int).reshape(-1)
    n = gp.n
    if rows.size == 0 or n == 0:
        return np.zeros(rows.size)
    E = np.zeros((n, rows.size))
    E[rows, np.arange(rows.size)] = 1.0
    W = solve_triangular(gp.L, E, lower=True, check_finite=False)  # L^-1 e_i
    kinv = np.einsum("ij,ij->j", W, W)  # [K^-1]_ii
    var = 1.0 / kinv
    err = gp.alpha[rows] / kinv  # y_i - mu_i
    return -0.5 * (np.log(2.0 * np.pi * var) + err**2 / var)


def independent_spec(shared: ModelSpec, real: ModelSpec) -> ModelSpec:
    """The independent model (``rho = 0``): the simulation part of the ``shared`` fit and, as the real cost, the
    real-only fit ``real`` (a spec fitted on the real observations alone, as real-only ES fits it: its two
    parts add up to one kernel of variance ``std_sim^2 + std_err^2`` with its lengthscales, and its prior mean
    is ``mean_sim + mean_err``)."""
    return replace(shared, rho=0.0, std_err=float(np.hypot(real.std_sim, real.std_err)),
                   mean_err=float(real.mean_sim + real.mean_err), noise_real=float(real.noise_real),
                   lengthscales_err=[float(v) for v in real.lengthscales])


def choose_coupling(shared: ModelSpec, real: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray,
                    z: np.ndarray) -> ModelSpec:
    """``shared`` (a fitted spec of the shared model on all data ``X, delta, z``, GP units) or its
    :func:`independent_spec` with ``real`` (the real-only fit), whichever predicts the held-out real
    observations better (module docstring); ties keep ``shared``. The result's ``coupling_evidence`` holds
    both sums of leave-one-out log densities and the choice."""
    is_real = np.asarray(delta, dtype=float) == 1
    shared_gp = shared.build_gp(bounds).fit(X, delta, z)
    indep = independent_spec(shared, real)
    # the independent model's real predictions are the real-only GP's: only the real rows enter
    real_gp = indep.build_gp(bounds).fit(X[is_real], delta[is_real], z[is_real])
    loo_shared = float(np.sum(loo_log_density(shared_gp, np.flatnonzero(is_real))))
    loo_indep = float(np.sum(loo_log_density(real_gp, np.arange(int(is_real.sum())))))
    chosen = "independent" if loo_indep > loo_shared else "shared"
    record = {"loo_shared": loo_shared, "loo_independent": loo_indep, "n_real": int(is_real.sum()),
              "chosen": chosen}
    out = indep if chosen == "independent" else shared
    return replace(out, coupling_evidence=record)


def applies(spec: ModelSpec, delta: np.ndarray) -> bool:
    """Whether a fit of ``spec`` on sources ``delta`` makes the choice: ``coupling = "fitted"``, simulations in
    the data and at least :data:`MIN_REAL` real observations."""
    d = np.asarray(delta, dtype=float)
    return spec.coupling == COUPLING_FITTED and bool(np.any(d == 0)) and int(np.sum(d == 1)) >= MIN_REAL
