"""One entry point for every optimization method: ``propose`` and ``recommend``.

The study layer calls these with the full history; they hold no state between calls, so a study
rebuilt from storage proposes exactly what an uninterrupted run would (given the same ``rng``).

Methods (``METHODS``):
- ``"mfes"``: Multi-Fidelity Entropy Search, argmax over theta and source of dH_i(theta)/u_i (4.21);
- ``"es"``: Entropy Search on the real source only;
- ``"ei"``: Expected Improvement on the real source only;
- ``"random"``: Random Search (Algorithm 1) on the real source.

``options``: the method's settings, a dict (e.g. a study's stored settings) or the method's options
object; every setting, its default and its meaning are in :mod:`mfgait.bo.options` (one frozen dataclass
per method). They are validated here, once: an unknown or misspelt key, another method's setting or an
invalid value raises :class:`~mfgait.errors.ConfigError` naming the key.

Each method is a small object (:mod:`mfgait.bo.methods`) built with its options; ``propose`` dispatches on
the name.
"""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np

from mfgait.bo import cost_transform
from mfgait.bo.acq_opt import distinct_top, refine, sobol_points
from mfgait.bo.choices import METHODS, SOURCES
from mfgait.bo.covariate_offsets import check_covariates
from mfgait.bo.fall_model import FallData
from mfgait.bo.gp import MultiFidelityGP
from mfgait.bo.methods import METHOD_CLASSES, Models, Problem, Proposal, fitted_spec
from mfgait.bo.options import MethodOptions, ModelOptions, options_for, recommend_options
from mfgait.bo.spec import ModelSpec
from mfgait.errors import ConfigError

__all__ = ["METHODS", "SOURCES", "ModelSpec", "Proposal", "propose", "recommend", "fitted_spec", "fitted_gp"]


def _check_inputs(
    bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    bounds = np.asarray(bounds, dtype=float)
    if bounds.ndim != 2 or bounds.shape[1] != 2 or bounds.shape[0] < 1:
        raise ConfigError(f"bounds must be a list of (low, high) pairs, got shape {bounds.shape}")
    if not np.all(np.isfinite(bounds)) or np.any(bounds[:, 1] <= bounds[:, 0]):
        raise ConfigError(f"bounds must be finite with low < high, got {bounds.tolist()}")
    d = bounds.shape[0]
    X = np.asarray(X, dtype=float).reshape(-1, d)
    delta = np.asarray(delta, dtype=int).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    if not (X.shape[0] == delta.shape[0] == y.shape[0]):
        raise ConfigError(f"history lengths differ: X {X.shape[0]}, delta {delta.shape[0]}, y {y.shape[0]}")
    if not np.all((delta == 0) | (delta == 1)):
        raise ConfigError("delta must be 0 (sim) or 1 (real) for every observation")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(y))):
        raise ConfigError("history contains NaN or infinite parameters or costs")
    return bounds, X, delta, y


def _check_falls(falls: FallData | None, d: int) -> FallData | None:
    if falls is None:
        return None
    if not isinstance(falls, FallData):
        raise ConfigError(f"falls must be a FallData (or None), got {type(falls).__name__}")
    if falls.X.shape[0] and falls.X.shape[1] != d:
        raise ConfigError(f"fall data has {falls.X.shape[1]} parameters for a {d}-dimensional box")
    probe = falls.probe
    if probe is not None:
        if probe.X.shape[0] and probe.X.shape[1] != d:
            raise ConfigError(f"probe fall data has {probe.X.shape[1]} parameters for a {d}-dimensional box")
        probe = FallData(probe.X.reshape(-1, d), probe.delta, probe.k, probe.n)
    return FallData(falls.X.reshape(-1, d), falls.delta, falls.k, falls.n, probe)


def _check_costs(costs: dict[str, float], sources: tuple[str, ...]) -> dict[str, float]:
    out = {}
    for s in sources:
        if s not in costs:
            raise ConfigError(f"costs must give a cost for source {s!r}, got keys {sorted(costs)}")
        u = float(costs[s])
        if not (np.isfinite(u) and u > 0):
            raise ConfigError(f"cost of source {s!r} must be finite and > 0, got {costs[s]!r}")
        out[s] = u
    return out


def fitted_gp(spec: ModelSpec, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray) -> MultiFidelityGP:
    """The GP of ``spec`` conditioned on the history (MAP hyperparameters first when ``spec.fit``)."""
    return fitted_spec(spec, bounds, X, delta, y).build_gp(bounds).fit(X, delta, y)


