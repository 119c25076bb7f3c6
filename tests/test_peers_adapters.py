"""Smoke tests of the peer adapters (emukit MISO-ES, BoTorch qMF-MES and qMFKG): one short run each.

Marked ``peers`` and skipped when the optional extra (``pip install -e '.[peers]'``) is not installed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.peers

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _forrester(x):
    return (6 * x - 2) ** 2 * np.sin(12 * x - 4)


class ForresterPair:
    """Local two-source Forrester (low fidelity 0.5 f + 10 (x - 0.5) + 5, minimum in the wrong basin)."""

    bounds = [(0.0, 1.0)]
    costs = {"sim": 1.0, "real": 3.0}
    optimum = -6.020740055767083

    def __call__(self, x, source):
        x = float(np.asarray(x).reshape(-1)[0])
        f = _forrester(x)
        return f if source == "real" else 0.5 * f + 10 * (x - 0.5) + 5


def _design():
    X0 = np.linspace(0.05, 0.95, 7).reshape(-1, 1)
    d0 = np.array([0, 1, 0, 1, 0, 1, 0])
    return X0, d0


def _make(name):
    if name == "emukit":
        pytest.importorskip("emukit")
        pytest.importorskip("GPy")
        from benchmarks.peers.emukit_miso import EmukitMisoES

        # fewer anchors than emukit's 1000 keep this smoke test short; the benchmark uses the default
        return EmukitMisoES(num_anchor_samples=100, n_optimization_restarts=2)
    pytest.importorskip("torch")
    pytest.importorskip("botorch")
    from benchmarks.peers.botorch_mf import BotorchMFKG, BotorchMFMES

    if name == "mfmes":
        return BotorchMFMES(n_candidates=200, num_restarts=2, raw_samples=64)
    return BotorchMFKG(num_fantasies=8, num_restarts=2, raw_samples=32, maxiter=50)


@pytest.mark.parametrize("name", ["emukit", "mfmes", "mfkg"])
def test_adapter_short_run(name):
    from benchmarks.peers.loop import run_peer

    peer = _make(name)
    prob = ForresterPair()
    X0, d0 = _design()
    tr = run_peer(prob, peer, seed=3, budget=19.0, X0=X0, delta0=d0,
                  regret=lambda p, x: p(x, "real") - p.optimum, max_iters=2)
    assert tr["init_cost"] == 13.0
    assert 1 <= len(tr["cost"]) <= 2
    assert len(tr["regret"]) == len(tr["cost"]) == len(tr["source"]) == len(tr["seconds"])
    assert set(tr["source"]) <= {"sim", "real"}
    assert all(0.0 <= x[0] <= 1.0 for x in tr["x"])
    # regret of a point of [0, 1] against the brute-force optimum is >= 0 and bounded by the range of f
    assert all(0.0 <= r <= 22.0 for r in [tr["regret0"], *tr["regret"]])
    assert all(s > 0 for s in tr["seconds"])
    np.testing.assert_allclose(np.diff([13.0, *tr["cost"]]), [3.0 if s == "real" else 1.0 for s in tr["source"]])


@pytest.mark.parametrize("name", ["emukit", "mfmes"])
def test_real_mean_fits_the_real_source_and_recommendation_is_its_minimizer(name):
    peer = _make(name)
    prob = ForresterPair()
    X = np.linspace(0.0, 1.0, 9).reshape(-1, 1)
    Xr = np.linspace(0.0, 1.0, 11).reshape(-1, 1)
    Xa = np.vstack([X, Xr])
    delta = np.r_[np.zeros(len(X), int), np.ones(len(Xr), int)]
    y = np.array([prob(x, "real" if d else "sim") for x, d in zip(Xa, delta, strict=True)])
    mean = peer.mean_function(prob.bounds, Xa, delta, y, seed=5)
    # the "real" mean interpolates the real observations, not the sim ones (sources not swapped)
    yr = np.array([prob(x, "real") for x in Xr])
    ys = np.array([prob(x, "sim") for x in Xr])
    err_real = np.max(np.abs(mean(Xr) - yr))
    err_sim = np.max(np.abs(mean(Xr) - ys))
    assert err_real < 1.0 < err_sim
    # the recommendation is the minimizer of that mean (brute force on a fine grid)
    grid = np.linspace(0, 1, 4001).reshape(-1, 1)
    m = mean(grid)
    rec = peer.recommend(prob.bounds, Xa, delta, y, seed=5)
    assert float(mean(rec.reshape(1, -1))[0]) <= float(m.min()) + 1e-6
    assert abs(rec[0] - grid[np.argmin(m), 0]) < 0.01
