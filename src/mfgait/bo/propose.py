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

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from mfgait.bo.random_search import random_search_step

METHODS = ("mfes", "es", "ei", "random")
SOURCES = ("sim", "real")


@dataclass
class ModelSpec:
    """Hyperparameters of the multi-fidelity GP (JSON-able).

    ``lengthscales=None`` means the thesis default width/8 per dimension (Sec. 5.2).
    ``std_sim`` and ``std_err`` are the signal std of k_sim and k_eps; see :meth:`from_thesis`
    for the (s_tot, kappa) parametrization (5.13).
    """

    kernel: str = "rq"
    lengthscales: list[float] | None = None
    alpha: float = 0.25
    std_sim: float = 6.0
    std_err: float = 8.0
    mean_sim: float = 0.0
    mean_err: float = 0.0
    noise_sim: float = 0.1
    noise_real: float = 1.0
    fit: bool = False

    @classmethod
    def from_thesis(cls, s_tot: float, kappa: float, **kw: Any) -> ModelSpec:
        """s_sim = kappa s_tot, s_eps = s_tot sqrt(1 - kappa^2) (5.13)."""
        if not s_tot > 0:
            raise ValueError(f"s_tot must be > 0, got {s_tot}")
        if not 0.0 <= kappa <= 1.0:
            raise ValueError(f"kappa must be in [0, 1], got {kappa}")
        return cls(std_sim=kappa * s_tot, std_err=s_tot * float(np.sqrt(1.0 - kappa**2)), **kw)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> ModelSpec:
        return cls(**d)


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
