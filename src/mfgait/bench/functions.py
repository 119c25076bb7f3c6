"""Two-source test functions (vectorized: ``X`` of shape (n, d) -> (n,)), all posed as minimization.

Formulas follow the original references (checked against the notes in
``/work/shared/reference/entropy-search.md`` Sec. 3); where emukit's code differs, that is said.

- Forrester (Forrester et al. 2008): f_real = (6x-2)^2 sin(12x-4); f_sim = 0.5 f_real + 10(x-0.5) + 5
  (A=0.5, B=10, C=-5). The sim minimum (x ~ 0.09) lies in the wrong basin; the real one is x* ~ 0.7572.
- Currin exponential (Currin et al. 1991; Xiong et al. 2013 low fidelity): usually *maximized*, so here
  f_real = -C(x) and f_sim = -C_low(x). C(x) = [1 - exp(-1/(2 x2))] (2300x1^3 + 1900x1^2 + 2092x1 + 60)
  / (100x1^3 + 500x1^2 + 4x1 + 20), with its limit 1 for the bracket at x2 = 0;
  C_low = 1/4 sum of C at (x1 +- 0.05, x2 + 0.05) and (x1 +- 0.05, max(0, x2 - 0.05)).
- Park "function 1" (Park 1991; Xiong et al. 2013), also maximized in the MF literature, so negated:
  P(x) = (x1/2)[sqrt(1 + (x2 + x3^2) x4 / x1^2) - 1] + (x1 + 3 x4) exp(1 + sin x3) with **x3^2** (emukit's
  code has x2 + x3, a bug); written as (sqrt(x1^2 + (x2 + x3^2) x4) - x1)/2 + ..., the same value for
  x1 > 0 and the continuous limit at x1 = 0. P_low = (1 + sin(x1)/10) P - 2 x1 + x2^2 + x3^2 + 0.5.
- Branin, two sources: f_real = Branin B(x) (min 0.397887); f_sim = 10 sqrt(B(x - 2)) + 2(x1 - 0.5)
  - 3(3 x2 - 1) - 1, the "medium fidelity" of the 3-source MF Branin (emukit's f_m without the 1/100).
- Hartmann-3, two sources: emukit codes +sum alpha_i exp(...) (a maximization); negated here to the
  usual minimization form f = -sum_i alpha_i exp(-sum_j A_ij (x_j - P_ij)^2), min -3.86278. The sim
  source uses emukit's lowest fidelity alpha + 2 delta, delta = (0.01, -0.01, -0.1, 0.1).
"""

from __future__ import annotations

import numpy as np


def _cols(X: np.ndarray, d: int) -> list[np.ndarray]:
    X = np.asarray(X, dtype=float).reshape(-1, d)
    return [X[:, j] for j in range(d)]


# ---------------------------------------------------------------- Forrester
def forrester_real(X: np.ndarray) -> np.ndarray:
    (x,) = _cols(X, 1)
    return (6 * x - 2) ** 2 * np.sin(12 * x - 4)


def forrester_sim(X: np.ndarray) -> np.ndarray:
    (x,) = _cols(X, 1)
    return 0.5 * forrester_real(X) + 10 * (x - 0.5) + 5


# ---------------------------------------------------------------- Currin
def currin(X: np.ndarray) -> np.ndarray:
    """The Currin exponential function C(x) (to be maximized), x in [0, 1]^2."""
    x1, x2 = _cols(X, 2)
    with np.errstate(divide="ignore", over="ignore"):
        factor = np.where(x2 > 0, 1.0 - np.exp(-1.0 / (2.0 * np.where(x2 > 0, x2, 1.0))), 1.0)
    num = 2300 * x1**3 + 1900 * x1**2 + 2092 * x1 + 60
    den = 100 * x1**3 + 500 * x1**2 + 4 * x1 + 20
    return factor * num / den


def currin_low(X: np.ndarray) -> np.ndarray:
    x1, x2 = _cols(X, 2)
    up = x2 + 0.05
    down = np.maximum(0.0, x2 - 0.05)
    total = np.zeros_like(x1)
    for a in (x1 + 0.05, x1 - 0.05):
        for b in (up, down):
            total += currin(np.column_stack([a, b]))
    return total / 4.0


def currin_real(X: np.ndarray) -> np.ndarray:
    return -currin(X)


def currin_sim(X: np.ndarray) -> np.ndarray:
    return -currin_low(X)


