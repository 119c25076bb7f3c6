"""Measure the acceptance numbers of the simulated robot.

Parts (``--part``, default all):

* ``walk``: 20 seeded 13 s trials (3 s on the spot, 10 s forward) with the reference gains in the sim and the
  proxy world: falls, mean forward speed of the forward phase, lateral drift;
* ``push``: a documented push (10 N for 0.15 s, 6 s after walking starts, from behind, i.e. 3 s into the
  forward phase) in 10 seeded trials, feedback off against ArmAngleY + FootAngleY feedback (reference gains):
  median sagittal cost and falls;
* ``long``: the 25 s long test (3 s on the spot, 22 s forward) in both worlds;
* ``speed``: real-time factors (median over the walk trials; wall clock and CPU time).

    python benchmarks/sim_acceptance.py [--part walk --part push ...] [--seeds 20] [--out benchmarks/out/sim.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from mfgait.sim import DEFAULT_GAINS, SimRunner, TrialConfig

PUSH = {"force": 10.0, "time": 6.0, "duration": 0.15, "direction_deg": 0.0}


def walk(seeds: int, robot: str | None = None, worlds: tuple[str, ...] = ("sim", "proxy")) -> dict:
    out = {}
    for world in worlds:
        r = SimRunner(world, robot=robot)
        res = [r.run(DEFAULT_GAINS, seed=s, log_joints=False).summary for s in range(seeds)]
        ok = [x for x in res if not x["fell"]]
        out[world] = {
            "trials": seeds,
            "falls": sum(x["fell"] for x in res),
            "mean_speed": statistics.mean(x["speed"] for x in ok) if ok else None,
            "min_speed": min(x["speed"] for x in ok) if ok else None,
            "max_lateral_drift": max(x["lateral_drift"] for x in ok) if ok else None,
            "median_cost_sagittal": statistics.median(x["cost_sagittal"] for x in res),
            "median_cost_lateral": statistics.median(x["cost_lateral"] for x in res),
            "median_realtime_factor": statistics.median(x["realtime_factor"] for x in res),
            "median_realtime_factor_cpu": statistics.median(x["realtime_factor_cpu"] for x in res),
            "median_wall_time": statistics.median(x["wall_time"] for x in res),
        }
        print(robot or "igus_hop", world, out[world], flush=True)
    return out


def push(seeds: int) -> dict:
    out = {"push": PUSH}
    for world in ("sim", "proxy"):
        r = SimRunner(world, world_overrides={"push": PUSH})
        row = {}
        for name, gains in (("off", {}), ("on", {k: v for k, v in DEFAULT_GAINS.items()
                                                  if k.startswith(("ArmAngleY", "FootAngleY"))})):
            res = [r.run(gains, seed=s, log_joints=False).summary for s in range(seeds)]
            row[name] = {"falls": sum(x["fell"] for x in res),
                         "median_cost_sagittal": statistics.median(x["cost_sagittal"] for x in res),
                         "costs": [round(x["cost_sagittal"], 4) for x in res]}
        row["reduction"] = 1.0 - row["on"]["median_cost_sagittal"] / row["off"]["median_cost_sagittal"]
        out[world] = row
        print(world, {k: (v if k == "reduction" else {kk: vv for kk, vv in v.items() if kk != "costs"})
                      for k, v in row.items()}, flush=True)
    return out


def long(seeds: int) -> dict:
    out = {}
    trial = TrialConfig(walk_in_place=3.0, walk_forward=22.0)
    for world in ("sim", "proxy"):
        r = SimRunner(world)
        res = [r.run(DEFAULT_GAINS, seed=100 + s, trial=trial, log_joints=False).summary for s in range(seeds)]
        out[world] = {"trials": seeds, "falls": sum(x["fell"] for x in res),
                      "mean_speed": statistics.mean(x["speed"] for x in res),
                      "max_lateral_drift": max(x["lateral_drift"] for x in res),
                      "median_cost_sagittal": statistics.median(x["cost_sagittal"] for x in res)}
        print("long", world, out[world], flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", action="append", choices=["walk", "push", "long"], default=None)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--push-seeds", type=int, default=10)
    ap.add_argument("--long-seeds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/out/sim_acceptance.json"))
    args = ap.parse_args()
    parts = args.part or ["walk", "push", "long"]
    res = {}
    if "walk" in parts:
        res["walk"] = walk(args.seeds)
    if "push" in parts:
        res["push"] = push(args.push_seeds)
    if "long" in parts:
        res["long"] = long(args.long_seeds)
    res["default_gains"] = DEFAULT_GAINS
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
