"""Is the fall model calibrated on the real robot? A posterior predictive check of the real falls.

Each real trial proposed under the fall constraint stores the predicted real fall probability ``p_i`` at its
point (``info["p_fall"]``), and its outcome says whether the robot fell. If the model is calibrated, the
number of falls ``X = sum_i B_i`` with independent ``B_i ~ Bernoulli(p_i)`` (each prediction made before its
trial, from the data before it) has the Poisson-binomial distribution, whose upper tail ``P(X >= k)`` at the
observed count ``k`` is the one-sided p-value of "the robot falls no more often than predicted" (Gelman,
Meng & Stern, "Posterior predictive assessment of model fitness via realized discrepancies", Statistica
Sinica 1996, with the count as the discrepancy; the prediction of trial i is conditioned on the outcomes
before it, so the count is a sum of one-step-ahead predictions, as in Dawid's prequential analysis).

The tail is computed exactly by the standard dynamic programme over the trials (``O(n k)``): after trial i,
``P(X_i = j) = P(X_{i-1} = j) (1 - p_i) + P(X_{i-1} = j - 1) p_i``, with the mass at ``j >= k`` pooled.

A small p-value says the robot falls where the model, in practice the simulation, says it walks: the
fall model's prior on the sim-to-real difference of the fall boundary (``FallSpec.std_err``) is too narrow
for this robot (docs/RESULTS.md (K): under the pushed protocol the proxy fell in 18 of 20 trials at gains
where the simulation fell in none). The check cannot make a real trial safe; it tells the operator, after
the falls, that the model's fall probabilities are not to be trusted for this robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

WARN_BELOW = 0.05  # the p-value under which learn warns the operator (a conventional one-sided 5% level)


@dataclass(frozen=True)
class FallCalibration:
    """The check over ``n`` real trials: ``observed`` falls, ``expected = sum p_i`` and ``p_value =
    P(X >= observed)`` under the model's predictions."""

    n: int
    observed: int
    expected: float
    p_value: float

    @property
    def under_predicts(self) -> bool:
        """Whether the robot fell significantly more often than predicted (``p_value < WARN_BELOW``)."""
        return self.observed > 0 and self.p_value < WARN_BELOW

    def to_dict(self) -> dict:
        """JSON (what the real backend's request shows), with ``under_predicts``."""
        return {"n": self.n, "observed": self.observed, "expected": self.expected, "p_value": self.p_value,
                "under_predicts": self.under_predicts}


def upper_tail(p: np.ndarray, k: int) -> float:
    """``P(X >= k)`` for ``X`` the sum of independent Bernoulli(``p_i``) (Poisson-binomial), exactly."""
    p = np.asarray(p, dtype=float).reshape(-1)
    if not np.all((p >= 0.0) & (p <= 1.0)):
        raise ValueError("fall calibration: probabilities must be in [0, 1]")
    if k <= 0:
        return 1.0
    if k > p.size:
        return 0.0
    mass = np.zeros(k + 1)  # mass[j] = P(X = j) for j < k, mass[k] = P(X >= k)
    mass[0] = 1.0
    for pi in p:
        top = mass[k] + mass[k - 1] * pi  # reaching k or staying at >= k
        mass[1:k] = mass[1:k] * (1.0 - pi) + mass[: k - 1] * pi
        mass[0] *= 1.0 - pi
        mass[k] = top
    return float(min(1.0, max(0.0, mass[k])))


def check(p_fall: np.ndarray, fell: np.ndarray) -> FallCalibration:
    """The check for real trials with predicted fall probabilities ``p_fall`` and outcomes ``fell``."""
    p = np.asarray(p_fall, dtype=float).reshape(-1)
    f = np.asarray(fell, dtype=bool).reshape(-1)
    if p.size != f.size:
        raise ValueError(f"fall calibration: {p.size} predictions for {f.size} outcomes")
    k = int(f.sum())
    return FallCalibration(int(p.size), k, float(p.sum()), upper_tail(p, k))
