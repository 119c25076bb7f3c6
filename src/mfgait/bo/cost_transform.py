"""Output transform of the cost GP: ``identity`` (the thesis) or ``log`` (a warped GP of log J).

The gait cost (an integral of |e_P| plus the penalty nu >= 0) is non-negative by construction, but a
GP on J itself can predict negative costs next to large observations. The ``log`` transform models
``z = log J`` with the same multi-fidelity GP (Snelson, Rasmussen & Ghahramani, "Warped Gaussian
processes", NIPS 2003, with the fixed warp log), so every predicted cost ``exp(z)`` is positive.

- Entropy Search is unchanged in meaning: log is monotone, so ``argmin J = argmin log J`` and p_min (the
  distribution of the minimizer's location) is the same object; ES simply runs on z.
- Multi-fidelity structure: ``log J_real = log J_sim + eps`` is ``J_real = J_sim * exp(eps)``, a
  *multiplicative* sim-real error (a simulator that is 30 % off is 30 % off everywhere, not a constant
  offset); the constant means become ``log mu_sim`` and ``log((mu_sim + mu_eps) / mu_sim)``.
- Scales map by the delta method at the real prior's cost level c = mu_sim + mu_eps (``d log J = dJ / J``):
  every signal std and noise std is divided by the same c (a noise of 0.0073 on a real cost of 0.048 is
  15 % relative noise). One level for both sources keeps kappa (the simulation's share of the real
  variance, 5.13) and the ratio of the noises, i.e. how informative a simulation is relative to a real
  trial, as the user set them; MF-ES's source choice then means the same under both transforms. (Dividing
  each source by its own level was tried first: with foot2d's calibrated values, mu_sim = 0.017 against a
  real level of 0.048, it cut std_err / std_sim from 0.67 to 0.24, the simulation looked almost as
  informative as the robot, and a 107-evaluation run made no real trial.) When the spec's real mean is not
  positive (e.g. ``ModelSpec()``'s zeros), c is the median observed real cost (else of all), and without
  data the simulation's level (so a non-positive real mean never claims a real cost 1 / mu_sim times the
  simulation's); the simulation's own level in ``mean_sim`` is mean_sim if positive, else the median
  observed sim cost (else of all), else 1. A negative ``mean_err`` (the real robot cheaper than the
  simulation, as the shipped proxy after the gait retune: mu_sim 0.0488, mu_eps -0.0159) is an ordinary
  case: ``mean_err`` becomes ``log((mu_sim + mu_eps) / mu_sim) < 0`` and c = mu_sim + mu_eps > 0.
- Predictions in cost units are those of the log-normal: median ``exp(m)``, mean ``exp(m + v/2)``,
  std ``sqrt(exp(v) - 1) exp(m + v/2)``. The recommendation minimizes the real posterior mean of z, i.e.
  the predicted median cost.

Costs must be > 0 for ``log`` (a clear error otherwise; choose ``identity`` for signed objectives).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mfgait.bo.choices import TRANSFORMS
from mfgait.bo.spec import ModelSpec
from mfgait.errors import ConfigError


def check_transform(name: str) -> str:
    if name not in TRANSFORMS:
        raise ConfigError(f"unknown cost transform {name!r}; choose one of {', '.join(TRANSFORMS)}")
    return name


def forward(name: str, y: np.ndarray) -> np.ndarray:
    """The GP's data ``z`` for costs ``y``."""
    y = np.asarray(y, dtype=float)
    if name == "identity":
        return y
    if y.size and not np.all(y > 0):
        raise ConfigError(f"the log cost transform needs costs > 0, got {float(np.min(y))!r}; use "
                          "transform 'identity' for objectives that can be zero or negative")
    return np.log(y)


def _level(mean: float, y: np.ndarray, default: float = 1.0) -> float:
    if mean > 0:
        return float(mean)
    pos = y[y > 0]
    return float(np.median(pos)) if pos.size else float(default)


