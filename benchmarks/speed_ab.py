"""``ask()`` speed of two source trees side by side: the rows of ``mfgait bench --speed``,
alternating between the trees in one session, so both see the same machine load.

    git -C /work/main worktree add /tmp/speed-old d2857ac
    python benchmarks/speed_ab.py --tree old=/tmp/speed-old --tree new=. --rounds 3 --repeats 5 \\
        --json benchmarks/out/speed_ab.json

Each round runs, for each tree in turn (in its own ``nice -n 10`` Python process with that tree's ``src`` on
the path), the rows of its ``mfgait.bench.speed`` at 4-D, n = 150 and 1000: ``time_ask`` (fixed model,
``fit=False``), ``time_ask_fit`` (the default fitted model, no fall data), ``time_ask_fit(falls=True)``
(fitted, ``falls = "constraint"``, log-cost GP, ``bo``'s fall defaults) and ``learn`` (that, plus ``mfgait
learn``'s default safety options, :data:`mfgait.bench.speed.LEARN_OPTIONS` of the tree this script runs from:
the fall budget, its teaching rule and the fitted fall error latent; passed as options, so a tree whose speed
module predates the setup times the same study, if its ``bo`` knows the options), with the options of ``mfgait
bench --speed`` (``n_representers`` 50). The functions are the same in both trees, so the rows time the same
studies. The table gives per tree and row the median of all timed asks over the rounds, the median of the
proposal part (``info["seconds_propose"]``), and the ratio of the medians (first tree / second); the load
average is read before and after each round. Timings, not numbers of the optimizer: the proposals themselves
are compared by ``tests/test_ask_reuses_models.py``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROWS = [("fixed", 150), ("fixed", 1000), ("fitted", 150), ("fitted", 1000), ("falls", 150), ("falls", 1000),
        ("learn", 150), ("learn", 1000)]
KINDS = ("fixed", "fitted", "falls", "learn")

_CHILD = r"""
import json, sys
from mfgait.bench.speed import time_ask, time_ask_fit
kind, n, repeats = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
opts = {"n_representers": 50}
if kind == "learn":
    opts.update(json.loads(sys.argv[4]))
if kind == "fixed":
    r = time_ask(4, n, "mfes", repeats, opts)
else:
    r = time_ask_fit(4, n, "mfes", repeats, opts, falls=(kind in ("falls", "learn")))
print(json.dumps({"ask": r["ask_seconds"], "propose": r.get("median_propose_seconds")}))
"""


def _commit(tree: Path) -> str:
    out = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or "?"


def _learn_options() -> dict:
    """``mfgait learn``'s safety options from this script's own tree (the same for both trees)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
    from mfgait.bench.speed import LEARN_OPTIONS

    return dict(LEARN_OPTIONS)


def _run(tree: Path, kind: str, n: int, repeats: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    cmd = ["nice", "-n", "10", sys.executable, "-c", _CHILD, kind, str(n), str(repeats), json.dumps(_learn_options())]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tree, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{tree}: {kind} n={n} failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tree", action="append", required=True, metavar="NAME=PATH",
                    help="a source tree to time (give two: the ratio is first / second)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=5, help="asks timed per row and run (default 5)")
    ap.add_argument("--rows", default=",".join(f"{k}:{n}" for k, n in ROWS),
                    help="kind:n pairs, kind in fixed, fitted, falls, learn (default: all eight)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    trees = []
    for t in args.tree:
        name, _, path = t.partition("=")
        trees.append((name, Path(path).resolve()))
    rows = [(k, int(n)) for k, n in (r.split(":") for r in args.rows.split(","))]
    bad = [k for k, _ in rows if k not in KINDS]
    if bad:
        ap.error(f"--rows: unknown kind {bad[0]!r}; choose from {', '.join(KINDS)}")
    data: dict = {name: {f"{k}:{n}": {"ask": [], "propose": []} for k, n in rows} for name, _ in trees}
    loads = []
    for rnd in range(args.rounds):
        before = os.getloadavg()
        for kind, n in rows:
            for name, tree in trees:  # alternate the trees row by row
                r = _run(tree, kind, n, args.repeats)
                cell = data[name][f"{kind}:{n}"]
                cell["ask"] += r["ask"]
                if r["propose"] is not None:
                    cell["propose"].append(r["propose"])
                print(f"round {rnd} {name:>5} {kind:>6} n={n:4d}: median ask {np.median(r['ask']):.3f} s",
                      file=sys.stderr, flush=True)
        loads.append({"round": rnd, "before": before, "after": os.getloadavg()})
    result = {"trees": {name: {"path": str(tree), "commit": _commit(tree)} for name, tree in trees},
              "rounds": args.rounds, "repeats": args.repeats, "load_average": loads, "cells": data}
    names = [name for name, _ in trees]
    print(f"median ask() [s] over {args.rounds} rounds x {args.repeats} asks (4-D; propose part in brackets)")
    print(f"{'row':>12} " + " ".join(f"{n + ' (' + result['trees'][n]['commit'] + ')':>22}" for n in names)
          + ("   ratio" if len(names) == 2 else ""))
    summary = {}
    for kind, n in rows:
        key = f"{kind}:{n}"
        med = {nm: float(np.median(data[nm][key]["ask"])) for nm in names}
        prop = {nm: (float(np.median(data[nm][key]["propose"])) if data[nm][key]["propose"] else None)
                for nm in names}
        summary[key] = {"median_ask": med, "median_propose": prop}
        cells = " ".join(f"{med[nm]:>10.3f} [{'-' if prop[nm] is None else f'{prop[nm]:.3f}'}]".rjust(22)
                         for nm in names)
        ratio = f"   {med[names[0]] / med[names[1]]:.2f}" if len(names) == 2 else ""
        if len(names) == 2:
            summary[key]["ratio"] = med[names[0]] / med[names[1]]
        print(f"{key:>12} {cells}{ratio}")
    la = [x for ld in loads for x in (ld["before"][0], ld["after"][0])]
    print(f"load average (1 min) at the round boundaries: {min(la):.1f} to {max(la):.1f}")
    result["summary"] = summary
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
