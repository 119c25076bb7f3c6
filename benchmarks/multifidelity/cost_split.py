"""Where MF-ES's cost goes on the built-in two-source problems, step by step (the default model).

``python benchmarks/multifidelity/cost_split.py --problems currin,branin --seeds 5 --budget 30
--init-real 2 --init-sim 4 [--json OUT]``

Each (problem, seed) runs ``mfgait.bench.runner.run_one`` with MF-ES and the library default ``ModelSpec()``
(what ``python -m benchmarks.peers.compare --methods mfes-fit`` runs). Then every proposal is replayed from
its stored history and fitted hyperparameters (no refit) to read what the model believed there (the method
options object of ``mfgait.bo.options``; trees before it need the options in ``Problem`` instead):

- the budget split: cumulative cost on each source;
- the discrepancy latent: the fitted kernel, ``std_err / std_sim`` and the lengthscales / box width;
- the representer points and p_min (the proposal's own entropy search, the same rng key): their p_min-weighted
  distance (box-scaled) from the real minimizer and from the simulation's minimizer;
- the source rule's decision (``info["source_rule"]["why"]``);
- the recommendation's real regret against the best real point's.

The summary prints, per problem, the median over seeds at four budget fractions, and the count of the
source rule's reasons.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np

from mfgait.bench.problems import BUILTIN, dense_minimum
from mfgait.bench.runner import run_one
from mfgait.bo import ModelSpec
from mfgait.bo.methods import MultiFidelityES, Problem
from mfgait.study import Study


def _pmin_distance(zb: np.ndarray, pmin: np.ndarray, x: np.ndarray, width: np.ndarray) -> float:
    """E_pmin |z - x|, the distance in box-scaled units (each coordinate / its width) of the representer
    points from ``x``, weighted by p_min."""
    return float(np.sum(pmin * np.linalg.norm((zb - x) / width, axis=1)) / max(float(np.sum(pmin)), 1e-300))


def diagnose_run(name: str, seed: int, budget: float, init_real: int, init_sim: int, workdir: Path) -> list[dict]:
    """One MF-ES run with the default model; one row per proposal."""
    problem = BUILTIN[name]()
    problem.model = ModelSpec()
    b = np.asarray(problem.bounds, dtype=float)
    width = b[:, 1] - b[:, 0]
    x_real = np.asarray(problem.argmin, dtype=float)
    _, x_sim = dense_minimum(problem.f_sim, problem.bounds)
    path = workdir / f"{name}-{seed}.db"
    run = run_one(problem, "mfes", seed, budget, path, init_real, init_sim)
    study = Study.load(path)
    try:
        trials = [t for t in study.trials if t.value is not None]
        options = dict(study.options)
    finally:
        study.close()
    by_iter = {t["iter"]: t for t in run["trace"]}
    rows, cost = [], {"sim": 0.0, "real": 0.0}
    best_real = None
    for i, t in enumerate(trials):
        if t.info.get("origin") == "proposed" and isinstance(t.info.get("fitted_spec"), dict):
            hist = trials[:i]
            X = np.array([[float(h.params[f"x{j}"]) for j in range(len(b))] for h in hist])
            d = np.array([1 if h.source == "real" else 0 for h in hist])
            y = np.array([float(h.value) for h in hist])
            spec = ModelSpec.from_dict(dict(t.info["fitted_spec"]))
            opts = {k: v for k, v in options.items() if k in ("transform", "n_representers", "measure")}
            opts["transform"] = t.info.get("transform", opts.get("transform", "identity"))
            pb = Problem(b, dict(problem.costs), replace(ModelSpec(), fit=False), X, d, y,
                         np.random.default_rng(list(t.info.get("rng_key", [seed, i]))), gp_spec=spec)
            m = MultiFidelityES(opts)
            models, info = m._start(pb)
            es, _ = m._entropy_search(pb, models, info)
            pmin = np.exp(es.ep.logP)
            entry = by_iter.get(i + 1, {})
            rows.append({
                "iter": i + 1, "source": t.source, "cost_sim": cost["sim"], "cost_real": cost["real"],
                "kernel": spec.kernel, "err_ratio": spec.std_err / spec.std_sim,
                "ls_frac": [float(v) for v in np.asarray(spec.lengthscales) / width],
                "pmin_real": _pmin_distance(es.zb, pmin, x_real, width),
                "pmin_sim": _pmin_distance(es.zb, pmin, x_sim, width),
                "rule": (t.info.get("source_rule") or {}).get("why", ""),
                "rec_regret": entry.get("regret"), "best_real_regret": best_real,
            })
        cost[t.source] += float(problem.costs[t.source])
        if t.source == "real":
            r = float(t.value) - float(problem.optimum)
            best_real = r if best_real is None else min(best_real, r)
    return rows


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def _median(v: list) -> float | None:
    v = [x for x in v if x is not None]
    return statistics.median(v) if v else None


def summary(name: str, runs: list[list[dict]], budget: float) -> str:
    lines = [f"## {name}", "",
             "| cost | sim share | real cost | kernel (most) | s_eps/s_sim | ls/width | p_min dist. real opt | "
             "p_min dist. sim opt | rec regret | best real regret |", "|" + "---|" * 10]
    for frac in (0.25, 0.5, 0.75, 1.0):
        at = [[r for r in rows if r["cost_sim"] + r["cost_real"] <= frac * budget][-1:] for rows in runs]
        at = [a[0] for a in at if a]
        if not at:
            continue
        tot = [r["cost_sim"] + r["cost_real"] for r in at]
        share = _median([r["cost_sim"] / max(c, 1e-12) for r, c in zip(at, tot, strict=True)])
        nreal = _median([r["cost_real"] for r in at])
        kern = Counter(r["kernel"] for r in at).most_common(1)[0][0]
        ls = np.median(np.array([r["ls_frac"] for r in at]), axis=0)
        lines.append(f"| {frac:g} x {budget:g} | {share:.2f} | {nreal:g} | {kern} | "
                     f"{_fmt(_median([r['err_ratio'] for r in at]))} | {', '.join(f'{v:.2f}' for v in ls)} | "
                     f"{_fmt(_median([r['pmin_real'] for r in at]))} | {_fmt(_median([r['pmin_sim'] for r in at]))} | "
                     f"{_fmt(_median([r['rec_regret'] for r in at]))} | "
                     f"{_fmt(_median([r['best_real_regret'] for r in at]))} |")
    why = Counter(r["rule"] for rows in runs for r in rows)
    lines += ["", "source rule: " + "; ".join(f"{k or '(none)'}: {v}" for k, v in why.most_common()), ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--problems", default="currin")
    p.add_argument("--seeds", type=int, default=5)
    p.add_argument("--budget", type=float, default=30.0)
    p.add_argument("--init-real", type=int, default=2)
    p.add_argument("--init-sim", type=int, default=4)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args(argv)
    names = [n.strip() for n in a.problems.split(",") if n.strip()]
    unknown = [n for n in names if n not in BUILTIN]
    if unknown:
        print(f"cost_split: unknown problem(s) {unknown}; built-in: {sorted(BUILTIN)}", file=sys.stderr)
        return 2
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            out[name] = [diagnose_run(name, s, a.budget, a.init_real, a.init_sim, Path(tmp)) for s in range(a.seeds)]
            print(summary(name, out[name], a.budget), flush=True)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
