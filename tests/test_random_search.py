import numpy as np

from mfgait.bo.random_search import random_search_step


def test_first_point_uniform_in_bounds():
    bounds = np.array([[0.0, 4.0], [-1.0, 1.0]])
    rng = np.random.default_rng(0)
    pts = np.array([random_search_step(bounds, np.empty((0, 2)), np.empty(0), rng) for _ in range(2000)])
    assert np.all(pts >= bounds[:, 0]) and np.all(pts <= bounds[:, 1])
    # uniform: means near the centre, spread over the box
    assert np.allclose(pts.mean(axis=0), bounds.mean(axis=1), atol=0.1)


def test_follows_algorithm_1_perturbs_best_and_clips():
    bounds = np.array([[0.0, 1.0], [0.0, 1.0]])
    X = np.array([[0.5, 0.5], [0.99, 0.01], [0.2, 0.2]])
    y = np.array([3.0, 1.0, 2.0])  # best is the corner-ish point
    rng = np.random.default_rng(1)
    rho = 0.125
    pts = np.array([random_search_step(bounds, X, y, rng, rho=rho) for _ in range(3000)])
    assert np.all(pts >= 0.0) and np.all(pts <= 1.0)
    assert np.all(np.abs(pts - X[1]) <= rho + 1e-12)
    # clipping makes the boundary values reachable
    assert np.isclose(pts[:, 0].max(), 1.0) and np.isclose(pts[:, 1].min(), 0.0)


def test_rho_must_be_positive():
    import pytest

    with pytest.raises(ValueError, match="rho"):
        random_search_step(np.array([[0.0, 1.0]]), np.zeros((1, 1)), np.zeros(1), np.random.default_rng(), rho=0)
