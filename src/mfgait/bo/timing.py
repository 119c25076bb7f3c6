"""Timing of one ``propose`` call (the speed goal: median <= 1 s at n = 150 in 4D, 50 representers).

Run ``python -m mfgait.bo.timing [--n 150] [--d 4] [--repeats 7]``; ``mfgait bench --speed`` is the
official measurement, this is a quick check of the numerics alone.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mfgait.bo.propose import propose
from mfgait.bo.spec import ModelSpec


def synthetic_history(n: int, d: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A two-source history on [0, 1]^d: 2/3 sim, 1/3 real, smooth cost with a smooth sim error."""
    rng = np.random.default_rng(seed)
    bounds = np.array([[0.0, 1.0]] * d)
    X = rng.random((n, d))
    delta = (np.arange(n) % 3 == 0).astype(int)
    f_sim = np.sum((X - 0.3) ** 2, axis=1) * 10 + np.sin(5 * X).sum(1)
    err = 2.0 * np.cos(3 * X[:, 0]) + 1.0
    y = f_sim + delta * err + 0.1 * rng.standard_normal(n)
    return bounds, X, delta, y


def time_propose(
    n: int = 150, d: int = 4, method: str = "mfes", repeats: int = 5, n_representers: int = 50, seed: int = 0
) -> dict:
    """Seconds per ``propose`` call (list, median) on a synthetic history of n observations in d dims."""
    bounds, X, delta, y = synthetic_history(n, d, seed)
    spec = ModelSpec(lengthscales=[0.2] * d, std_sim=6.0, std_err=8.0, noise_sim=0.1, noise_real=0.5, fit=False)
    costs = {"sim": 1.0, "real": 3.0}
    times = []
    for r in range(repeats):
        rng = np.random.default_rng([seed, r])
        t = time.perf_counter()
        p = propose(method, bounds, costs, spec, X, delta, y, rng, {"n_representers": n_representers})
        times.append(time.perf_counter() - t)
    return {
        "n": n,
        "d": d,
        "method": method,
        "seconds": times,
        "median": float(np.median(times)),
        "last_source": p.source,
        "ep_sweeps": p.info.get("ep_sweeps"),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, nargs="+", default=[150])
    ap.add_argument("--d", type=int, nargs="+", default=[4])
    ap.add_argument("--method", default="mfes")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    for d in a.d:
        for n in a.n:
            r = time_propose(n, d, a.method, a.repeats)
            print(
                f"{a.method} n={n} d={d}: median {r['median']:.3f} s  "
                f"(runs {', '.join(f'{t:.3f}' for t in r['seconds'])}; EP sweeps {r['ep_sweeps']})"
            )


if __name__ == "__main__":
    main()
