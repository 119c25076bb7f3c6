"""Maximization of a vectorized acquisition function inside a box: many candidates, then local refinement."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

BatchFn = Callable[[np.ndarray], np.ndarray]


def sobol_points(bounds: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` scrambled Sobol points in the box (seeded from ``rng``, so deterministic given it)."""
    bounds = np.asarray(bounds, dtype=float)
    d = bounds.shape[0]
    seed = int(rng.integers(0, 2**31 - 1))
    m = int(np.ceil(np.log2(max(n, 2))))
    U = qmc.Sobol(d, scramble=True, seed=seed).random_base2(m)[:n]
    return bounds[:, 0] + U * (bounds[:, 1] - bounds[:, 0])


def distinct_top(X: np.ndarray, values: np.ndarray, k: int, min_dist: float) -> list[int]:
    """Indices of up to k best values whose points are at least ``min_dist`` apart (scaled units)."""
    order = np.argsort(-values, kind="stable")
    chosen: list[int] = []
    for i in order:
        if not np.isfinite(values[i]):
            continue
        if all(np.max(np.abs(X[i] - X[j])) >= min_dist for j in chosen):
            chosen.append(int(i))
        if len(chosen) >= k:
            break
    return chosen


def refine(
    f: BatchFn, x0: np.ndarray, bounds: np.ndarray, maxiter: int = 15, rel_step: float = 1e-4, tight: bool = False
) -> tuple[np.ndarray, float, int]:
    """Local maximization of ``f`` from ``x0`` by L-BFGS-B inside the box.

    The gradient is by central finite differences; value and the 2d perturbed points are evaluated
    in one batched call of ``f``. ``tight`` uses near-zero ftol/gtol (iterate until ``maxiter`` or
    no progress; for the flat posterior mean), else scipy's defaults. Returns ``(x, f(x), n_batched_calls)``.
    """
    bounds = np.asarray(bounds, dtype=float)
    lo, hi = bounds[:, 0], bounds[:, 1]
    width = hi - lo
    d = bounds.shape[0]
    h = rel_step * width
    calls = 0
    idx = np.arange(d)
    plus, minus = 1 + 2 * idx, 2 + 2 * idx

    def fun(u: np.ndarray) -> tuple[float, np.ndarray]:
        nonlocal calls
        x = lo + u * width
        pts = np.repeat(x[None, :], 2 * d + 1, axis=0)
        pts[plus, idx] += h  # row 1 + 2i: x + h_i e_i, row 2 + 2i: x - h_i e_i
        pts[minus, idx] -= h
        pts = np.clip(pts, lo, hi)
        v = f(pts)
        calls += 1
        steps = pts[plus, idx] - pts[minus, idx]
        grad = (v[1::2] - v[2::2]) / np.where(steps > 0, steps, 1.0) * width
        if not np.isfinite(v[0]):
            return 1e300, np.zeros(d)
        return -float(v[0]), -np.nan_to_num(grad)

    u0 = np.clip((np.asarray(x0, dtype=float) - lo) / width, 0.0, 1.0)
    opts = {"maxiter": maxiter} if not tight else {"maxiter": maxiter, "ftol": 1e-13, "gtol": 1e-12}
    res = minimize(fun, u0, jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * d, options=opts)
    x = lo + np.clip(res.x, 0.0, 1.0) * width
    val = float(f(x[None, :])[0])
    return x, val, calls + 1


def maximize(
    f: BatchFn,
    bounds: np.ndarray,
    candidates: np.ndarray,
    n_local: int = 3,
    maxiter: int = 15,
) -> tuple[np.ndarray, float, dict]:
    """argmax of ``f`` over the candidate set followed by L-BFGS-B from the ``n_local`` best distinct ones."""
    vals = f(candidates)
    best = int(np.nanargmax(np.where(np.isfinite(vals), vals, -np.inf)))
    x_best, v_best = candidates[best].copy(), float(vals[best])
    width = np.asarray(bounds, dtype=float)[:, 1] - np.asarray(bounds, dtype=float)[:, 0]
    starts = distinct_top(candidates / width, vals, n_local, 0.02)
    calls = 1
    for i in starts:
        x, v, c = refine(f, candidates[i], bounds, maxiter=maxiter)
        calls += c
        if v > v_best:
            x_best, v_best = x, v
    return x_best, v_best, {"n_candidates": int(candidates.shape[0]), "n_local": len(starts), "batched_calls": calls}


def nearest_distance(P: np.ndarray, Xr: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Distance in box widths (each coordinate divided by ``width``) from each row of ``P`` to the nearest row of
    ``Xr``; inf when ``Xr`` is empty."""
    P = np.atleast_2d(P)
    if len(Xr) == 0:
        return np.full(P.shape[0], np.inf)
    return np.sqrt((((P[:, None, :] - Xr[None, :, :]) / width) ** 2).sum(-1)).min(1)


def candidate_points(bounds: np.ndarray, n: int, rng: np.random.Generator, extra: list[np.ndarray]) -> np.ndarray:
    """``n`` Sobol points of the box and the rows of each of ``extra`` (clipped to the box), stacked."""
    lo, hi = bounds[:, 0], bounds[:, 1]
    parts = [sobol_points(bounds, n, rng)]
    for E in extra:
        if E.size:
            parts.append(np.clip(E, lo, hi))
    return np.vstack(parts)
