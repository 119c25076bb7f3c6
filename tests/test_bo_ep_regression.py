"""Regression: EP sites with runaway precision made the batched Cholesky in _ep_log_z fail.

The history is the first MF-ES proposal of `mfgait bench --problem forrester --methods mfes --seeds 1`
(found by the benchmark run); before the fix, propose raised LinAlgError("Matrix is not positive definite").
"""

import numpy as np

from mfgait.bo import ModelSpec, propose
from mfgait.bo.pmin import _cholesky_unit_floor

STATE = {
    "X": [[0.9254869901402049], [0.9954658962788812], [0.09094330768338676], [0.41435161039906865]],
    "delta": [1, 1, 0, 0],
    "y": [9.252302357719444, 15.716921691892793, 0.6653370187349346, 4.241125415476693],
    "spec": {
        "kernel": "rq",
        "lengthscales": [0.33],
        "alpha": 20.0,
        "std_sim": 4.1,
        "std_err": 3.1,
        "mean_sim": 5.2,
        "mean_err": -4.8,
        "noise_sim": 0.05140038910358559,
        "noise_real": 0.05140038910358559,
        "fit": False,
    },
    "rng": [0, 4],
}


def test_forrester_history_that_broke_ep_gives_a_proposal():
    p = propose(
        "mfes",
        np.array([[0.0, 1.0]]),
        {"sim": 1.0, "real": 3.0},
        ModelSpec.from_dict(STATE["spec"]),
        np.array(STATE["X"]),
        np.array(STATE["delta"]),
        np.array(STATE["y"]),
        np.random.default_rng(STATE["rng"]),
        {},
    )
    assert p.source in ("sim", "real")
    assert 0.0 <= float(p.x[0]) <= 1.0
    assert np.isfinite(p.info["dH_selected"])


def test_cholesky_fallback_floors_eigenvalues_and_flags_hopeless_cases():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((4, 4))
    good = np.eye(4) + A @ A.T
    slightly_indefinite = np.eye(4) - 1.5 * np.outer(np.ones(4), np.ones(4)) / 4  # eigenvalue -0.5
    L, ok = _cholesky_unit_floor(np.stack([good, slightly_indefinite]))
    assert np.allclose(L[0] @ L[0].T, good)
    assert ok[0] and ok[1]
    # the floored projection keeps B's eigenvectors with eigenvalues max(w, 1)
    w = np.linalg.eigvalsh(L[1] @ L[1].T)
    assert np.all(w >= 1.0 - 1e-12)
    assert np.all(np.isfinite(L))


def test_cholesky_fallback_flags_non_finite_problems_instead_of_raising():
    bad = np.eye(3)
    bad[0, 1] = bad[1, 0] = np.inf
    L, ok = _cholesky_unit_floor(np.stack([np.eye(3), np.full((3, 3), np.nan), 2 * np.eye(3)]))
    assert ok.tolist() == [True, False, True]
    assert np.allclose(L[2], np.sqrt(2) * np.eye(3))
