"""Is the safety acceptance's obstacle criterion reachable on the proxy? A grid of FootAngleY gains, each evaluated as
``mfgait evaluate`` does (same setup, seeds and cost), but without the long trials: the flat-ground cost of
``--trials`` standard trials (with the penalty; with a config's disturbance, e.g. the pushed variant, under
it) and the falls in them, and the falls in ``--obstacle`` obstacle trials (the 5 mm strip). The table lists,
per gain set, "better than default" in the standard trials and both fall counts; the last lines give the
best improvement among the gain sets that fall no more often than the default gains in either test.

    python benchmarks/robustness/obstacle_frontier.py [--config examples/foot2d.toml] [--grid 9] [--trials 15]
        [--p-range 0 2] [--d-range 0 2] [--json OUT.json]
    python benchmarks/robustness/obstacle_frontier.py --matrix OUT.json     # the table of docs/RESULTS.md (I)
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from mfgait.commands.evaluate import build_setup, register
from mfgait.report.eval_run import Job, run_jobs


def _setup(config: str, p: float, d: float, trials: int, obstacle: int, world: str = "proxy"):
    import argparse as ap

    parser = ap.ArgumentParser()
    register(parser.add_subparsers(dest="cmd"))
    args = parser.parse_args(["evaluate", "--config", config, "--params", f"FootAngleY.P={p}", f"FootAngleY.D={d}",
                              "--trials", str(trials), "--obstacle-trials", str(obstacle), "--world", world])
    return build_setup(args)


def evaluate(config: str, p: float, d: float, trials: int, obstacle: int, group: str = "optimized",
             workers: int = 2, world: str = "proxy") -> tuple[float, int, int]:
    """(mean standard cost with penalty, standard falls, obstacle falls) of one gain set, on evaluate's seeds."""
    s = _setup(config, p, d, trials, obstacle, world)
    jobs = [Job(group, "standard", i, s.seed + i) for i in range(trials)]
    jobs += [Job(group, "obstacle", i, s.seed + 20_000 + i) for i in range(obstacle)]
    tr = run_jobs(s, jobs, workers=workers)
    std = [t for t in tr if t.test == "standard"]
    return (float(np.mean([t.cost for t in std])), int(sum(bool(t.fell) for t in std)),
            int(sum(bool(t.fell) for t in tr if t.test == "obstacle")))


def matrix(path: str) -> str:
    """A markdown matrix (rows P, columns D) of "better% standard falls / obstacle falls" from a ``--json`` file."""
    with open(path) as fh:
        data = json.load(fh)
    rows = data["rows"]
    ps, ds = sorted({r["P"] for r in rows}), sorted({r["D"] for r in rows})
    cell = {(r["P"], r["D"]): r for r in rows}
    out = ["| P \\ D | " + " | ".join(f"{d:.3g}" for d in ds) + " |", "|---" * (len(ds) + 1) + "|"]
    for p in ps:
        cells = []
        for d in ds:
            r = cell.get((p, d))
            falls = f"{r.get('standard_falls', '-')}/{r['obstacle_falls']}" if r else ""
            cells.append("" if r is None else f"{r['better']:.0f}% {falls}")
        out.append(f"| {p:.3g} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="examples/foot2d.toml")
    ap.add_argument("--grid", type=int, default=9, help="points per axis (default 9)")
    ap.add_argument("--p-range", type=float, nargs=2, default=[0.0, 2.0], metavar=("LO", "HI"),
                    help="FootAngleY.P range of the grid (default the box, 0 2)")
    ap.add_argument("--d-range", type=float, nargs=2, default=[0.0, 2.0], metavar=("LO", "HI"),
                    help="FootAngleY.D range of the grid (default the box, 0 2)")
    ap.add_argument("--trials", type=int, default=15)
    ap.add_argument("--obstacle", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--world", choices=("proxy", "sim"), default="proxy", help="where the trials run (default proxy)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--matrix", default=None, metavar="JSON", help="print the matrix of a --json file and exit")
    args = ap.parse_args(argv)
    if args.matrix:
        print(matrix(args.matrix))
        return 0
    base, base_std_falls, base_falls = evaluate(args.config, 0.5, 1.0, args.trials, args.obstacle, group="default",
                                                workers=args.workers, world=args.world)
    print(f"default (0.5, 1.0): cost {base:.4f}, standard falls {base_std_falls}/{args.trials}, obstacle falls "
          f"{base_falls}/{args.obstacle}", flush=True)
    print("| FootAngleY (P, D) | standard cost | better than default | standard falls | obstacle falls |")
    print("|---|---|---|---|---|")
    rows = []
    for p in np.linspace(*args.p_range, args.grid):
        for d in np.linspace(*args.d_range, args.grid):
            c, sf, f = evaluate(args.config, float(p), float(d), args.trials, args.obstacle, workers=args.workers,
                                world=args.world)
            better = 100.0 * (1.0 - c / base)
            rows.append({"P": float(p), "D": float(d), "cost": c, "better": better, "standard_falls": sf,
                         "obstacle_falls": f})
            print(f"| ({p:.3f}, {d:.3f}) | {c:.4f} | {better:.1f}% | {sf}/{args.trials} | {f}/{args.obstacle} |",
                  flush=True)
    ok = [r for r in rows if r["obstacle_falls"] <= base_falls and r["standard_falls"] <= base_std_falls]
    best = max(ok, key=lambda r: r["better"]) if ok else None
    print(f"gain sets with standard and obstacle falls <= the default's ({base_std_falls}, {base_falls}): "
          f"{len(ok)} of {len(rows)}")
    if best:
        print(f"best of them on flat ground: ({best['P']:.3f}, {best['D']:.3f}) {best['better']:.1f}% better")
    print(f"best overall: {max(r['better'] for r in rows):.1f}% better")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"default_cost": base, "default_obstacle_falls": base_falls, "rows": rows,
                       "argv": sys.argv[1:]}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
