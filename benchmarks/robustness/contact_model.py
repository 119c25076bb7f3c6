"""Is the trip physical? Strip falls of the default and of high-gain gains under other contact models.

The robustness suite's ``strip_5mm`` class (a 5 mm strip, 2 cm deep, at a random place; its draws for seeds
SEED..SEED+N-1) in the proxy world, for the default gains and high-gain gain sets, with one assumption of the
contact model changed at a time:

* ``sole_round_R``: the soles' toe and heel edges rounded with radius R mm (the box shortened by R at each
  end, a capsule across the sole at each end, flush with the sole's bottom; same friction and contact as the
  sole, drawn per trial);
* ``timeconst_T``: the soles' contact time constant (solref; the proxy's 0.015 s, the sim's 0.006 s);
* ``solimp_soft``: the soles' solimp (0.5, 0.95, 0.002) instead of (0.9, 0.95, 0.001): a softer, wider
  impedance transition;
* ``cone_elliptic``: MuJoCo's elliptic friction cone instead of the pyramidal one;
* ``friction_F``: sole friction F (the proxy's 0.8);
* ``strip_round``: the strip as a cylinder of diameter 5 mm lying across the path (a cable), ``strip_ridge``:
  a ridge of triangular profile 5 mm high with 45 degree flanks (a door threshold), instead of the
  sharp-edged box.

Every variant also runs ``--flat`` undisturbed trials per gain set (falls there would mean the variant
breaks walking, not that it changes the trip). Output: a markdown table (falls on the strip / flat falls)
and ``--json``.

    nice -n 10 python benchmarks/robustness/contact_model.py --trials 10 --json runs/robustness/contact_model.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

from mfgait.sim import DEFAULT_GAINS, SimRunner, TrialConfig
from mfgait.sim import robot_description as rdmod
from mfgait.sim.disturbance_classes import draw_disturbance

GAIN_SETS = {
    "default (0.5, 1.0)": (0.5, 1.0),
    "(0.7, 1.3)": (0.7, 1.3),
    "(A) s3 (0.893, 1.281)": (0.893, 1.281),
    "(A) s0 (1.160, 1.279)": (1.160, 1.279),
}
TRIAL = TrialConfig(walk_in_place=3.0, walk_forward=12.0)  # the suite's disturbed trial

VARIANTS: dict[str, dict] = {
    "baseline (proxy)": {},
    "sole_round_2.5": {"sole_round": 0.0025},
    "sole_round_5": {"sole_round": 0.005},
    "timeconst_0.006": {"world": {"contact_timeconst": 0.006}},
    "timeconst_0.03": {"world": {"contact_timeconst": 0.03}},
    "solimp_soft": {"solimp": (0.5, 0.95, 0.002)},
    "cone_elliptic": {"cone": "elliptic"},
    "friction_0.5": {"world": {"foot_friction": 0.5}},
    "friction_1.2": {"world": {"foot_friction": 1.2}},
    "strip_round": {"strip": "round"},
    "strip_ridge": {"strip": "ridge"},
}


def _compile(variant: dict):
    """A RobotDescription.compile with the variant's sole and strip geometry (model editing, no XML)."""

    def compile_(self, obstacles=()):
        spec = self.spec()
        r = variant.get("sole_round")
        if r:
            for name in self.soles:
                g = spec.geom(name)
                sx, sy, sz = (float(v) for v in g.size)
                body = g.parent
                px, py, pz = (float(v) for v in g.pos)
                g.size = [sx - r, sy, sz]
                bottom = pz - sz
                for sgn in (1.0, -1.0):
                    x = px + sgn * (sx - r)
                    c = body.add_geom(name=f"{name}_edge{'+' if sgn > 0 else '-'}",
                                      type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                                      fromto=[x, py - sy + r, bottom + r, x, py + sy - r, bottom + r], size=[r, 0, 0])
                    c.contype, c.conaffinity, c.priority, c.mass = 1, 1, 1, 0.0
                    c.condim = g.condim
        shape = variant.get("strip", "box")
        for i, o in enumerate(obstacles):
            kw = {"name": f"obstacle{i}", "contype": 1, "conaffinity": 1, "rgba": (0.8, 0.2, 0.2, 1.0)}
            if shape == "box":
                spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=(o.x, o.y, o.height / 2),
                                        size=(o.sx / 2, o.sy / 2, o.height / 2), **kw)
            elif shape == "round":  # a cylinder of diameter `height` lying across the path
                rad = o.height / 2
                spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=(rad, 0, 0),
                                        fromto=(o.x, o.y - o.sy / 2, rad, o.x, o.y + o.sy / 2, rad), **kw)
            elif shape == "ridge":  # a box turned 45 degrees about y, half below the floor: 45 degree flanks
                a = o.height / math.sqrt(2.0)
                q = (math.cos(math.pi / 8), 0.0, math.sin(math.pi / 8), 0.0)
                spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=(o.x, o.y, 0.0), quat=q,
                                        size=(a, o.sy / 2, a), **kw)
        m = spec.compile()
        if variant.get("cone") == "elliptic":
            m.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
        return m

    return compile_