def spec_in_gp_units(name: str, spec: ModelSpec, delta: np.ndarray, y: np.ndarray) -> ModelSpec:
    """``spec`` (in cost units) mapped to the units of the GP's data (delta method, module docstring)."""
    if name == "identity":
        return spec
    delta = np.asarray(delta, dtype=int).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    ys = y[delta == 0] if np.any(delta == 0) else y
    yr = y[delta == 1] if np.any(delta == 1) else ys
    c_sim = _level(spec.mean_sim, ys)
    c_real = _level(spec.mean_sim + spec.mean_err, yr, default=c_sim)  # no data: the simulation's level
    return replace(
        spec,
        mean_sim=float(np.log(c_sim)),
        mean_err=float(np.log(c_real / c_sim)),
        std_sim=spec.std_sim / c_real,
        std_err=spec.std_err / c_real,
        noise_sim=spec.noise_sim / c_real,
        noise_real=spec.noise_real / c_real,
    )


def to_cost(name: str, m: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    """Predicted cost from the GP's latent mean/variance: ``{"mean", "std", "median"}`` in cost units."""
    m = np.asarray(m, dtype=float)
    v = np.maximum(np.asarray(v, dtype=float), 0.0)
    if name == "identity":
        return {"mean": m, "std": np.sqrt(v), "median": m}
    v = np.minimum(v, 700.0)  # beyond, exp overflows: the prediction carries no information anyway
    with np.errstate(over="ignore"):
        mean = np.exp(m + 0.5 * v)
        return {"mean": mean, "std": np.sqrt(np.expm1(v)) * mean, "median": np.exp(m)}


# The central band shown with a predicted cost: 90 % (the 5 % and 95 % quantiles). Under the log transform the
# predicted cost is log-normal, whose mean and std are dominated by the right tail (a std of 3.9 on a mean of
# 0.37 where every observed cost is below 0.1), so displays show its median and this band instead.
BAND_LEVEL = 0.90


def band(name: str, m: np.ndarray, v: np.ndarray, level: float = BAND_LEVEL) -> dict[str, np.ndarray]:
    """The median and the central ``level`` band ``{"median", "lower", "upper"}`` (cost units) of the predicted
    cost from the GP's latent mean ``m`` and variance ``v``: quantiles of N(m, v), mapped by exp under ``log``
    (a monotone map keeps quantiles)."""
    from scipy.stats import norm

    m = np.asarray(m, dtype=float)
    s = np.sqrt(np.maximum(np.asarray(v, dtype=float), 0.0))
    z = float(norm.ppf(0.5 + level / 2.0))
    lo, hi = m - z * s, m + z * s
    if name == "identity":
        return {"median": m, "lower": lo, "upper": hi}
    with np.errstate(over="ignore"):
        return {"median": np.exp(m), "lower": np.exp(lo), "upper": np.exp(np.minimum(hi, 700.0))}


def band_of_moments(name: str, mean: float, std: float, level: float = BAND_LEVEL) -> tuple[float, float, float] | None:
    """(median, lower, upper) of a predicted cost given in cost units as its (mean, std) (what a study stores in
    ``info["predicted"]`` and a recommendation's ``mean`` / ``std``): the latent N(m, v) is recovered exactly,
    for ``log`` from the log-normal moments, v = log(1 + std^2 / mean^2), m = log(mean) - v / 2. None when the
    moments are not finite (or, for ``log``, the mean is not positive)."""
    mean, std = float(mean), float(std)
    if not (np.isfinite(mean) and np.isfinite(std)) or std < 0:
        return None
    if name == "identity":
        m, v = mean, std * std
    else:
        if not mean > 0:
            return None
        v = float(np.log1p((std / mean) ** 2))
        m = float(np.log(mean)) - v / 2.0
    b = band(name, np.array(m), np.array(v), level)
    return float(b["median"]), float(b["lower"]), float(b["upper"])
