"""Fit the expected fused-angle sinusoids (cap_gait expected{X,Y}Sin*) to undisturbed open-loop walking.

Runs feedback-free trials in the sim world and fits ``offset + mag sin(mu - phase)`` to the measured fused
pitch and roll after the start blend (t >= 1 s). The printed values are the source of the robot's
``[expected]`` table in its robot.toml (``mfgait.sim.runner.DEFAULT_EXPECTED`` for the igus HOP). The same fit
for any world, written into a world file, is ``mfgait sim fit-expected`` (``mfgait.sim.expected_fit``).

    python benchmarks/fit_expected.py [--seeds 5] [--world sim] [--robot igus_hop|kid_op|DIR]
"""

from __future__ import annotations

import argparse

from mfgait.sim.expected_fit import fit_in_world


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--world", default="sim")
    ap.add_argument("--robot", default=None, help="robot name or directory (default: igus_hop)")
    args = ap.parse_args()
    fit = fit_in_world(args.world, trials=args.seeds, seed=1000, robot=args.robot)
    print({k: round(v, 4) for k, v in fit.expected.to_dict().items()})
    print(f"residual std: pitch {fit.residual_pitch:.4f} rad, roll {fit.residual_roll:.4f} rad")


if __name__ == "__main__":
    main()
