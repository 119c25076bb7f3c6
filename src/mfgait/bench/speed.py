"""Speed benchmark: wall-clock seconds per ``Study.ask()`` against the number of observations.

For d in (2, 4) and n in (50, 150, 300, 600): a study (method ``mfes`` by default, sources sim 1 and
real 3) is filled with n complete trials at uniform random points, alternating sim and real, with the
values of a smooth two-source function; then ``ask(new=True)`` is timed ``repeats`` times (each ask is a
full proposal: model build, representer points, p_min, acquisition optimization over both sources,
and the stored recommendation) and the median is reported, with the median of the proposal and
recommendation parts stored by the study in each trial's info.
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

import numpy as np

from mfgait.bo import ModelSpec
from mfgait.study import Study


def smooth_function(X: np.ndarray, source: str) -> np.ndarray:
    """A smooth test function on [0, 1]^d; the sim source adds a smooth bias."""
    X = np.atleast_2d(X)
    real = np.sum(np.sin(3.0 * X) * np.cos(2.0 * X[:, ::-1]), axis=1) + np.sum((X - 0.4) ** 2, axis=1)
    if source == "sim":
        return real + 0.3 * np.sin(4.0 * X[:, 0]) + 0.1
    return real


def time_ask(d: int, n: int, method: str = "mfes", repeats: int = 3, options: dict | None = None,
             seed: int = 0, workdir: Path | None = None) -> dict:
    """Median seconds per ask() with ``n`` observations in ``d`` dimensions."""
    with tempfile.TemporaryDirectory(prefix="mfgait-speed-", dir=workdir) as tmp:
        spec = ModelSpec(kernel="rq", lengthscales=[0.25] * d, alpha=0.25, std_sim=1.0, std_err=0.5,
                         noise_sim=0.01, noise_real=0.05)
        study = Study.create(Path(tmp) / "speed.db", {f"x{j}": (0.0, 1.0) for j in range(d)},
                             {"sim": 1.0, "real": 3.0}, method=method, model=spec, seed=seed,
                             options=options or {})
        rng = np.random.default_rng([seed, d, n])
        X = rng.random((n, d))
        for i in range(n):
            src = "real" if i % 2 else "sim"
            study.add_trial({f"x{j}": float(X[i, j]) for j in range(d)}, src,
                            float(smooth_function(X[i], src)[0]))
        total, prop, rec = [], [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            trial = study.ask(new=True)
            total.append(time.perf_counter() - t0)
            prop.append(trial.info.get("seconds_propose"))
            rec.append(trial.info.get("seconds_recommend"))
        study.close()
    return {
        "d": d, "n": n, "method": method, "repeats": repeats,
        "median_ask_seconds": float(np.median(total)),
        "ask_seconds": total,
        "median_propose_seconds": float(np.median([p for p in prop if p is not None])) if any(prop) else None,
        "median_recommend_seconds": float(np.median([r for r in rec if r is not None])) if any(rec) else None,
    }


def run_speed(dims: Sequence[int] = (2, 4), ns: Sequence[int] = (50, 150, 300, 600), method: str = "mfes",
              repeats: int = 3, options: dict | None = None, progress: TextIO | None = sys.stderr) -> dict:
    rows = []
    for d in dims:
        for n in ns:
            row = time_ask(d, n, method, repeats, options)
            rows.append(row)
            if progress is not None:
                print(f"  speed {method} d={d} n={n}: {row['median_ask_seconds']:.3f} s per ask", file=progress,
                      flush=True)
    return {"method": method, "options": options or {}, "repeats": repeats, "results": rows}


def format_speed(result: dict) -> str:
    lines = ["  d     n   median ask [s]   propose [s]   recommend [s]",
             "  -   ---   --------------   -----------   -------------"]
    for r in result["results"]:
        if "error" in r:
            lines.append(f"  {r['d']}  {r['n']:4d}   {r['error']}")
            continue
        p = r.get("median_propose_seconds")
        q = r.get("median_recommend_seconds")
        lines.append(f"  {r['d']}  {r['n']:4d}   {r['median_ask_seconds']:14.3f}   "
                     f"{'-' if p is None else f'{p:11.3f}'}   {'-' if q is None else f'{q:13.3f}'}")
    return "\n".join(lines)
