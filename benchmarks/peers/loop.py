"""One optimization run of a peer under mfgait's benchmark protocol.

The protocol pieces (initial design, budget rule, regret) are passed in, so that ``compare`` can hand
over exactly those of ``mfgait bench``. The run:

1. starts from the initial design ``(X0, delta0)`` evaluated on the problem; its cost counts;
2. repeats until the next query would exceed the total-cost budget: the peer refits on the whole
   history and proposes ``(x, source)``; the problem is evaluated; the cost is added;
3. after every observation records the cumulative cost, the number of real evaluations and the
   inference regret ``regret(problem, rec_x)`` of the peer's recommendation (the minimizer of its
   real-source posterior mean). The recommendation after observation t comes from the model that
   the peer fits for proposal t + 1 (same data); after the last one a final fit gives it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from benchmarks.peers.common import PeerMethod


def run_peer(
    problem,
    method: PeerMethod,
    seed: int,
    budget: float,
    X0: np.ndarray,
    delta0: np.ndarray,
    regret: Callable[[object, np.ndarray], float],
    max_iters: int = 1000,
    stop_on_overshoot: bool = True,
) -> dict:
    """Run ``method`` on ``problem``; return a JSON-able trace (lists aligned per observation after the design).

    ``stop_on_overshoot``: stop when the proposed query's cost would take the total past ``budget``
    (mfgait's rule); otherwise the query is made and the run ends after it.
    """
    bounds = np.asarray(problem.bounds, dtype=float)
    costs = {k: float(v) for k, v in problem.costs.items()}
    X = np.asarray(X0, dtype=float).reshape(-1, bounds.shape[0]).copy()
    delta = np.asarray(delta0, dtype=int).reshape(-1).copy()
    y = np.array([problem(x, "real" if d == 1 else "sim") for x, d in zip(X, delta, strict=True)], dtype=float)
    spent = float(sum(costs["real"] if d == 1 else costs["sim"] for d in delta))
    trace: dict = {
        "method": method.name,
        "seed": int(seed),
        "init_cost": spent,
        "init_n": int(len(y)),
        "init_n_real": int(np.sum(delta == 1)),
        "cost": [],
        "n_real": [],
        "regret": [],
        "source": [],
        "x": [],
        "seconds": [],
        "fit_s": [],
        "acq_s": [],
        "cpu_s": [],
        "n_obs_at_proposal": [],
    }
    pending_rec = False  # the last entry of trace still waits for its recommendation's regret
    for it in range(max_iters):
        p = method.propose(bounds, costs, X, delta, y, seed=_seed(seed, len(y)))
        if pending_rec:
            trace["regret"].append(float(regret(problem, p.rec_x)))
            pending_rec = False
        else:
            trace["regret0"] = float(regret(problem, p.rec_x))  # recommendation from the initial design
        c = costs[p.source]
        if stop_on_overshoot and spent + c > budget + 1e-9:
            break
        y_new = float(problem(p.x, p.source))
        X = np.vstack([X, p.x.reshape(1, -1)])
        delta = np.append(delta, 1 if p.source == "real" else 0)
        y = np.append(y, y_new)
        spent += c
        trace["cost"].append(spent)
        trace["n_real"].append(int(np.sum(delta == 1)))
        trace["source"].append(p.source)
        trace["x"].append([float(v) for v in p.x])
        for k in ("seconds", "fit_s", "acq_s", "cpu_s"):
            trace[k].append(float(p.info[k]))
        trace["n_obs_at_proposal"].append(int(len(y) - 1))
        pending_rec = True
        if spent >= budget - 1e-9 or it == max_iters - 1:
            break
    if pending_rec:
        rec_x = method.recommend(bounds, X, delta, y, seed=_seed(seed, len(y)))
        trace["regret"].append(float(regret(problem, rec_x)))
    return trace


def _seed(seed: int, n: int) -> int:
    """A per-proposal seed from the run's seed and the history length (same history, same proposal)."""
    return int(np.random.default_rng([int(seed), int(n)]).integers(2**31 - 1))
