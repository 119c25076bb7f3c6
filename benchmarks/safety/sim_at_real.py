"""Would the simulation have let a learner go where the real robot did well? The simulation's falls at the
gains of finished studies' real trials, by how much better than the default gains each real trial was.

    python benchmarks/safety/sim_at_real.py CONFIG.toml DEFAULT_COST STUDY.db [STUDY.db ...] [--sims 3] [--json OUT]

For each complete real trial of the studies (e.g. Random Search's, which go anywhere in the box), its real
(proxy) cost, whether it fell, and ``--sims`` simulated trials at the same gains in the config's simulation
(fixed seeds 900000..). Real trials that did not fall are grouped by their improvement over ``DEFAULT_COST``
(the default gains' mean real cost, e.g. from ``mfgait evaluate``'s 15 trials), and for each group the number
whose gains fall in at least one and in all of the simulated trials is printed. The studies are only read.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from mfgait.experiment.config import load_config
from mfgait.experiment.study_setup import make_sim_batch
from mfgait.study import Study

GROUPS = ((0.3, np.inf), (0.2, 0.3), (0.1, 0.2), (0.0, 0.1), (-np.inf, 0.0))
SEED0 = 900000


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("default_cost", type=float)
    ap.add_argument("studies", nargs="+")
    ap.add_argument("--sims", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    cfg = load_config(args.config, use_calibration=False)
    rows = []
    with make_sim_batch(cfg, 1) as sim:
        for path in args.studies:
            st = Study.load(path)
            for t in st.complete_trials():
                if t.source != "real":
                    continue
                outs = sim.run(dict(t.params), [SEED0 + i for i in range(args.sims)])
                rows.append({"study": path, "number": t.number, "params": dict(t.params), "real_cost": t.value,
                             "real_fell": bool(t.fell), "sim_falls": int(sum(o.fell for o in outs)),
                             "sim_cost": float(np.mean([o.cost for o in outs]))})
            st.close()
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    print(f"{len(rows)} real trials, {sum(r['real_fell'] for r in rows)} fell; {args.sims} simulations each")
    print("| better than the default | real trials (no fall) | fall in >= 1 simulation | fall in every simulation |")
    print("|---|---|---|---|")
    for lo, hi in GROUPS:
        sel = [r for r in rows if not r["real_fell"] and lo <= 1.0 - r["real_cost"] / args.default_cost < hi]
        name = f">= {lo:.0%}" if hi == np.inf else (f"< {hi:.0%}" if lo == -np.inf else f"{lo:.0%} to {hi:.0%}")
        print(f"| {name} | {len(sel)} | {sum(r['sim_falls'] > 0 for r in sel)} | "
              f"{sum(r['sim_falls'] == args.sims for r in sel)} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
