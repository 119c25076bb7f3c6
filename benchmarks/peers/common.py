"""What every peer adapter shares: the protocol, unit-cube scaling, timing and the recommendation rule.

Every peer works on the unit cube internally (inputs scaled by the problem's bounds) and is stateless
between calls: ``propose`` refits the peer's model on the whole history, exactly as mfgait's
``propose`` does, so a proposal's time includes the fit.

The recommendation rule is the same for every peer: the minimizer of that peer's own posterior mean
of the *real* source (``minimize_mean``), found by scoring random points plus the observed real
points and refining the best few with L-BFGS-B inside the unit cube.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.optimize import minimize

SOURCES = ("sim", "real")


@dataclass
class PeerProposal:
    """One proposal of a peer: the query, and the recommendation of the model fitted for it.

    ``x`` and ``rec_x`` are in the problem's own coordinates. ``rec_x`` is the minimizer of the
    real-source posterior mean of the model fitted to the history *before* this query, i.e. the
    recommendation after the previous observation; the runner uses it so that each history is fitted once.
    ``info`` holds ``fit_s`` and ``acq_s`` (wall seconds), ``cpu_s`` and the acquisition values.
    """

    x: np.ndarray
    source: str
    rec_x: np.ndarray
    info: dict = field(default_factory=dict)


class PeerMethod(Protocol):
    """A peer optimizer behind mfgait's propose/recommend shape."""

    name: str

    def propose(
        self,
        bounds: np.ndarray,
        costs: dict[str, float],
        X: np.ndarray,
        delta: np.ndarray,
        y: np.ndarray,
        seed: int,
    ) -> PeerProposal: ...

    def recommend(self, bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
        ...


def to_unit(X: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Scale ``X`` (n, d) from the box ``bounds`` (d, 2) to the unit cube."""
    bounds = np.asarray(bounds, dtype=float)
    lo, hi = bounds[:, 0], bounds[:, 1]
    return (np.asarray(X, dtype=float) - lo) / (hi - lo)


def from_unit(U: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_unit`, clipped to the box."""
    bounds = np.asarray(bounds, dtype=float)
    lo, hi = bounds[:, 0], bounds[:, 1]
    return np.clip(lo + np.asarray(U, dtype=float) * (hi - lo), lo, hi)


def standardize(y: np.ndarray) -> tuple[np.ndarray, float, float]:
    """``(y - m) / s`` with the mean and std of all observations (s = 1 when they are all equal)."""
    y = np.asarray(y, dtype=float)
    m = float(np.mean(y))
    s = float(np.std(y))
    if not s > 1e-12:
        s = 1.0
    return (y - m) / s, m, s


def minimize_mean(
    mean_fn: Callable[[np.ndarray], np.ndarray],
    dim: int,
    rng: np.random.Generator,
    starts: np.ndarray | None = None,
    n_random: int = 1000,
    n_local: int = 5,
) -> np.ndarray:
    """Minimizer over the unit cube of a vectorized posterior mean ``mean_fn((m, dim)) -> (m,)``.

    Scores ``n_random`` uniform points plus ``starts`` (e.g. the observed real points), then runs
    L-BFGS-B (finite-difference gradients) from the ``n_local`` best; returns the best point found.
    """
    cand = rng.random((n_random, dim))
    if starts is not None and len(starts):
        cand = np.vstack([np.clip(np.asarray(starts, dtype=float).reshape(-1, dim), 0.0, 1.0), cand])
    vals = np.asarray(mean_fn(cand), dtype=float).reshape(-1)
    vals = np.where(np.isfinite(vals), vals, np.inf)
    order = np.argsort(vals)[:n_local]
    best_x, best_v = cand[order[0]].copy(), float(vals[order[0]])

    def f(u: np.ndarray) -> float:
        v = float(np.asarray(mean_fn(u.reshape(1, dim))).reshape(-1)[0])
        return v if np.isfinite(v) else 1e300

    for i in order:
        res = minimize(f, cand[i], method="L-BFGS-B", bounds=[(0.0, 1.0)] * dim, options={"maxiter": 200})
        if res.fun < best_v:
            best_x, best_v = np.clip(res.x, 0.0, 1.0), float(res.fun)
    return best_x


class Stopwatch:
    """Wall and CPU seconds of a block: ``with Stopwatch() as sw: ...; sw.wall, sw.cpu``."""

    def __enter__(self) -> Stopwatch:
        self._w0 = time.perf_counter()
        self._c0 = time.process_time()
        return self

    def __exit__(self, *exc: object) -> None:
        self.wall = time.perf_counter() - self._w0
        self.cpu = time.process_time() - self._c0


def check_history(bounds: np.ndarray, X: np.ndarray, delta: np.ndarray, y: np.ndarray) -> tuple:
    """Arrays with the shapes the adapters expect: bounds (d, 2), X (n, d), delta (n,) int, y (n,)."""
    bounds = np.asarray(bounds, dtype=float).reshape(-1, 2)
    d = bounds.shape[0]
    X = np.asarray(X, dtype=float).reshape(-1, d)
    delta = np.asarray(delta, dtype=int).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    if not (len(X) == len(delta) == len(y)):
        raise ValueError(f"history lengths differ: X {len(X)}, delta {len(delta)}, y {len(y)}")
    if len(y) == 0 or not np.any(delta == 1):
        raise ValueError("the peers need at least one real observation in the initial design")
    return bounds, X, delta, y