# ---------------------------------------------------------------- Park
def park(X: np.ndarray) -> np.ndarray:
    """Park's function 1 (to be maximized), x in [0, 1]^4, with the reference (x2 + x3^2)."""
    x1, x2, x3, x4 = _cols(X, 4)
    a = (x2 + x3**2) * x4
    return 0.5 * (np.sqrt(x1**2 + a) - x1) + (x1 + 3 * x4) * np.exp(1 + np.sin(x3))


def park_low(X: np.ndarray) -> np.ndarray:
    x1, x2, x3, _ = _cols(X, 4)
    return (1 + np.sin(x1) / 10) * park(X) - 2 * x1 + x2**2 + x3**2 + 0.5


def park_real(X: np.ndarray) -> np.ndarray:
    return -park(X)


def park_sim(X: np.ndarray) -> np.ndarray:
    return -park_low(X)


# ---------------------------------------------------------------- Branin
def branin(X: np.ndarray) -> np.ndarray:
    x1, x2 = _cols(X, 2)
    b, c, t = 5.1 / (4 * np.pi**2), 5 / np.pi, 1 / (8 * np.pi)
    return (x2 - b * x1**2 + c * x1 - 6) ** 2 + 10 * (1 - t) * np.cos(x1) + 10


def branin_real(X: np.ndarray) -> np.ndarray:
    return branin(X)


def branin_sim(X: np.ndarray) -> np.ndarray:
    x1, x2 = _cols(X, 2)
    shifted = np.column_stack([x1 - 2, x2 - 2])
    return 10 * np.sqrt(branin(shifted)) + 2 * (x1 - 0.5) - 3 * (3 * x2 - 1) - 1


# ---------------------------------------------------------------- Hartmann-3
HARTMANN3_A = np.array([[3.0, 10, 30], [0.1, 10, 35], [3.0, 10, 30], [0.1, 10, 35]])
HARTMANN3_P = 1e-4 * np.array([[3689, 1170, 2673], [4699, 4387, 7470], [1091, 8732, 5547], [381, 5743, 8828]])
HARTMANN3_ALPHA = np.array([1.0, 1.2, 3.0, 3.2])
HARTMANN3_DELTA = np.array([0.01, -0.01, -0.1, 0.1])


def _hartmann3(X: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    X = np.asarray(X, dtype=float).reshape(-1, 3)
    e = np.exp(-np.einsum("ij,nij->ni", HARTMANN3_A, (X[:, None, :] - HARTMANN3_P[None]) ** 2))
    return -(e @ alpha)


def hartmann3_real(X: np.ndarray) -> np.ndarray:
    return _hartmann3(X, HARTMANN3_ALPHA)


def hartmann3_sim(X: np.ndarray) -> np.ndarray:
    return _hartmann3(X, HARTMANN3_ALPHA + 2 * HARTMANN3_DELTA)


# ---------------------------------------------------------------- truth tests (Styblinski-Tang, 2-D)
def styblinski_tang(X: np.ndarray) -> np.ndarray:
    """Styblinski-Tang, 0.5 sum_i (x_i^4 - 16 x_i^2 + 5 x_i), x in [-5, 5]^2: four basins, the global
    minimum -78.3323 at x_i = -2.903534 (Styblinski and Tang 1990)."""
    x1, x2 = _cols(X, 2)
    return 0.5 * (x1**4 - 16 * x1**2 + 5 * x1 + x2**4 - 16 * x2**2 + 5 * x2)


def small_smooth_bias(X: np.ndarray) -> np.ndarray:
    """An offset of 3 plus a slow wave of amplitude 2 (std about 1 on the box, 2% of Styblinski-Tang's 46)."""
    x1, x2 = _cols(X, 2)
    return 3.0 + 2.0 * np.sin(0.3 * x1 + 0.5) * np.cos(0.25 * x2)


def nearly_right_sim(X: np.ndarray) -> np.ndarray:
    return styblinski_tang(X) + small_smooth_bias(X)


def unrelated_sim(X: np.ndarray) -> np.ndarray:
    """A wave with its minimum in another corner (correlation 0.16 with Styblinski-Tang on the box)."""
    x1, x2 = _cols(X, 2)
    return 40.0 * np.sin(0.8 * x1 + 1.0) * np.cos(0.6 * x2 - 0.5) + 4.0 * x2
