"""Falls of fixed FootAngleY gains on the proxy under the evaluation's obstacle strip and under small pushes
(docs/RESULTS.md (H)): which flat-ground gains are fragile.

    python benchmarks/robustness/disturbance_scan.py [--trials 10]

Strip: ``mfgait evaluate``'s obstacle field (:data:`mfgait.report.eval_run.OBSTACLES`, 5 mm at 0.45 m), trial
seeds 20000.. as its obstacle trials. Pushes: two trunk pushes of 4.8-8 N for 0.1-0.2 s from any direction,
1-12 s after walking starts, at least 3 s apart (the range the default probe of ``[sim] probes`` was chosen
from), trial seeds 40000... The other gains are the simulator's reference gains.
"""

from __future__ import annotations

import argparse

from mfgait.report.eval_run import OBSTACLES
from mfgait.sim import DEFAULT_GAINS, TrialConfig, run_trial

POINTS = [(0.5, 1.0), (0.8, 0.8), (0.7, 1.0), (0.7, 1.3), (0.8, 1.5), (0.9, 1.1), (1.0, 1.0), (1.161, 1.279),
          (1.5, 0.7), (0.0, 0.0)]
PUSHES = {"pushes": {"count": 2, "force": [4.8, 8.0], "duration": [0.1, 0.2], "direction_deg": [0.0, 360.0],
                     "window": [1.0, 12.0], "min_gap": 3.0}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10)
    args = ap.parse_args(argv)
    trial = TrialConfig(walk_in_place=3.0, walk_forward=10.0)
    print("| FootAngleY (P, D) | strip falls | push falls |")
    print("|---|---|---|")
    for p, d in POINTS:
        gains = dict(DEFAULT_GAINS, **{"FootAngleY.P": p, "FootAngleY.D": d})
        field = {"obstacles": [dict(o) for o in OBSTACLES]}
        strip = sum(run_trial(gains, "proxy", 20000 + i, trial, world_overrides=field, log_joints=False).log.fell
                    for i in range(args.trials))
        push = sum(run_trial(gains, "proxy", 40000 + i, trial, world_overrides=PUSHES, log_joints=False).log.fell
                   for i in range(args.trials))
        print(f"| ({p}, {d}) | {strip}/{args.trials} | {push}/{args.trials} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
