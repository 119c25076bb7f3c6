"""The parameter-magnitude penalty nu(theta) of thesis Eq. (5.6) (Fig. 5.2)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mfgait.errors import ConfigError

__all__ = ["Penalty", "penalty"]


def penalty(
    theta: float | np.ndarray | list,
    s: float = 7.5,
    gamma: float = 6.0,
    lam: float = 0.75,
    theta_max: float | np.ndarray | list | tuple = 4.0,
) -> float | np.ndarray:
    """nu(theta) = s / (1 + exp(-gamma (||theta||_2 - lam ||theta_max||_2)))   (5.6)

    A logistic step in the parameter norm: steepest (value ``s/2``) at ``||theta|| = lam ||theta_max||``.
    ``theta`` is one parameter vector (d,) (a scalar is a 1-vector) or a batch (n, d); ``theta_max`` is a
    scalar or the per-parameter maxima (d,). Returns a float for one vector, an (n,) array for a batch.
    Defaults are Fig. 5.2's (theta_max 4, s 7.5, lambda 0.75, gamma 6).
    """
    th = np.asarray(theta, dtype=float)
    tm = float(np.linalg.norm(np.atleast_1d(np.asarray(theta_max, dtype=float))))
    if th.ndim <= 1:
        norm = float(np.linalg.norm(np.atleast_1d(th)))
        return float(s * _logistic(gamma * (norm - lam * tm)))
    norm = np.linalg.norm(th, axis=-1)
    return s * _logistic(gamma * (norm - lam * tm))


def _logistic(z):
    """1 / (1 + exp(-z)) without overflow and with full relative precision on both tails."""
    z = np.asarray(z, dtype=float)
    ez = np.exp(-np.abs(z))  # in (0, 1]
    return np.where(z >= 0, 1.0 / (1.0 + ez), ez / (1.0 + ez))


@dataclass(frozen=True)
class Penalty:
    """The constants of (5.6) with validation; calling it evaluates :func:`penalty`."""

    s: float = 7.5
    gamma: float = 6.0
    lam: float = 0.75
    theta_max: tuple[float, ...] | float = 4.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, source: str | None = None) -> None:
        pre = f"{source}: " if source else ""
        for name in ("s", "gamma", "lam"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"{pre}penalty.{name} must be a finite number, got {v!r}")
        if self.s < 0:
            raise ConfigError(f"{pre}penalty.s must be >= 0, got {self.s!r}")
        if self.gamma < 0:
            raise ConfigError(f"{pre}penalty.gamma must be >= 0, got {self.gamma!r}")
        if not 0.0 <= self.lam <= 1.0:
            raise ConfigError(f"{pre}penalty.lam (lambda) must be in [0, 1], got {self.lam!r}")
        tm = np.atleast_1d(np.asarray(self.theta_max, dtype=float))
        if tm.size == 0 or not np.all(np.isfinite(tm)) or np.any(tm <= 0):
            raise ConfigError(f"{pre}penalty.theta_max must be positive finite number(s), got {self.theta_max!r}")

    def __call__(self, theta: float | np.ndarray | list) -> float | np.ndarray:
        return penalty(theta, s=self.s, gamma=self.gamma, lam=self.lam, theta_max=self.theta_max)
