"""The reality gallery of docs/SIM.md: the reference gains' cost in every shipped world, with and without a push.

For each world (``sim``, ``proxy`` and the world files of ``src/mfgait/sim/worlds/``), ``--trials`` seeded
trials (seeds 0 .. n-1) at the reference gains (``mfgait.sim.DEFAULT_GAINS``) of the standard protocol (3 s on
the spot, 10 s forward): undisturbed; with the push the reference gains were tuned on (10 N for 0.15 s from
behind, 6 s after walking starts: world key ``push``); the same push with the feedback off (all gains 0: do
the reference gains still help in that world?); and three random pushes per trial (world key ``pushes``: the
``robustness`` protocol's sequence without its slope, drawn per trial seed). The cost is the sagittal
integral of |e_P| (rad s; what the learner's sagittal experiments measure before the penalty), given as
mean +- std (ddof 1) over the trials that did not fall, with the falls counted. A world that ships its own
expected angles (the operator's refit, ``[expected]``) is also measured with the robot's expected angles
(``expected = {}``), which shows what the refit takes out of the gap.

``--seed-table`` adds the world-seed sensitivity (how much of the gap is one draw of the joint calibration
offsets): for world seeds 1 .. 5 and the shipped 12345, the mean cost of ``--seed-trials`` trials with the
robot's expected angles and after a per-seed refit (``mfgait.sim.expected_fit.fit_in_world``, 3 trials).

``--ablate WORLD`` adds where that world's pushed gap comes from: the world with one group of fields
(sensing, latency, servos, payload, floor) put back to the proxy's, its expected angles refitted
(3 trials), ``--seed-trials`` pushed trials each.

    nice -n 10 python benchmarks/reality_gallery.py [--trials 20] [--worlds proxy proxy_lab ...] [--seed-table]
        [--ablate proxy_lab] [--json benchmarks/out/reality_gallery.json]

Prints markdown tables (the ones in docs/SIM.md "Reality gallery").
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from mfgait.cost import log_integral
from mfgait.errors import ConfigError
from mfgait.gait.feedback import ExpectedAngles
from mfgait.sim import DEFAULT_GAINS, SimRunner
from mfgait.sim.disturbances import PROTOCOLS
from mfgait.sim.expected_fit import fit_in_world
from mfgait.sim.world import get_world, latency_range, shipped_worlds

PUSH = {"force": 10.0, "time": 6.0, "duration": 0.15, "direction_deg": 0.0}
PUSHES = PROTOCOLS["robustness"]["pushes"]  # 3 random pushes per trial (6-12 N, 0.1-0.2 s, any direction)
SEED_WORLD_SEEDS = (12345, 1, 2, 3, 4, 5)
GROUPS = {
    "sensing": ("imu", "imu_noise", "imu_bias_std", "imu_mount_pitch", "imu_mount_roll", "gyro_noise", "gyro_bias_std",
                "acc_noise", "acc_bias_std"),
    "latency": ("sensor_latency", "actuation_latency"),
    "servos": ("servo_kp_scale", "servo_damping_scale", "servo_torque_scale", "servo_backlash"),
    "payload": ("trunk_mass_offset", "trunk_com_offset"),
    "floor": ("foot_friction", "friction_jitter", "contact_timeconst", "contact_dampratio"),
}


def costs(world, trials: int, seed0: int = 0, expected: ExpectedAngles | None = None,
          gains: dict[str, float] = DEFAULT_GAINS) -> dict:
    r = SimRunner(world, expected=expected)
    c, falls = [], 0
    for s in range(seed0, seed0 + trials):
        log = r.run(gains, s, log_joints=False).log
        if log.fell:
            falls += 1
        else:
            c.append(log_integral(log, "sagittal"))
    a = np.asarray(c)
    return {"mean": float(a.mean()) if a.size else None, "std": float(a.std(ddof=1)) if a.size > 1 else None,
            "falls": falls, "n": trials}


def cell(d: dict) -> str:
    if d["falls"] is None:
        return "no refit: feedback-free walking falls"
    if d["mean"] is None:
        return f"- ({d['falls']}/{d['n']} fell)"
    std = f" +- {d['std']:.3f}" if d["std"] is not None else ""
    return f"{d['mean']:.3f}{std} ({d['falls']}/{d['n']} fell)"


def describe(w) -> str:
    s0, s1 = latency_range(w.sensor_latency)
    a0, a1 = latency_range(w.actuation_latency)
    lat = f"{10 * (s0 + a0)}" + (f"-{10 * (s1 + a1)}" if (s1 + a1) != (s0 + a0) else "") + " ms"
    return (f"latency {lat}, kp x{w.servo_kp_scale:g}, damping x{w.servo_damping_scale:g}, torque "
            f"x{w.servo_torque_scale:g}, backlash {w.servo_backlash:g}, +{w.trunk_mass_offset:g} kg, friction "
            f"{w.foot_friction:g}, imu {w.imu}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--worlds", nargs="*", default=None,
                    help="world names or TOML paths (default: all shipped; none after --worlds)")
    ap.add_argument("--seed-table", action="store_true")
    ap.add_argument("--seed-worlds", nargs="*", default=["proxy", "proxy_lab"])
    ap.add_argument("--seed-trials", type=int, default=10)
    ap.add_argument("--ablate", nargs="*", default=[])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    worlds = shipped_worlds() if args.worlds is None else args.worlds  # --worlds alone: none (other tables only)
    t0 = time.process_time()
    rows = []
    for name in worlds:
        w = get_world(name)
        variants = [("as shipped" if w.expected else "robot's", w)]
        if w.expected:
            variants.append(("robot's", get_world(name, {"expected": {}})))
        for label, wv in variants:
            row = {"world": name, "expected": label, "describe": describe(w),
                   "no_push": costs(wv, args.trials),
                   "push": costs(get_world(wv, {"push": PUSH}), args.trials),
                   "push_off": costs(get_world(wv, {"push": PUSH}), args.trials, gains={}),
                   "pushes": costs(get_world(wv, {"pushes": PUSHES}), args.trials)}
            rows.append(row)
            print(f"{name} ({label}): {cell(row['no_push'])} | pushed {cell(row['push'])} | off {cell(row['push_off'])}"
                  f" | random {cell(row['pushes'])}", file=sys.stderr, flush=True)
    seed_rows = []
    if args.seed_table:
        for name in args.seed_worlds:
            for ws in SEED_WORLD_SEEDS:
                w = get_world(name, {"world_seed": ws, "expected": {}})
                try:
                    ex = fit_in_world(w, trials=3).expected
                except ConfigError:  # feedback-free walking falls at every seed: this robot cannot be refitted
                    ex = None
                none = {"mean": None, "std": None, "falls": None, "n": args.seed_trials}
                row = {"world": name, "world_seed": ws,
                       "robot": costs(w, args.seed_trials),
                       "refit": costs(w, args.seed_trials, expected=ex) if ex else none,
                       "robot_push": costs(get_world(w, {"push": PUSH}), args.seed_trials),
                       "refit_push": costs(get_world(w, {"push": PUSH}), args.seed_trials, expected=ex) if ex else none}
                seed_rows.append(row)
                print(f"{name} world_seed {ws}: robot's {cell(row['robot'])}, refit {cell(row['refit'])}",
                      file=sys.stderr, flush=True)
    ablate_rows = []
    proxy = get_world("proxy").to_dict()
    for name in args.ablate:
        for group, keys in {"none": (), **GROUPS}.items():
            w = get_world(name, {"expected": {}, **{k: proxy[k] for k in keys}})
            fit = fit_in_world(w, trials=3)
            row = {"world": name, "as_proxy": group,
                   "push": costs(get_world(w, {"push": PUSH}), args.seed_trials, expected=fit.expected)}
            ablate_rows.append(row)
            print(f"{name} with the proxy's {group}: pushed {cell(row['push'])}", file=sys.stderr, flush=True)
    cpu = time.process_time() - t0
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    print(f"\n{args.trials} trials per cell, reference gains, sagittal integral of |e_P| (rad s), mean +- std of the "
          f"trials that did not fall; push {PUSH['force']:g} N for {PUSH['duration']:g} s at t = {PUSH['time']:g} s "
          f"from behind. Commit {commit}, {cpu:.0f} CPU s.\n")
    print("| world | expected angles | no push | pushed | pushed, feedback off | 3 random pushes |" if rows else "")
    print("|---|---|---|---|---|---|" if rows else "")
    for r in rows:
        print(f"| {r['world']} | {r['expected']} | {cell(r['no_push'])} | {cell(r['push'])} | {cell(r['push_off'])} | "
              f"{cell(r['pushes'])} |")
    print("\n| world | what differs from sim |\n|---|---|" if rows else "")
    for r in rows:
        if r["expected"] != "robot's" or r["world"] in ("sim", "proxy"):
            print(f"| {r['world']} | {r['describe']} |")
    if seed_rows:
        print(f"\nWorld-seed sensitivity ({args.seed_trials} trials per cell; refit = fit-expected at that world seed, "
              "3 feedback-free trials):\n")
        print("| world | world_seed | robot's expected | refit | robot's, pushed | refit, pushed |")
        print("|---|---|---|---|---|---|")
        for r in seed_rows:
            print(f"| {r['world']} | {r['world_seed']} | {cell(r['robot'])} | {cell(r['refit'])} | "
                  f"{cell(r['robot_push'])} | {cell(r['refit_push'])} |")
    if ablate_rows:
        print(f"\nAblation ({args.seed_trials} pushed trials per cell, expected angles refitted per row, 3 trials):\n")
        print("| world | fields put back to the proxy's | pushed |")
        print("|---|---|---|")
        for r in ablate_rows:
            print(f"| {r['world']} | {r['as_proxy']} | {cell(r['push'])} |")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        out = {"commit": commit, "trials": args.trials, "push": PUSH, "rows": rows, "seed_rows": seed_rows,
               "ablate_rows": ablate_rows, "cpu_s": cpu}
        args.json.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