def make_runner(variant: dict, world_overrides: dict) -> SimRunner:
    original = rdmod.RobotDescription.compile
    rdmod.RobotDescription.compile = _compile(variant)
    try:
        runner = SimRunner("proxy", world_overrides={**variant.get("world", {}), **world_overrides} or None)
    finally:
        rdmod.RobotDescription.compile = original
    m = runner.model
    soles = list(runner.idx.soles)
    extra = [g for g in range(m.ngeom) if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").count("_edge")]
    for g in extra:  # the rounded edges contact like the sole they belong to (its friction is drawn per trial)
        m.geom_solref[g] = m.geom_solref[soles[0]]
        m.geom_solimp[g] = m.geom_solimp[soles[0]]
    if "solimp" in variant:
        for g in soles + extra:
            m.geom_solimp[g, :3] = variant["solimp"]
    if extra:
        runner.idx = dataclasses.replace(runner.idx, soles=tuple(soles + extra))  # per-trial friction for the edges
    return runner


def run(trials: int, flat: int, seed: int, variants: list[str], gain_sets: list[str]) -> dict:
    out: dict = {"trials": trials, "flat": flat, "seed": seed, "gain_sets": gain_sets, "cells": {}}
    for vname in variants:
        v = VARIANTS[vname]
        flat_runner = make_runner(v, {})
        for gname in gain_sets:
            p, d = GAIN_SETS[gname]
            gains = dict(DEFAULT_GAINS)
            gains["FootAngleY.P"], gains["FootAngleY.D"] = p, d
            strip_falls = 0
            for s in range(seed, seed + trials):
                dist = draw_disturbance("strip_5mm", s)
                r = make_runner(v, dist.world)
                strip_falls += bool(r.run(gains, s, TRIAL, log_joints=False).log.fell)
            flat_falls, costs = 0, []
            for s in range(seed, seed + flat):
                res = flat_runner.run(gains, s, TRIAL, log_joints=False)
                flat_falls += bool(res.log.fell)
                costs.append(float(res.summary.get("cost_sagittal", float("nan"))))
            out["cells"][f"{vname} | {gname}"] = {"variant": vname, "gains": gname, "strip_falls": strip_falls,
                                                   "flat_falls": flat_falls,
                                                   "flat_cost": float(np.nanmean(costs)) if costs else None}
            print(f"{vname:<18} {gname:<24} strip {strip_falls}/{trials}  flat {flat_falls}/{flat}", file=sys.stderr,
                  flush=True)
    return out


def table(res: dict) -> str:
    gains = res["gain_sets"]
    lines = ["| variant | " + " | ".join(gains) + " |", "|---|" + "---|" * len(gains)]
    variants = []
    for c in res["cells"].values():
        if c["variant"] not in variants:
            variants.append(c["variant"])
    for v in variants:
        cells = [res["cells"][f"{v} | {g}"] for g in gains]
        lines.append(f"| {v} | " + " | ".join(f"{c['strip_falls']}/{res['trials']} ({c['flat_falls']}/{res['flat']})"
                                               for c in cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=10, help="strip trials per cell (seeds SEED..)")
    ap.add_argument("--flat", type=int, default=3, help="undisturbed trials per cell")
    ap.add_argument("--seed", type=int, default=31000, help="first seed (the suite's first strip seed)")
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--gains", nargs="+", default=list(GAIN_SETS), choices=list(GAIN_SETS),
                    help="gain sets (FootAngleY P, D; the other gains the reference's)")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args(argv)
    t0 = time.time()
    res = run(a.trials, a.flat, a.seed, a.variants, a.gains)
    res["seconds"] = time.time() - t0
    print(table(res))
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
