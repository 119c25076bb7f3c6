"""Acceptance numbers of every shipped robot: the walking checks and the trunk roll.

Per robot (``--robot``, default all shipped) and world (sim, proxy):

* ``walk``: 20 seeded 13 s trials (3 s on the spot, 10 s forward) with the reference gains (the ``walk``
  part of ``benchmarks/sim_acceptance.py``): falls, mean forward speed against the robot's target
  (0.1 m/s for the igus HOP's 0.40 m leg, scaled linearly with the leg length: 0.1 x leg / 0.40 m), max
  lateral drift, median costs, real-time factors (wall clock and per CPU second);
* ``roll``: trunk roll amplitude in default walking: ``offset + mag sin(mu - phase)`` fitted to the true
  trunk roll (asin of the trunk quaternion's roll term; no sensor noise) over the walking part (t >= 1 s) of
  ``--roll-seeds`` trials, against the NimbRo-OP2's expected roll amplitude 0.0485 rad (target <= 1.3x);
  and the fraction of stance ticks (a sole in floor contact, the other not) in which the stance sole is
  tilted by more than 0.02 rad against the floor ("rolling on its edge").

    python benchmarks/robot_acceptance.py [--robot igus_hop --robot kid_op] [--part walk --part roll]
        [--seeds 20] [--roll-seeds 5] [--out benchmarks/out/robot_acceptance.json]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path

import mujoco
import numpy as np
from sim_acceptance import walk

from mfgait.gait.feedback import fit_sinusoid
from mfgait.sim import DEFAULT_GAINS, SimRunner
from mfgait.sim.robot_description import load_robot, shipped_robots

NIMBRO_OP2_ROLL = 0.0485  # rad, expected fused roll amplitude of the NimbRo-OP2 (cap_gait xs1)
EDGE_TILT = 0.02  # rad: a stance sole tilted more than this against the floor is on its edge
IGUS_LEG = 0.4  # m


def target_speed(robot: str) -> float:
    k = load_robot(robot).kinematics
    return 0.1 * (k["thigh"] + k["shank"]) / IGUS_LEG


class SoleRecorder:
    """Per tick: the true trunk roll, and per sole whether it touches the floor and its tilt."""

    def __init__(self, runner: SimRunner) -> None:
        m = runner.model
        self.trunk = runner.idx.trunk
        self.soles = runner.idx.soles
        self.sites = runner.idx.sole_sites
        self.floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.roll: list[float] = []
        self.contact: list[tuple[bool, bool]] = []
        self.tilt: list[tuple[float, float]] = []

    def frame(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        qw, qx, qy, qz = d.xquat[self.trunk]
        self.roll.append(math.asin(max(-1.0, min(1.0, 2.0 * (qw * qx + qy * qz)))))
        touch = [False, False]
        for k in range(d.ncon):
            c = d.contact[k]
            for i, g in enumerate(self.soles):
                if (c.geom1 == g and c.geom2 == self.floor) or (c.geom2 == g and c.geom1 == self.floor):
                    touch[i] = True
        self.contact.append((touch[0], touch[1]))
        self.tilt.append(tuple(math.acos(max(-1.0, min(1.0, d.site_xmat[s][8]))) for s in self.sites))


def roll(robot: str, world: str, seeds: int) -> dict:
    r = SimRunner(world, robot=robot)
    settle = int(round(0.5 / 0.01))
    amps, offsets, edge = [], [], []
    for s in range(seeds):
        rec = SoleRecorder(r)
        res = r.run(DEFAULT_GAINS, seed=s, recorder=rec, log_joints=False)
        log = res.log
        true_roll = np.array(rec.roll[settle:settle + len(log.t)])
        keep = log.t >= 1.0
        off, mag, _ = fit_sinusoid(log.phase[keep], true_roll[keep])
        amps.append(abs(mag))
        offsets.append(off)
        c = np.array(rec.contact[settle:settle + len(log.t)])[keep]
        t = np.array(rec.tilt[settle:settle + len(log.t)])[keep]
        single = c[:, 0] ^ c[:, 1]
        stance = np.where(c[:, 0], t[:, 0], t[:, 1])[single]
        edge.append(float(np.mean(stance > EDGE_TILT)) if len(stance) else float("nan"))
    out = {"trials": seeds, "roll_amplitude": statistics.mean(amps), "roll_amplitude_max": max(amps),
           "ratio_to_nimbro_op2": statistics.mean(amps) / NIMBRO_OP2_ROLL, "roll_offset": statistics.mean(offsets),
           "stance_on_edge_fraction": statistics.mean(edge)}
    print(robot, world, "roll", out, flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", action="append", default=None)
    ap.add_argument("--part", action="append", choices=["walk", "roll"], default=None)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--roll-seeds", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/out/robot_acceptance.json"))
    args = ap.parse_args()
    robots = args.robot or shipped_robots()
    parts = args.part or ["walk", "roll"]
    res: dict = {"default_gains": DEFAULT_GAINS}
    for robot in robots:
        row: dict = {"target_speed": target_speed(robot)}
        if "walk" in parts:
            row["walk"] = walk(args.seeds, robot)
            for w, v in row["walk"].items():
                v["checks"] = {"falls": v["falls"] <= (1 if w == "sim" else 2),
                               "speed": v["mean_speed"] is not None and v["mean_speed"] >= row["target_speed"],
                               "realtime_factor_cpu_50x": v["median_realtime_factor_cpu"] >= 50}
        if "roll" in parts:
            row["roll"] = {w: roll(robot, w, args.roll_seeds) for w in ("sim", "proxy")}
        res[robot] = row
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
