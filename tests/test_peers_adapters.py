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
    X0 = np.array([[0.15], [0.5], [0.85], [0.3]])
    d0 = [1, 0, 1, 0]
    return [(x, "real" if d else "sim") for x, d in zip(X0, d0, strict=True)]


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
    run = run_peer(prob, peer, seed=3, budget=10.0, design=_design(), max_iters=2)
    tr = run["trace"]
    assert [e["origin"] for e in tr[:4]] == ["enqueued"] * 4 and tr[3]["cost"] == 8.0
    prop = tr[4:]
    assert 1 <= len(prop) <= 2 and all(e["origin"] == "proposed" for e in prop)
    assert all(e["source"] in ("sim", "real") for e in prop)
    assert all(0.0 <= e["x"][0] <= 1.0 for e in prop)
    # regret of a point of [0, 1] against the brute-force optimum is >= 0 and bounded by the range of f
    assert all(e["regret"] is not None and 0.0 <= e["regret"] <= 22.0 for e in tr[1:])
    assert len(run["proposal_seconds"]) == len(prop) and all(s > 0 for s in run["proposal_seconds"])
    np.testing.assert_allclose(np.diff([e["cost"] for e in tr[3:]]),
                               [3.0 if e["source"] == "real" else 1.0 for e in prop])
    # the recommendation is a point of the box and the real source's value there is finite
    assert all(len(e["rec_x"]) == 1 and 0.0 <= e["rec_x"][0] <= 1.0 for e in tr[1:])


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
