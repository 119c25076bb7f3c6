"""One optimization run of a peer under the protocol of ``mfgait bench`` (``mfgait.bench.runner``).

The same protocol as mfgait's runner, step by step:

1. the initial design (a list of ``(x, source)``, from ``mfgait.bench.runner.initial_design``: real
   points first, then sim points) is evaluated and its cost counts towards the budget;
2. while the cumulative cost is below the budget (so the last query may overshoot it by less than one
   real cost, as with the study's ``max_cost`` stop rule): the peer refits on the whole history and
   proposes ``(x, source)``; the problem is evaluated;
3. after every observation the trace gets an entry with the cumulative cost, the numbers of real and
   sim evaluations, and the recommendation from the data so far with its inference regret
   ``f_real(x_rec) - optimum``. For the peers the recommendation is the minimizer of the peer's real
   posterior mean; after a proposed query it comes from the model fitted for the next proposal
   (same data, fitted once), after the last one and during the initial design from ``recommend``.

The trace entries have the keys of mfgait's runner, so its ``summarize`` / ``value_at_budget`` apply.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from benchmarks.peers.common import PeerMethod, Stopwatch


def regret_of(problem, x) -> float | None:
    """Inference regret ``f_real(x) - optimum`` (None without an optimum), as mfgait's runner computes it."""
    optimum = getattr(problem, "optimum", None)
    v = float(problem(np.asarray(x, dtype=float), "real"))
    if not math.isfinite(v):
        raise ValueError(f"problem returned a non-finite value {v!r} at x={list(x)} on 'real'")
    return None if optimum is None else v - float(optimum)


def run_peer(
    problem,
    method: PeerMethod,
    seed: int,
    budget: float,
    design: Sequence[tuple[np.ndarray, str]],
    max_iters: int = 10_000,
) -> dict:
    """Run ``method`` on ``problem`` from ``design`` until ``budget`` is spent; return the run (mfgait's shape)."""
    bounds = np.asarray(problem.bounds, dtype=float)
    d = bounds.shape[0]
    costs = {k: float(v) for k, v in problem.costs.items()}
    X = np.zeros((0, d))
    delta = np.zeros(0, dtype=int)
    y = np.zeros(0)
    trace: list[dict] = []
    proposal_seconds: list[float] = []
    cum_cost, n_real, n_sim = 0.0, 0, 0

    def set_recommendation(entry: dict, rec_x) -> None:
        entry["rec_x"] = None if rec_x is None else [float(v) for v in rec_x]
        entry["regret"] = None if rec_x is None else regret_of(problem, rec_x)

    def observe(x: np.ndarray, source: str, origin: str) -> dict:
        nonlocal X, delta, y, cum_cost, n_real, n_sim
        v = float(problem(np.asarray(x, dtype=float), source))
        if not math.isfinite(v):
            raise ValueError(f"problem returned a non-finite value {v!r} at x={list(x)} on {source!r}")
        X = np.vstack([X, np.asarray(x, dtype=float).reshape(1, d)])
        delta = np.append(delta, 1 if source == "real" else 0)
        y = np.append(y, v)
        cum_cost += costs[source]
        n_real += source == "real"
        n_sim += source == "sim"
        entry = {"iter": len(trace) + 1, "cost": cum_cost, "n_real": n_real, "n_sim": n_sim, "source": source,
                 "origin": origin, "x": [float(t) for t in x], "y": v}
        trace.append(entry)
        return entry

    def final_recommendation() -> np.ndarray | None:
        if n_real == 0:
            return None
        return method.recommend(bounds, X, delta, y, seed=_seed(seed, len(y)))

    with Stopwatch() as total:
        for x, source in design:
            if cum_cost >= budget:
                break
            if trace:
                set_recommendation(trace[-1], final_recommendation())
            observe(np.asarray(x, dtype=float), source, "enqueued")
        for _ in range(max_iters):
            if cum_cost >= budget:
                break
            p = method.propose(bounds, costs, X, delta, y, seed=_seed(seed, len(y)))
            if trace:
                set_recommendation(trace[-1], p.rec_x)
            if p.source not in costs:
                raise RuntimeError(f"{method.name} proposed source {p.source!r}, not one of {sorted(costs)}")
            x = np.clip(np.asarray(p.x, dtype=float).reshape(d), bounds[:, 0], bounds[:, 1])
            entry = observe(x, p.source, "proposed")
            entry.update({k: float(p.info[k]) for k in ("seconds", "fit_s", "acq_s", "cpu_s", "rec_s") if k in p.info})
            proposal_seconds.append(float(p.info["seconds"]))
        if trace:
            set_recommendation(trace[-1], final_recommendation())
    return {
        "method": method.name,
        "seed": int(seed),
        "seconds": total.wall,
        "median_ask_seconds": float(np.median(proposal_seconds)) if proposal_seconds else None,
        "proposal_seconds": proposal_seconds,
        "trace": trace,
    }


def _seed(seed: int, n: int) -> int:
    """A per-proposal seed from the run's seed and the history length (same history, same proposal)."""
    return int(np.random.default_rng([int(seed), int(n)]).integers(2**31 - 1))
