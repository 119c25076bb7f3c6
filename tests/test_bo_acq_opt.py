"""Acquisition optimizer: batched finite-difference L-BFGS-B finds known maxima inside the box."""

from __future__ import annotations

import numpy as np

from mfgait.bo.acq_opt import distinct_top, maximize, refine, sobol_points


def _quad(c: np.ndarray, scale: np.ndarray):
    def f(P: np.ndarray) -> np.ndarray:
        return -np.sum(((P - c) / scale) ** 2, axis=1)

    return f


def test_refine_interior_and_bound_optimum() -> None:
    bounds = np.array([[-2.0, 2.0], [0.0, 10.0], [5.0, 6.0]])
    c = np.array([0.7, 3.3, 5.25])
    x, v, _ = refine(_quad(c, np.array([1.0, 5.0, 0.3])), np.array([-1.5, 9.0, 5.9]), bounds, maxiter=50)
    assert np.allclose(x, c, atol=1e-4) and v > -1e-8
    c_out = np.array([3.0, 3.3, 5.25])  # optimum outside: the first coordinate ends on its upper bound
    x, _, _ = refine(_quad(c_out, np.ones(3)), np.array([0.0, 5.0, 5.5]), bounds, maxiter=50)
    assert abs(x[0] - 2.0) < 1e-9 and np.allclose(x[1:], c_out[1:], atol=1e-4)


def test_maximize_and_helpers() -> None:
    rng = np.random.default_rng(0)
    bounds = np.array([[0.0, 1.0]] * 3)
    P = sobol_points(bounds, 100, rng)
    assert P.shape == (100, 3) and np.all((P >= 0) & (P <= 1))
    assert np.array_equal(P, sobol_points(bounds, 100, np.random.default_rng(0)))
    c = np.array([0.2, 0.9, 0.4])
    x, v, info = maximize(_quad(c, np.ones(3)), bounds, P, n_local=2)
    assert np.allclose(x, c, atol=1e-4) and info["n_local"] == 2
    idx = distinct_top(np.array([[0.0], [0.001], [0.5]]), np.array([3.0, 2.0, 1.0]), 2, 0.01)
    assert idx == [0, 2]
