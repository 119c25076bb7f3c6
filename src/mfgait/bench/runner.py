"""The benchmark runner: every (method, seed) runs a real :class:`~mfgait.study.Study` on a problem.

Protocol (the same for every method):

- initial design, drawn from ``default_rng([seed, 7919])``: ``init_real`` uniform points on the real
  source, identical for all methods of a seed; methods that use the sim source (``mfes``) also get
  ``init_sim`` uniform sim points. The initial design's cost counts towards the budget.
- then ``ask``/``tell`` until the study's stop rule ``max_cost = budget`` fires (the last trial may
  overshoot the budget by less than one real cost; traces record the actual cumulative cost).
- a run in which the method raises (a numerical failure) is kept with its partial trace and its
  ``error``; the summary leaves it out and reports the number of failed runs.
- after every tell the trace records cumulative cost, numbers of real and sim evaluations, the
  recommendation from the data so far and its inference regret ``f_real(x_rec) - optimum``. The
  recommendation is the study's: :func:`mfgait.bo.recommend` (minimizer of the real posterior mean)
  for the GP methods, the best observed real point for random search. It is taken from the
  ``recommendation`` that the next ``ask`` stores (computed from exactly that history), so it is not
  computed twice; after the last tell it comes from ``study.recommend()``.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from mfgait.bo import METHODS, ModelSpec, StopRule
from mfgait.errors import ConfigError, MfgaitError, ProposalRefused
from mfgait.study import Study, info_keys

SIM_METHODS = ("mfes",)


def _model_of(problem: Any) -> ModelSpec:
    model = getattr(problem, "model", None)
    if model is None:
        return ModelSpec()
    return model if isinstance(model, ModelSpec) else ModelSpec.from_dict(dict(model))


def _problem_value(problem: Any, x: Sequence[float], source: str) -> float:
    value = float(problem(np.asarray(x, dtype=float), source))
    if not math.isfinite(value):
        raise ConfigError(f"problem returned a non-finite value {value!r} at x={list(x)} on {source!r}")
    return value


def initial_design(problem: Any, seed: int, init_real: int, init_sim: int) -> list[tuple[np.ndarray, str]]:
    """The seeded initial design: real points first (shared by all methods), then sim points."""
    b = np.asarray(problem.bounds, dtype=float)
    rng = np.random.default_rng([seed, 7919])
    real = b[:, 0] + rng.random((init_real, b.shape[0])) * (b[:, 1] - b[:, 0])
    sim = b[:, 0] + rng.random((init_sim, b.shape[0])) * (b[:, 1] - b[:, 0])
    return [(x, "real") for x in real] + [(x, "sim") for x in sim]


def run_one(
    problem: Any,
    method: str,
    seed: int,
    budget: float,
    path: Path,
    init_real: int = 2,
    init_sim: int = 2,
    options: dict | None = None,
    progress: TextIO | None = None,
    label: str = "",
) -> dict:
    """One run: a study at ``path`` (replaced if it exists) until the cost budget is spent; returns its trace."""
    for suffix in ("", "-wal", "-shm"):
        Path(str(path) + suffix).unlink(missing_ok=True)
    costs = {k: float(v) for k, v in problem.costs.items()}
    optimum = getattr(problem, "optimum", None)
    d = len(problem.bounds)
    names = [f"x{j}" for j in range(d)]
    params = {n: (float(lo), float(hi)) for n, (lo, hi) in zip(names, problem.bounds, strict=True)}
    study = Study.create(path, params, costs, method=method, model=_model_of(problem),
                         stop=StopRule(max_cost=float(budget)), seed=seed, options=options or {})
    uses_sim = method in SIM_METHODS and "sim" in costs
    for x, source in initial_design(problem, seed, init_real, init_sim if uses_sim else 0):
        study.enqueue(dict(zip(names, (float(v) for v in x), strict=True)), source)

    trace: list[dict] = []

    def set_recommendation(entry: dict, rec: dict | None) -> None:
        entry["rec_x"] = None if rec is None else rec.get("x")
        entry["rec_mean"] = None if rec is None else rec.get("mean")
        if rec is None or rec.get("x") is None:
            entry["rec_value"] = entry["regret"] = None
            return
        v = _problem_value(problem, rec["x"], "real")
        entry["rec_value"] = v
        entry["regret"] = None if optimum is None else v - float(optimum)

    t_start = time.perf_counter()
    ask_seconds: list[float] = []
    error = None
    try:
        _loop(study, problem, trace, ask_seconds, set_recommendation, costs, optimum, budget, progress, label,
              method, seed, t_start)
    except MfgaitError:  # the user's problem is at fault
        study.close()
        raise
    except Exception as exc:  # a numerical failure of a method: recorded with the run, reported in the table
        error = f"{type(exc).__name__}: {exc}"
        if progress is not None:
            print(f"  {label}{method} seed {seed}: FAILED after {len(trace)} evaluations: {error}", file=progress,
                  flush=True)
    if trace and error is None:
        set_recommendation(trace[-1], study.recommend())
    stop_reason = study.stop_reason
    study.close()
    seconds = time.perf_counter() - t_start
    if progress is not None and error is None:
        last = trace[-1] if trace else {}
        reg = last.get("regret")
        print(f"  {label}{method} seed {seed}: done, cost {last.get('cost', 0):g}, {last.get('n_real', 0)} real, "
              f"regret {'n/a' if reg is None else f'{reg:.4g}'}, {seconds:.1f} s", file=progress, flush=True)
    return {
        "method": method, "seed": seed, "db": str(path), "seconds": seconds,
        "median_ask_seconds": float(np.median(ask_seconds)) if ask_seconds else None,
        "stop_reason": stop_reason, "error": error, "trace": trace,
    }


def _loop(study: Study, problem: Any, trace: list[dict], ask_seconds: list[float], set_recommendation: Any,
          costs: dict[str, float], optimum: float | None, budget: float, progress: TextIO | None, label: str,
          method: str, seed: int, t_start: float) -> None:
    cum_cost, n_real, n_sim, best_real = 0.0, 0, 0, math.inf
    while study.should_stop() is None:
        t0 = time.perf_counter()
        try:
            trial = study.ask()
        except ProposalRefused:  # no real trial the fall budget covers: the stop (study.stop_reason)
            break
        if trial.origin == "proposed":
            ask_seconds.append(time.perf_counter() - t0)
            if trace:
                set_recommendation(trace[-1], trial.info.get(info_keys.RECOMMENDATION))
        elif trace:
            set_recommendation(trace[-1], study.recommend())
        y = _problem_value(problem, trial.x, trial.source)
        study.tell(trial, y)
        cum_cost += costs[trial.source]
        if trial.source == "real":
            n_real += 1
            best_real = min(best_real, y)
        else:
            n_sim += 1
        trace.append({
            "iter": len(trace) + 1, "cost": cum_cost, "n_real": n_real, "n_sim": n_sim,
            "source": trial.source, "origin": trial.origin, "x": trial.x.tolist(), "y": y,
            "kld_filtered": trial.info.get(info_keys.KLD_FILTERED),
            "best_observed_regret": (None if optimum is None or not math.isfinite(best_real)
                                     else best_real - float(optimum)),
        })
        if progress is not None and trial.origin == "proposed" and len(trace) % 10 == 0:
            print(f"  {label}{method} seed {seed}: cost {cum_cost:g}/{budget:g}, {n_real} real, "
                  f"{time.perf_counter() - t_start:.0f} s", file=progress, flush=True)


def value_at_budget(trace: list[dict], budget: float, key: str = "regret") -> float | None:
    """``key`` of the last trace entry whose cumulative cost is within ``budget`` (None if none)."""
    val = None
    for entry in trace:
        if entry["cost"] <= budget + 1e-9:
            val = entry.get(key)
        else:
            break
    return val


def summarize(runs: list[dict], methods: Sequence[str], budgets: Sequence[float]) -> dict:
    """Median and quartiles of inference regret (and median n_real) per method at each budget."""
    out: dict = {}
    for m in methods:
        failed = sum(1 for r in runs if r["method"] == m and r.get("error"))
        mruns = [r for r in runs if r["method"] == m and not r.get("error")]
        out[m] = {}
        for b in budgets:
            vals = [value_at_budget(r["trace"], b) for r in mruns]
            vals = [v for v in vals if v is not None]
            nreal = [value_at_budget(r["trace"], b, "n_real") for r in mruns]
            nreal = [v for v in nreal if v is not None]
            entry: dict[str, Any] = {"n": len(vals), "failed_runs": failed}
            if vals:
                q25, q50, q75 = np.percentile(vals, [25, 50, 75])
                entry.update(median=float(q50), q25=float(q25), q75=float(q75))
            entry["median_n_real"] = float(np.median(nreal)) if nreal else None
            out[m][f"{b:g}"] = entry
    return out


def format_table(summary: dict, budgets: Sequence[float], title: str = "") -> str:
    """A plain-text table: rows = methods, columns = budgets, cells = median [q25, q75] of inference regret."""
    head = ["method"] + [f"cost {b:g}" for b in budgets]
    rows = [head]
    for m, per in summary.items():
        failed = per[f"{budgets[0]:g}"].get("failed_runs", 0) if budgets else 0
        row = [m + (f" ({failed} runs failed)" if failed else "")]
        for b in budgets:
            e = per[f"{b:g}"]
            if "median" not in e:
                row.append("n/a")
            else:
                row.append(f"{e['median']:.3g} [{e['q25']:.3g}, {e['q75']:.3g}] ({e['median_n_real']:g} real)")
        rows.append(row)
    widths = [max(len(r[j]) for r in rows) for j in range(len(head))]
    lines = [title] if title else []
    for i, r in enumerate(rows):
        lines.append("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def run_benchmark(
    problem: Any,
    methods: Sequence[str],
    seeds: Sequence[int],
    budget: float,
    workdir: Path | None = None,
    init_real: int = 2,
    init_sim: int = 2,
    options: dict | None = None,
    fractions: Sequence[float] = (0.25, 0.5, 0.75, 1.0),
    progress: TextIO | None = sys.stderr,
    problem_name: str = "problem",
) -> dict:
    """Run every (method, seed); return the JSON-able result with traces and the summary."""
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ConfigError(f"unknown method {bad[0]!r}; choose from {', '.join(METHODS)}")
    if not (isinstance(budget, int | float) and math.isfinite(budget) and budget > 0):
        raise ConfigError(f"budget must be a finite number > 0, got {budget!r}")
    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory(prefix="mfgait-bench-")
        workdir = Path(tmp.name)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    slug = problem_name.replace(":", "_").replace("/", "_").replace("@", "_")
    runs = []
    try:
        for seed in seeds:
            for m in methods:
                runs.append(run_one(problem, m, int(seed), budget, workdir / f"{slug}-{m}-seed{seed}.db",
                                    init_real, init_sim, options, progress, label=f"{problem_name} "))
    finally:
        if tmp is not None:
            tmp.cleanup()
    budgets = [f * budget for f in fractions]
    return {
        "problem": problem_name,
        "bounds": [list(map(float, b)) for b in problem.bounds],
        "costs": dict(problem.costs),
        "optimum": getattr(problem, "optimum", None),
        "model": _model_of(problem).to_dict(),
        "budget": float(budget),
        "budgets": budgets,
        "methods": list(methods),
        "seeds": [int(s) for s in seeds],
        "init": {"real": init_real, "sim": init_sim, "sim_only_for": list(SIM_METHODS)},
        "options": options or {},
        "summary": summarize(runs, methods, budgets),
        "runs": runs,
    }
