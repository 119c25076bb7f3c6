"""One entry point for every optimization method: ``propose`` and ``recommend``.

The study layer calls these with the full history; they hold no state between calls, so a study
rebuilt from storage proposes exactly what an uninterrupted run would (given the same ``rng``).

Methods (``METHODS``):
- ``"mfes"``: Multi-Fidelity Entropy Search, argmax over theta and source of dH_i(theta)/u_i (4.21);
- ``"es"``: Entropy Search on the real source only;
- ``"ei"``: Expected Improvement on the real source only;
- ``"random"``: Random Search (Algorithm 1) on the real source.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mfgait.bo.random_search import random_search_step
from mfgait.bo.spec import ModelSpec

METHODS = ("mfes", "es", "ei", "random")
SOURCES = ("sim", "real")


@dataclass
class Proposal:
    x: np.ndarray
    source: str
    info: dict = field(default_factory=dict)


def propose(
    method: str,
    bounds: np.ndarray,
    costs: dict[str, float],
    spec: ModelSpec,
    X: np.ndarray,
    delta: np.ndarray,
    y: np.ndarray,
    rng: np.random.Generator,
    options: dict | None = None,
) -> Proposal:
    """The next query (parameters and source) for ``method`` given the history (X, delta, y)."""
    options = dict(options or {})
    bounds = np.asarray(bounds, dtype=float)
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    X = np.asarray(X, dtype=float).reshape(-1, bounds.shape[0])
    delta = np.asarray(delta, dtype=int).reshape(-1)
    y = np.asarray(y, dtype=float).reshape(-1)
    if method == "random":
        real = delta == 1
        x = random_search_step(bounds, X[real], y[real], rng, rho=float(options.get("rho", 0.125)))
        return Proposal(x=x, source="real", info={"acq": None, "dH": None, "dH_selected": None})
    raise NotImplementedError(f"method {method!r} is being built")  # filled in by the bo work


def recommend(
    bounds: np.ndarray,
    spec: ModelSpec,
    X: np.ndarray,
    delta: np.ndarray,
    y: np.ndarray,
    rng: np.random.Generator,
) -> dict:
    """Minimizer of the real-source posterior mean with its mean and std; best observed real value."""
    raise NotImplementedError("recommend is being built")  # filled in by the bo work
