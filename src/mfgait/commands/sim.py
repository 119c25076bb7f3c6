"""``mfgait sim``: the simulated robots (igus Humanoid Open Platform by default): info, one trial, 2D gain scans."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from mfgait.sim.protocol import TrialConfig

_TRIAL = TrialConfig()  # the protocol's defaults

if sys.platform.startswith("linux"):  # headless rendering (EGL); must be set before mujoco is imported
    os.environ.setdefault("MUJOCO_GL", "egl")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sim", help="the MuJoCo robot: model info, one trial, gain scans",
                       description="The simulated igus Humanoid Open Platform walking with the NimbRo gait and "
                       "Fused Feedback (worlds: sim, proxy and the shipped reality proxies, docs/SIM.md).")
    ssub = p.add_subparsers(dest="sim_command", metavar="SUBCOMMAND")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    info = ssub.add_parser("info", help="joints, dof, mass, height, timestep")
    info.add_argument("--json", action="store_true", help="print JSON")
    _robot_arg(info)
    info.set_defaults(func=run_info)

    tr = ssub.add_parser("trial", help="run one trial and print its summary")
    _world_args(tr)
    _trial_args(tr)
    tr.add_argument("--gain", action="append", default=[], metavar="NAME=VALUE",
                    help="set a feedback gain (repeatable), e.g. FootAngleY.P=0.5")
    tr.add_argument("--no-default-gains", action="store_true",
                    help="start from all gains 0 (feedback off) instead of the reference gains")
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the summary as JSON")
    tr.add_argument("--log", type=Path, default=None, metavar="PATH.csv", help="write the 100 Hz trial log")
    tr.add_argument("--video", type=Path, default=None, metavar="PATH.gif|.mp4", help="render a video")
    tr.set_defaults(func=run_trial_cmd)

    fe = ssub.add_parser("fit-expected", help="refit the expected fused angles of a world (or from real logs)",
                         description="Refit the gait's expected fused pitch and roll as an operator does on a real "
                         "robot: walk with the feedback off and fit offset + mag sin(mu - phase) to the fused "
                         "angles (in the world, without its pushes; or from --log files of a real robot). "
                         "--out writes them as the [expected] table of a world TOML (docs/SIM.md).")
    _world_args(fe)
    _trial_args(fe)
    fe.add_argument("--trials", type=int, default=5, help="feedback-free trials in the world (default 5)")
    fe.add_argument("--seed", type=int, default=1000, help="seed of the first trial (default 1000)")
    fe.add_argument("--log", action="append", default=[], type=Path, metavar="LOG.csv",
                    help="fit from recorded feedback-free walking logs instead (real-log format with a phase "
                    "column; repeatable)")
    fe.add_argument("--out", type=Path, default=None, metavar="WORLD.toml",
                    help="write the fit as the [expected] table of this world file (updated in place if it exists, "
                    "else a new file extending --world / --world-config)")
    fe.add_argument("--json", action="store_true", help="print the fit as JSON")
    fe.set_defaults(func=run_fit_expected_cmd)

    sc = ssub.add_parser("scan", help="2D grid scan of two gains (mean cost over seeds), figure + CSV")
    _world_args(sc, multiple=True)
    _trial_args(sc)
    sc.add_argument("--gain", action="append", default=[], metavar="NAME",
                    help="a gain to scan (give exactly two), e.g. --gain FootAngleY.P --gain FootAngleY.D")
    sc.add_argument("--range", action="append", default=[], metavar="NAME=LO:HI",
                    help="scan range of a gain (default 0:2)")
    sc.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="fixed value of another gain (default: the other gains are 0)")
    sc.add_argument("--grid", type=int, default=7, help="grid points per gain")
    sc.add_argument("--seeds", type=int, default=3, help="trials per cell")
    sc.add_argument("--fall-cost", type=float, default=1.0, help="cost assigned to a fallen trial")
    sc.add_argument("--out", type=Path, required=True, metavar="PATH.png", help="figure (the CSV goes next to it)")
    sc.set_defaults(func=run_scan_cmd)


def _robot_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default=None, metavar="NAME|DIR",
                   help="robot: a shipped name (igus_hop, default; kid_op) or a robot directory with a robot.toml")


def _world_args(p: argparse.ArgumentParser, multiple: bool = False) -> None:
    _robot_arg(p)
    if multiple:
        p.add_argument("--world", action="append", default=None, help="sim or proxy (repeat for both; default sim)")
    else:
        p.add_argument("--world", default="sim",
                       help="sim (default), proxy, a shipped reality (e.g. proxy_lab; docs/SIM.md) or a world TOML")
    p.add_argument("--world-config", type=Path, default=None, metavar="PATH.toml",
                   help="TOML with world overrides (keys of mfgait.sim.world.WorldConfig)")
    p.add_argument("--push", default=None, metavar="FORCE@TIME[:DURATION[:DIRECTION]]",
                   help="push the trunk: newtons at seconds after walking starts, for DURATION s (default 0.15), "
                   "DIRECTION in degrees (0 = from behind, default)")
    p.add_argument("--protocol", default=None, metavar="NAME",
                   help="disturbance protocol, e.g. robustness (random pushes + slope; docs/SIM.md)")
    p.add_argument("--imu", default=None, metavar="MODE",
                   help="sensing: estimator (gyro + accelerometer, default) or true+noise (the old model)")


def _trial_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--settle", type=float, default=_TRIAL.settle,
                   help=f"seconds standing before walking (default {_TRIAL.settle:g})")
    p.add_argument("--walk-in-place", type=float, default=_TRIAL.walk_in_place,
                   help=f"seconds on the spot (default {_TRIAL.walk_in_place:g})")
    p.add_argument("--walk-forward", type=float, default=_TRIAL.walk_forward,
                   help=f"seconds forward (default {_TRIAL.walk_forward:g})")
    p.add_argument("--gcv-x", type=float, default=_TRIAL.gcv_x,
                   help=f"forward command in [-1, 1] (default {_TRIAL.gcv_x:g})")


def _parse_assignments(items: list[str], flag: str) -> dict[str, float]:
    from mfgait.errors import ConfigError

    out: dict[str, float] = {}
    for it in items:
        name, sep, val = it.partition("=")
        if not sep:
            raise ConfigError(f"{flag} {it!r}: expected NAME=VALUE")
        try:
            v = float(val)
        except ValueError:
            raise ConfigError(f"{flag} {it!r}: value {val!r} is not a number") from None
        if not math.isfinite(v):
            raise ConfigError(f"{flag} {it!r}: value must be finite")
        out[name.strip()] = v
    return out


def _parse_push(spec: str | None) -> dict | None:
    from mfgait.errors import ConfigError

    if spec is None:
        return None
    try:
        force, _, rest = spec.partition("@")
        parts = rest.split(":")
        d = {"force": float(force), "time": float(parts[0])}
        if len(parts) > 1:
            d["duration"] = float(parts[1])
        if len(parts) > 2:
            d["direction_deg"] = float(parts[2])
        if len(parts) > 3:
            raise ValueError
    except ValueError:
        raise ConfigError(f"--push {spec!r}: expected FORCE@TIME[:DURATION[:DIRECTION]], e.g. 10@6:0.15:0") from None
    return d


def _world(name: str, args: argparse.Namespace):
    from mfgait.sim.world import get_world, load_world_toml

    w = get_world(name, source="--world")
    if args.world_config is not None:
        w = load_world_toml(args.world_config, base=name)
    if args.robot is not None:
        w = w.with_overrides({"robot": args.robot}, "--robot")
    push = _parse_push(args.push)
    if push is not None:
        w = w.with_overrides({"push": push}, "--push")
    for flag, key in (("--protocol", "protocol"), ("--imu", "imu")):
        if getattr(args, key) is not None:
            w = w.with_overrides({key: getattr(args, key)}, flag)
    return w


def _trial(args: argparse.Namespace):
    from mfgait.sim.runner import TrialConfig

    t = TrialConfig(settle=args.settle, walk_in_place=args.walk_in_place, walk_forward=args.walk_forward,
                    gcv_x=args.gcv_x)
    t.validate("command line")
    return t


def run_info(args: argparse.Namespace) -> int:
    import mujoco

    from mfgait.gait.engine import GaitEngine
    from mfgait.gait.poses import JOINT_NAMES
    from mfgait.sim.model import RobotIndex, place_in_pose, standing_height
    from mfgait.sim.robot_description import load_robot

    robot = load_robot(args.robot)
    m = robot.compile()
    d = mujoco.MjData(m)
    idx = RobotIndex.of(m, robot)
    halt = GaitEngine(robot.gait).halt_positions
    place_in_pose(m, d, idx, [halt[i] for i in idx.roles], clearance=0.0)
    straight = [0.0] * len(idx.roles)
    d2 = mujoco.MjData(m)
    place_in_pose(m, d2, idx, straight, clearance=0.0)
    info = {
        "model": robot.name,
        "robot_dir": str(robot.path.parent),
        "description": robot.description,
        "actuated_joints": list(robot.roles),
        "missing_roles": [r for r in JOINT_NAMES if r not in robot.joints],
        "kinematics": {k: list(v) if isinstance(v, tuple) else v for k, v in robot.kinematics.items()},
        "leg_length": robot.kinematics["thigh"] + robot.kinematics["shank"],
        "servo_classes": {c.name: [r for r, sc in robot.servo_of.items() if sc is c]
                          for c in robot.servo_classes.values()},
        "n_actuators": int(m.nu),
        "dof": int(m.nv),
        "total_mass": float(sum(m.body_mass)),
        "standing_height_halt_pose": standing_height(m, d),
        "height_straight": standing_height(m, d2),
        "timestep": float(m.opt.timestep),
        "control_dt": 0.01,
        "integrator": "implicitfast",
    }
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        for k, v in info.items():
            print(f"{k}: {', '.join(v) if isinstance(v, list) else v}")
    return 0


def run_trial_cmd(args: argparse.Namespace) -> int:
    from mfgait.sim.runner import DEFAULT_GAINS, SimRunner, gains_matrix

    gains = {} if args.no_default_gains else dict(DEFAULT_GAINS)
    gains.update(_parse_assignments(args.gain, "--gain"))
    gains_matrix(gains)  # validate names before building the world
    trial = _trial(args)
    world = _world(args.world, args)
    runner = SimRunner(world)
    rec = None
    if args.video is not None:
        from mfgait.errors import ConfigError
        from mfgait.sim.video import Recorder

        if args.video.suffix.lower() not in (".gif", ".mp4"):
            raise ConfigError(f"--video {args.video}: unknown format {args.video.suffix!r}; use .gif or .mp4")
        if args.video.suffix.lower() == ".mp4":
            import importlib.util

            if importlib.util.find_spec("imageio") is None:
                raise ConfigError(f"--video {args.video}: MP4 needs imageio and imageio-ffmpeg "
                                  "(pip install 'mfgait[video]'); or write a .gif")
        rec = Recorder(runner.model)
    res = runner.run(gains, seed=args.seed, trial=trial, recorder=rec)
    s = res.summary
    fall = f"FELL at {s['fall_time']:.2f} s" if s["fell"] else "no fall"
    print(f"world {s['world']} seed {s['seed']}: {fall}")
    print(f"distance {s['distance']:.3f} m, lateral drift {s['lateral_drift']:.3f} m, speed {s['speed']:.3f} m/s")
    print(f"cost sagittal {s['cost_sagittal']:.4f}, lateral {s['cost_lateral']:.4f} (integrated |e_P|, rad s)")
    print(f"real-time factor {s['realtime_factor']:.1f} ({s['sim_time']:.1f} s simulated in {s['wall_time']:.3f} s)")
    if args.json is not None:
        out = dict(s)
        out["gains"] = {k: v for k, v in gains.items() if v != 0.0}
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    if args.log is not None:
        res.log.save_csv(args.log)
    if rec is not None:
        rec.save(args.video)
        rec.close()
        print(f"wrote {args.video} ({len(rec.frames)} frames)")
    return 0


def run_fit_expected_cmd(args: argparse.Namespace) -> int:
    from mfgait.sim.expected_fit import fit_from_logs, fit_in_world, write_expected

    if args.log:
        from mfgait.cost.logfile import read_log

        fit = fit_from_logs([read_log(p) for p in args.log], source=", ".join(map(str, args.log)))
        if args.robot is not None:  # the robot the logs are of: the written table is tagged with it
            from dataclasses import replace

            from mfgait.sim.robot_description import load_robot

            fit = replace(fit, robot=load_robot(args.robot).name)
        base = str(args.world_config) if args.world_config is not None else args.world
        where = f"{len(args.log)} log file(s)"
    else:
        world = _world(args.world, args)
        fit = fit_in_world(world, args.trials, args.seed, trial=_trial(args))
        base = str(args.world_config) if args.world_config is not None else args.world
        where = f"world {world.name!r}, robot {fit.robot}, {fit.logs} feedback-free trials"
    vals = fit.expected.to_dict()
    if args.json:
        print(json.dumps({"expected": vals, "robot": fit.robot, "residual_pitch": fit.residual_pitch,
                          "residual_roll": fit.residual_roll, "samples": fit.samples, "trials": fit.logs,
                          "skipped_falls": fit.skipped_falls}, indent=2))
    else:
        print(f"fitted on {where} ({fit.samples} samples, {fit.skipped_falls} fallen skipped)")
        print("expected: " + ", ".join(f"{k} = {v:.4f}" for k, v in vals.items()))
        print(f"residual std: pitch {fit.residual_pitch:.4f} rad, roll {fit.residual_roll:.4f} rad")
    if args.out is not None:
        seeds = "" if args.log else f", seeds {args.seed}..{args.seed + args.trials - 1}"
        write_expected(args.out, fit, base=base, note=f"refitted by mfgait sim fit-expected ({where}{seeds})")
        print(f"wrote {args.out}", file=sys.stderr if args.json else sys.stdout)
    return 0


def run_scan_cmd(args: argparse.Namespace) -> int:
    from mfgait.errors import ConfigError
    from mfgait.gait.feedback import parse_gain_name
    from mfgait.sim.scan import plot, run_scan, write_csv

    if len(args.gain) != 2:
        raise ConfigError(f"--gain: give exactly two gains to scan, got {len(args.gain)}")
    for g in args.gain:
        parse_gain_name(g, "--gain")
    ranges = {g: (0.0, 2.0) for g in args.gain}
    for r in args.range:
        name, sep, val = r.partition("=")
        lo, sep2, hi = val.partition(":")
        try:
            rng = (float(lo), float(hi))
        except ValueError:
            raise ConfigError(f"--range {r!r}: expected NAME=LO:HI") from None
        if not sep or not sep2 or name not in ranges or not rng[0] < rng[1]:
            raise ConfigError(f"--range {r!r}: expected NAME=LO:HI with NAME one of the scanned gains and LO < HI")
        ranges[name] = rng
    base = _parse_assignments(args.set, "--set")
    from mfgait.sim.runner import gains_matrix

    gains_matrix(base, "--set")
    worlds = args.world or ["sim"]
    from mfgait.sim.world import get_world

    for w in worlds:
        get_world(w, source="--world")
    trial = _trial(args)
    push = _parse_push(args.push)
    overrides = {"push": push} if push else {}
    if args.robot is not None:
        from mfgait.sim.robot_description import load_robot

        load_robot(args.robot)  # a bad robot fails before the scan starts
        overrides["robot"] = args.robot
    overrides = overrides or None
    if args.world_config is not None:
        raise ConfigError("--world-config is not supported by scan; use --push or the Python API")
    for key in ("protocol", "imu"):  # disturbance protocol and sensing model (docs/SIM.md)
        if getattr(args, key) is not None:
            overrides = {**(overrides or {}), key: getattr(args, key)}
            get_world(worlds[0], overrides, source=f"--{key}")  # a bad value fails before the scan
    a, b = args.gain
    total = len(worlds) * args.grid * args.grid

    done = [0]

    def progress(w, i, j):
        done[0] += 1
        print(f"\r{done[0]}/{total} cells", end="", file=sys.stderr, flush=True)

    res = run_scan(a, b, ranges[a], ranges[b], args.grid, worlds, args.seeds, base, trial, overrides,
                   args.fall_cost, progress)
    print(file=sys.stderr)
    csv_path = args.out.with_suffix(".csv")
    write_csv(res, csv_path)
    title = f"{args.seeds} seeds/cell" + (f", push {args.push}" if args.push else "") + (
        f", fixed {base}" if base else "")
    plot(res, args.out, title)
    for w in worlds:
        c = res.cost[w]
        i, j = np.unravel_index(int(np.argmin(c)), c.shape)
        print(f"{w}: cost range [{c.min():.4f}, {c.max():.4f}], best {a}={res.values_a[i]:.3g} "
              f"{b}={res.values_b[j]:.3g}, mean cell std {res.std[w].mean():.4f}, falls {int(res.falls[w].sum())}")
    print(f"wrote {args.out} and {csv_path}")
    return 0


import numpy as np  # noqa: E402  (used by run_scan_cmd; kept after the MUJOCO_GL default)
