"""Brute-force scan of the proxy under a config's trial protocol: the best gain set a learner could find.

Each grid point of the two learned gains gets exactly `mfgait evaluate`'s standard trials (``--trials``, seeds
1000.., every trial drawing its ``[protocol]`` disturbance from its seed, the same draws for every point and
for the default gains) in the proxy world; its cost is their mean with the penalty (a fallen trial's integral
is up to the fall, as in `mfgait evaluate`), reported with its falls. The best point without a fall and its
improvement over the default gains are the target "90% of the best improvement" is measured against.

    nice -n 10 python benchmarks/robustness/protocol_scan.py examples/foot2d_robust.toml --grid 5 \
        --json runs/robustness/protocol_scan.json
    nice -n 10 python benchmarks/robustness/protocol_scan.py examples/foot2d_robust.toml --grid 4 \
        --range FootAngleY.P=0.3:0.75 FootAngleY.D=0.6:1.2 --json runs/robustness/protocol_scan_fine.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

from mfgait.experiment.config import load_config
from mfgait.report.eval_report import config_facts, penalty_setup
from mfgait.report.eval_run import EvalSetup, Job, run_jobs
from mfgait.report.evaluation import group_stats, improvement


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("config", type=Path)
    ap.add_argument("--grid", type=int, default=5, help="points per gain (default 5)")
    ap.add_argument("--range", nargs="+", default=[], metavar="NAME=LO:HI",
                    help="scan NAME over [LO, HI] instead of its config bounds")
    ap.add_argument("--trials", type=int, default=15, help="standard trials per point (default 15)")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--world", default="proxy", choices=("proxy", "sim"))
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    cfg = load_config(a.config)
    d = cfg.to_dict()
    facts = config_facts(d, a.world)
    names = cfg.names
    if len(names) != 2:
        raise SystemExit(f"{a.config}: the scan is for two learned gains, the config learns {names}")
    penalty, _ = penalty_setup(facts["penalty"], names)
    default = {p.name: float(p.default) for p in cfg.parameters}
    ranges = {}
    for item in a.range:
        name, _, span = item.partition("=")
        lo, _, hi = span.partition(":")
        ranges[name] = (float(lo), float(hi))
    axes = [np.linspace(*ranges.get(p.name, (p.low, p.high)), a.grid) for p in cfg.parameters]

    def setup(point: dict[str, float]) -> EvalSetup:
        return EvalSetup(names, point, default, facts["fixed_gains"], plane=cfg.plane, world=a.world,
                         overrides=facts["overrides"], penalty=penalty, walk_in_place=facts["walk_in_place"],
                         walk_forward=facts["walk_forward"], trials=a.trials, traces=0, obstacle_trials=0,
                         seed=a.seed, trial_protocol=facts["trial_protocol"])

    quiet = lambda msg: None  # noqa: E731
    t0 = time.time()
    base = setup(default)
    default_traces = run_jobs(base, [Job("default", "standard", i, a.seed + i) for i in range(a.trials)],
                              progress=quiet)
    ds = group_stats(default_traces)
    rows = []
    for x, y in itertools.product(*axes):
        point = {names[0]: float(x), names[1]: float(y)}
        s = setup(point)
        tr = run_jobs(s, [Job("optimized", "standard", i, a.seed + i) for i in range(a.trials)], progress=quiet)
        st = group_stats(tr)
        rows.append({"point": point, "falls": st.falls, "mean_cost": st.mean_cost,
                     "better_percent": improvement(ds.mean_cost, st.mean_cost)})
        print(f"{names[0]}={x:.3g} {names[1]}={y:.3g}: cost {st.mean_cost:.4f}, falls {st.falls}/{a.trials}, "
              f"better {rows[-1]['better_percent']:.1f}%", file=sys.stderr, flush=True)
    standing = [r for r in rows if r["falls"] == 0]
    best = min(standing, key=lambda r: r["mean_cost"]) if standing else None
    res = {"config": str(a.config), "protocol": facts["trial_protocol"], "grid": a.grid, "trials": a.trials,
           "seed": a.seed, "world": a.world,
           "default": {"point": default, "falls": ds.falls, "mean_cost": ds.mean_cost},
           "rows": rows, "best_without_falls": best, "seconds": time.time() - t0}
    print(f"default: cost {ds.mean_cost:.4f}, falls {ds.falls}/{a.trials}")
    xs, ys = axes
    print(f"| {names[0]} \\ {names[1]} | " + " | ".join(f"{y:.3g}" for y in ys) + " |")
    print("|---|" + "---|" * len(ys))
    for x in xs:
        cells = [r for r in rows if r["point"][names[0]] == float(x)]
        print(f"| {x:.3g} | " + " | ".join(f"{r['better_percent']:.0f}% {r['falls']}F" for r in cells) + " |")
    if best:
        print(f"best without a fall: {best['point']} cost {best['mean_cost']:.4f}, "
              f"{best['better_percent']:.1f}% better")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
