"""``python -m benchmarks.peers.prior_variants``: variants of the default model's data prior on the 2-source problems.

Runs mfgait's ``mfes`` with ``ModelSpec(kernel=K)`` (the library default, a MAP fit around the data-scaled prior
of :mod:`mfgait.bo.hyperfit`) on the problems and seeds of ``benchmarks.peers.compare`` (same initial design:
2 real + 2 sim points, budget 20, ``bench.runner.run_one``), with some of the prior's constants changed, and
prints the median regret of the recommendation at the full budget per problem (and the mean log10 regret).

A variant is ``+``-joined ``key=value`` items: ``kernel=se|rq|matern52``, ``err=F`` (``STD_ERR_FRAC``: the
error std's prior centre as a fraction of ``std_sim`` before 3 real points), ``ls=F`` (``LS_FRAC``: the
lengthscale centre as a fraction of the box), ``noise=F`` (``NOISE_FRAC``); ``base`` is the default.

    python -m benchmarks.peers.prior_variants --variants base kernel=se+err=1 --seeds 10 --out runs/prior.json
    python -m benchmarks.peers.prior_variants --problems gp-prior-1d@1,gp-prior-2d@1 --seeds 5 ...  # held out
    python -m benchmarks.peers.prior_variants --table runs/prior.json                                 # the table
"""

from __future__ import annotations

import argparse
import json
import os
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from mfgait.bo import hyperfit

PROBLEMS = ("forrester", "currin", "gp-prior-1d", "branin", "gp-prior-2d", "park", "hartmann3")
_CONSTANTS = {"err": "STD_ERR_FRAC", "ls": "LS_FRAC", "noise": "NOISE_FRAC"}
_DEFAULTS = {name: float(getattr(hyperfit, name)) for name in _CONSTANTS.values()}  # read before any change


def parse_variant(text: str) -> dict[str, str]:
    """``"kernel=se+err=1"`` -> ``{"kernel": "se", "err": "1"}``; ``"base"`` -> ``{}``."""
    out: dict[str, str] = {}
    for part in text.split("+"):
        if part == "base":
            continue
        key, sep, value = part.partition("=")
        if not sep or key not in ("kernel", *_CONSTANTS):
            raise SystemExit(f"prior_variants: bad variant item {part!r} (kernel=..., err=, ls=, noise=)")
        out[key] = value
    return out


def _task(args: tuple[str, str, int, str]) -> dict:
    variant, problem_name, seed, workdir = args
    from benchmarks.peers.compare import _WithModel

    from mfgait.bench.problems import load_problem
    from mfgait.bench.runner import run_one, value_at_budget
    from mfgait.bo import ModelSpec

    items = parse_variant(variant)
    for key, name in _CONSTANTS.items():  # a pool worker runs tasks of several variants: reset every constant
        setattr(hyperfit, name, float(items[key]) if key in items else _DEFAULTS[name])
    problem = load_problem(problem_name)
    spec = ModelSpec(kernel=items.get("kernel", "rq"))
    path = Path(workdir) / f"{variant}-{problem_name}-{seed}.db".replace("=", "_").replace("@", "_")
    run = run_one(_WithModel(problem, spec), "mfes", seed, 20.0, path, 2, 2)
    for suffix in ("", "-wal", "-shm"):
        Path(str(path) + suffix).unlink(missing_ok=True)
    return {"variant": variant, "problem": problem_name, "seed": seed, "error": run["error"],
            "regret": value_at_budget(run["trace"], 20.0),
            "best_observed_regret": value_at_budget(run["trace"], 20.0, key="best_observed_regret")}


def table(rows: list[dict]) -> str:
    variants = list(dict.fromkeys(r["variant"] for r in rows))
    problems = list(dict.fromkeys(r["problem"] for r in rows))
    out = ["| variant | seeds | " + " | ".join(problems) + " | mean log10 regret |",
           "|---" * (len(problems) + 3) + "|"]
    for v in variants:
        cells, logs, seeds = [], [], set()
        for p in problems:
            reg = [r["regret"] for r in rows if r["variant"] == v and r["problem"] == p and r["regret"] is not None]
            seeds |= {r["seed"] for r in rows if r["variant"] == v and r["problem"] == p}
            cells.append(f"{np.median(reg):.3g}" if reg else "n/a")
            if reg:
                logs.append(float(np.mean(np.log10(np.maximum(reg, 1e-12)))))
        out.append(f"| `{v}` | {len(seeds)} | " + " | ".join(cells) + f" | {np.mean(logs):.2f} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.peers.prior_variants", description=__doc__.splitlines()[0])
    ap.add_argument("--variants", nargs="+", default=["base"])
    ap.add_argument("--problems", default=",".join(PROBLEMS))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="JSON of all runs (appended to if it exists)")
    ap.add_argument("--table", type=Path, default=None, metavar="JSON", help="print the table of a --out file")
    args = ap.parse_args(argv)
    if args.table:
        print(table(json.loads(args.table.read_text())["runs"]))
        return 0
    for v in args.variants:
        parse_variant(v)
    workdir = Path(os.environ.get("TMPDIR", "/tmp")) / f"prior_variants_{os.getpid()}"
    workdir.mkdir(parents=True, exist_ok=True)
    tasks = [(v, p, s, str(workdir)) for v in args.variants for p in args.problems.split(",")
             for s in range(args.first_seed, args.first_seed + args.seeds)]
    with Pool(args.jobs) as pool:
        rows = pool.map(_task, tasks, chunksize=1)
    old = json.loads(args.out.read_text())["runs"] if args.out and args.out.exists() else []
    if args.out:
        args.out.write_text(json.dumps({"runs": old + rows}, indent=1))
    for r in rows:
        if r["error"]:
            print(f"FAILED {r['variant']} {r['problem']} seed {r['seed']}: {r['error']}")
    print(table(old + rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
