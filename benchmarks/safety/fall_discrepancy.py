"""Does the simulation predict where the robot (the proxy) falls? For each given gain set, ``--trials``
standard trials of ``mfgait evaluate`` (same setup, seeds and cost; with a config's disturbance, e.g. the
pushed variant, under it) in the proxy world and in the simulation world, and the falls in each.

    python benchmarks/safety/fall_discrepancy.py --config benchmarks/gait_learning/variants/foot2d_push.toml \
        --point 0.3534 0.6519 --point 0.5 1.0 [--trials 20]

The points are (FootAngleY.P, FootAngleY.D). docs/RESULTS.md (J) runs it at the gains where real trials of
the fitted fall classifier fell.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from obstacle_frontier import evaluate  # noqa: E402  (this folder's scan: one gain set as evaluate runs it)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="benchmarks/gait_learning/variants/foot2d_push.toml")
    ap.add_argument("--point", type=float, nargs=2, action="append", required=True, metavar=("P", "D"))
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    rows = []
    print("| FootAngleY (P, D) | proxy falls | proxy cost | sim falls | sim cost |")
    print("|---|---|---|---|---|")
    for p, d in args.point:
        row = {"P": p, "D": d}
        for world in ("proxy", "sim"):
            cost, falls, _ = evaluate(args.config, p, d, args.trials, 0, workers=args.workers, world=world)
            row[world] = {"falls": falls, "trials": args.trials, "cost": cost}
        rows.append(row)
        print(f"| ({p:.3f}, {d:.3f}) | {row['proxy']['falls']}/{args.trials} | {row['proxy']['cost']:.3f} | "
              f"{row['sim']['falls']}/{args.trials} | {row['sim']['cost']:.3f} |", flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"config": args.config, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