def _blas_limit(n: int):
    """Limit BLAS threads (small matrices: threads only add contention on a shared 2-core machine)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        return contextlib.nullcontext()
    return threadpool_limits(limits=n, user_api="blas")


def propose(
    method: str,
    bounds: np.ndarray,
    costs: dict[str, float],
    spec: ModelSpec,
    X: np.ndarray,
    delta: np.ndarray,
    y: np.ndarray,
    rng: np.random.Generator,
    options: dict | MethodOptions | None = None,
    falls: FallData | None = None,
    pending: tuple[np.ndarray, np.ndarray] | None = None,
    covariates: np.ndarray | None = None,
) -> Proposal:
    """The next query (parameters and source) for ``method`` given the history (X, delta, y).

    (X, delta, y) are the evaluations whose cost is *known*; ``falls`` (optional) are the fall outcomes of
    all evaluations (a fallen one has an unknown cost and is only there). With ``falls`` the fall model
    constrains the model-based methods (:mod:`mfgait.bo.safety`). ``pending`` (optional, ``(X_p, delta_p)``):
    queries still out, added to the cost GP at their believed values (the kriging believer,
    :mod:`mfgait.bo.fantasy`, in GP units with the hyperparameters fitted on the complete data); ``info``
    then holds ``fantasized`` (per pending point: ``source``, ``value`` in cost units (the predicted median),
    ``value_gp``). Random Search ignores it. ``covariates`` (optional, (n, m), one row per row of X): known
    inputs of the observations (a protocol's disturbance classes, :mod:`mfgait.bo.covariate_offsets`: an offset
    and a landscape per class), the objective at covariates 0; ``info["covariate_offsets"]`` then holds the
    fitted offsets.

    ``mfes``: argmax over theta and source i of ``dH_i(theta) / u_i`` (4.21), ``u_i = costs[i]``;
    ``es``: argmax of ``dH_real`` (4.18); ``ei``: argmax of the real-source EI; ``random``: Algorithm 1.
    ``info`` holds ``acq`` (best acquisition value per source), ``dH`` (expected entropy reduction at
    that source's best point), ``dH_selected`` (at the chosen query; the raw KLD for the stop rule),
    ``p_fall`` (predicted real fall probability at the proposed point, None without fall data),
    ``real_allowed`` and ``real_reason`` (why a real query was or was not allowed), ``predicted``
    (source -> [mean, std] of the cost there) and diagnostics (``n_obs``, ``H``, ``pmin_max``,
    ``ep_sweeps``, ``seconds``, ``note``).
    BLAS runs with ``options.blas_threads`` threads inside (default 1) when threadpoolctl exists.
    """
    if method not in METHODS:
        raise ConfigError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    opts = options_for(method, options)
    with _blas_limit(opts.blas_threads):
        bounds, X, delta, y = _check_inputs(bounds, X, delta, y)
        falls = _check_falls(falls, bounds.shape[0])
        if pending is not None:
            Xp = np.asarray(pending[0], dtype=float).reshape(-1, bounds.shape[0])
            dp = np.asarray(pending[1], dtype=int).reshape(-1)
            if Xp.shape[0] != dp.shape[0] or not np.all(np.isfinite(Xp)) or np.any((dp != 0) & (dp != 1)):
                raise ValueError(f"pending: {Xp.shape[0]} finite points with a 0/1 source each expected, "
                                 f"got sources {dp.tolist()}")
            pending = (Xp, dp)
        pb = Problem(bounds, dict(costs), spec, X, delta, y, rng, falls, pending=pending, covariates=covariates)
        return METHOD_CLASSES[method](opts).propose(pb)


def _check_models(models: Models, X: np.ndarray, delta: np.ndarray, y: np.ndarray, falls: FallData | None,
                  options: ModelOptions, covariates: np.ndarray | None) -> None:
    """``models`` must be those of this history (cost data, fall data) and these options' thresholds."""
    gp = models.gp
    same = (models.transform == options.transform
            and np.array_equal(gp.X, X) and np.array_equal(gp.delta, delta)
            and np.array_equal(models.z_raw, cost_transform.forward(models.transform, y))
            and (models.covariates is None) == (covariates is None)
            and (covariates is None or np.array_equal(models.covariates, covariates)))
    safety = models.safety
    if falls is None:
        same = same and not safety.active
    else:
        fgp = getattr(safety, "fall_gp", None)
        same = same and fgp is not None and all(np.array_equal(a, b) for a, b in (
            (fgp.X, falls.X), (fgp.delta, falls.delta), (fgp.k, falls.k), (fgp.n, falls.n)))
        same = same and safety.p_fall_recommend == options.p_fall_recommend
    if not same:
        raise ValueError("recommend(models=...): the models were built from another history or other options")


def recommend(
    bounds: np.ndarray,
    spec: ModelSpec,
    X: np.ndarray,
    delta: np.ndarray,
    y: np.ndarray,
    rng: np.random.Generator,
    n_starts: int = 5,
    *,
    falls: FallData | None = None,
    options: dict | MethodOptions | None = None,
    gp_spec: ModelSpec | None = None,
    models: Models | None = None,
    covariates: np.ndarray | None = None,
) -> dict:
    """Minimizer of the real-source posterior mean with its mean and std; best observed real value.

    Multi-start: 1024 Sobol points plus every observed input are scored by the real posterior mean (of
    the GP's units: log J under the log transform, i.e. the predicted median cost), then L-BFGS-B (batched
    central differences) runs from the ``n_starts`` best distinct ones. With ``falls`` the minimization is
    over ``P_real(fall) <= options.p_fall_recommend`` (:class:`mfgait.bo.options.ModelOptions`; ``options``
    is a GP method's options object or dict, :func:`mfgait.bo.options.recommend_options`); if no candidate
    is that safe there is no recommendation yet (``x`` None, ``safe: False``, the least risky candidate in
    ``least_risky``).
    ``gp_spec``: the cost GP's hyperparameters already in its units (a proposal's ``fitted_spec``), used
    as they are. ``models``: the :class:`mfgait.bo.methods.Models` a proposal built from this same history
    and options (``Proposal.models``), used instead of building them again (cost GP of the complete data,
    fall classifier); the result is the same as without it. Models of another history are refused
    (ValueError). ``covariates``: as for :func:`propose`; the recommendation is at covariates 0 (the
    protocol's expected cost).
    Returns a JSON-able dict ``{"x", "mean", "std", "median", "p_fall", "best_observed_x",
    "best_observed_y"}`` (cost units; ``p_fall`` None without fall data; the last two None without real data).
    """
    opts = recommend_options(options)
    with _blas_limit(1):
        return _recommend(bounds, spec, X, delta, y, rng, n_starts, falls, opts, gp_spec, models, covariates)


def _recommend(
    bounds: np.ndarray,
    spec: ModelSpec,
    X: np.ndarray,
    delta: np.ndarray,
    y: np.ndarray,
    rng: np.random.Generator,
    n_starts: int,
    falls: FallData | None,
    options: ModelOptions,
    gp_spec: ModelSpec | None,
    given: Models | None = None,
    covariates: np.ndarray | None = None,
) -> dict:
    bounds, X, delta, y = _check_inputs(bounds, X, delta, y)
    falls = _check_falls(falls, bounds.shape[0])
    covariates = check_covariates(covariates, X.shape[0])
    if given is not None:
        models = given.complete()
        _check_models(models, X, delta, y, falls, options, covariates)
    else:
        models = Models(Problem(bounds, {}, spec, X, delta, y, rng, falls, gp_spec, covariates=covariates), options)
    gp, safety = models.gp, models.safety
    lo, hi = bounds[:, 0], bounds[:, 1]
    width = hi - lo
    real = delta == 1
    out: dict[str, Any] = {"best_observed_x": None, "best_observed_y": None}
    if np.any(real):
        i = int(np.flatnonzero(real)[np.argmin(y[real])])
        out["best_observed_x"], out["best_observed_y"] = X[i].tolist(), float(y[i])
    safe = True
    if X.shape[0] == 0 and not safety.active:
        x = lo + 0.5 * width
    else:
        cand = np.vstack([sobol_points(bounds, 1024, rng), X])
        m = gp.predict_mean(cand, np.ones(cand.shape[0]))
        ok = safety.recommend_allowed(cand)
        if not np.any(ok):
            pf = safety.p_fall(cand)
            i = int(np.argmin(pf))
            robust = "" if safety.p_probe(cand[:1]) is None else f" and P_probe(fall) <= {safety.p_probe_fall:g}"
            out.update(x=None, mean=None, std=None, p_fall=None, safe=False,
                       p_fall_recommend=safety.p_fall_recommend,
                       least_risky={"x": cand[i].tolist(), "p_fall": float(pf[i])},
                       note=f"no point with P_real(fall) <= {safety.p_fall_recommend:g}{robust} yet: no recommendation")
            return out
        else:
            # outside the allowed set the objective is raised by a margin above the whole range of m
            margin = float(np.ptp(m) + 1.0)
            high = np.max(m) + margin
            score = np.where(ok, m, high)
            starts = distinct_top(cand / width, -score, n_starts, 0.02)
            x, fbest = cand[int(np.argmin(score))], float(np.min(score))

            def neg_mean(P: np.ndarray) -> np.ndarray:
                mp = gp.predict_mean(P, np.ones(P.shape[0]))
                return -np.where(safety.recommend_allowed(P), mp, high)

            for i in starts:
                xr, v, _ = refine(neg_mean, cand[i], bounds, maxiter=60, tight=True)
                if -v < fbest and bool(safety.recommend_allowed(xr[None])[0]):
                    x, fbest = xr, -v
    c = models.cost(np.asarray(x, dtype=float)[None], 1.0)
    out.update(x=np.asarray(x, dtype=float).tolist(), mean=float(c["mean"][0]), std=float(c["std"][0]))
    if models.transform != "identity":
        out["median"] = float(c["median"][0])
    out.update(safety.describe(np.asarray(x, dtype=float)))
    if safety.active:
        out.update(safe=safe,
                   p_fall_recommend=safety.p_fall_recommend)
    return out
