"""``mfgait evaluate [STUDY] [--params NAME=VALUE ...]``: learned gains against the default (Sec. 6.2.3).

In the simulation or the reality proxy (``--world sim|proxy``), or on the real robot (``--world real``, the
default for a study whose ``[real] backend`` is ``operator`` or ``command``): the same trials, each run by the
study's real backend and committed to ``OUT/evaluation.db`` before the next, so a killed evaluation resumes
(:mod:`mfgait.report.eval_real`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from mfgait.errors import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "evaluate",
        help="evaluate learned gains against the default gains (thesis Sec. 6.2.3)",
        description="Run paired trials with the optimized and the default gains: costs with and without the "
        "penalty (mean, std, falls), deviations over time, phase plots, mean absolute deviation and its integral, "
        "long trials and the obstacle disturbance test. Writes evaluation.json and figures.",
    )
    p.add_argument("study", nargs="?", metavar="STUDY", help="study database: evaluate its recommendation")
    p.add_argument("--params", nargs="+", metavar="NAME=VALUE", default=None,
                   help="gains to evaluate (instead of, or over, the study's recommendation)")
    p.add_argument("--default", nargs="+", metavar="NAME=VALUE", default=None, dest="defaults",
                   help="default (baseline) values of the evaluated gains (else the config's or the gait's)")
    p.add_argument("--config", metavar="CONFIG", default=None,
                   help="experiment config (TOML) for plane, fixed gains, penalty and protocol when there is no study")
    p.add_argument("--world", choices=("proxy", "sim", "real"), default=None,
                   help="where to evaluate: proxy, sim, or real (the study's [real] backend, operator or command; "
                        "resumable). Default: real when the study's backend is operator or command, else proxy")
    p.add_argument("--robot", default=None, metavar="NAME|DIR",
                   help="robot to evaluate (overrides the config's [sim] robot): a shipped name or a directory")
    p.add_argument("--plane", choices=("sagittal", "lateral"), default=None, help="plane (default: the config's)")
    p.add_argument("--trials", type=int, default=15, help="standard trials per gain set (default 15)")
    p.add_argument("--traces", type=int, default=5, help="trials in the time/phase plots and long trials (default 5)")
    p.add_argument("--long-duration", type=float, default=25.0, help="length of the long trials in s (default 25)")
    p.add_argument("--obstacle-trials", type=int, default=1, help="obstacle trials per gain set (default 1, 0: none)")
    p.add_argument("--suite", nargs="*", metavar="CLASS", default=None,
                   help="also run the robustness suite: strips of 3, 5, 8 mm, pushes of 5, 10, 15 N from four "
                        "directions, a 25 s walk and a 3 degree slope (no CLASS: all; else the named classes, e.g. "
                        "strip_5mm push_15N), both gain sets on the same seeds (mfgait.sim.disturbance_classes)")
    p.add_argument("--suite-trials", type=int, default=25, help="suite trials per class and gain set (default 25)")
    p.add_argument("--protocol", metavar="NAME", default=None,
                   help="disturbance protocol of every trial, e.g. robustness (mfgait.sim.disturbances)")
    p.add_argument("--seed", type=int, default=1000, help="first evaluation seed (default 1000)")
    p.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--out", metavar="DIR", default=None, help="output folder (default runs/<study>-evaluation)")
    p.add_argument("--runner", metavar="MODULE:ATTR", default=None, help="trial-log runner factory (advanced)")
    p.set_defaults(func=run)


def parse_assignments(items: list[str] | None, option: str) -> dict[str, float]:
    """``["FootAngleY.P=0.3", ...]`` -> dict, validating gain names and values."""
    from mfgait.gait.feedback import GAIN_NAMES

    out: dict[str, float] = {}
    for item in items or []:
        name, eq, value = item.partition("=")
        name = name.strip()
        if not eq or not name:
            raise ConfigError(f"{option} {item!r}: expected NAME=VALUE, e.g. FootAngleY.P=0.3")
        if name not in GAIN_NAMES:
            raise ConfigError(f"{option} {item!r}: unknown gain name {name!r} (e.g. FootAngleY.P, ArmAngleY.D)")
        try:
            v = float(value)
        except ValueError:
            raise ConfigError(f"{option} {item!r}: value {value!r} is not a number") from None
        if not math.isfinite(v):
            raise ConfigError(f"{option} {item!r}: value must be finite")
        if name in out:
            raise ConfigError(f"{option}: gain {name!r} given twice")
        out[name] = v
    return out


def build_setup(args: argparse.Namespace):
    from mfgait.report.eval_report import config_facts, penalty_setup, resolve_defaults
    from mfgait.report.eval_run import EvalSetup

    for name, lo in (("--trials", 1), ("--traces", 0), ("--obstacle-trials", 0), ("--workers", 1), ("--seed", 0),
                     ("--suite-trials", 1)):
        v = getattr(args, name[2:].replace("-", "_"))
        if v < lo:
            raise ConfigError(f"{name} must be >= {lo}, got {v}")
    params = parse_assignments(args.params, "--params")
    given_defaults = parse_assignments(args.defaults, "--default")
    if args.study is None and not params:
        raise ConfigError("give a STUDY (to evaluate its recommendation) or --params NAME=VALUE ...")
    cfg_dict, params, names, source = _evaluated_point(args, params)
    _choose_world(args, cfg_dict)
    facts = config_facts(cfg_dict, args.world)
    plane = args.plane or facts["plane"]
    if args.robot is not None:
        from mfgait.sim.robot_description import load_robot

        load_robot(args.robot)
        facts["overrides"] = {**facts["overrides"], "robot": args.robot}
    defaults = resolve_defaults(names, facts["defaults"], given_defaults)
    penalty, origin = penalty_setup(facts["penalty"], names)
    if len(penalty["theta_max"]) != len(names):
        penalty["theta_max"] = [float(max(abs(params[n]), 1e-9)) for n in names]
        origin += " (theta_max: the evaluated values, the config's did not match)"
    long_duration = float(args.long_duration)
    if not long_duration > facts["walk_in_place"]:
        raise ConfigError(f"--long-duration {long_duration:g} must exceed the walk-in-place time "
                          f"{facts['walk_in_place']:g} s")
    return EvalSetup(
        param_names=names,
        optimized={n: params[n] for n in names},
        default=defaults,
        fixed_gains=facts["fixed_gains"],
        plane=plane,
        world=args.world,
        overrides=_with_protocol(facts["overrides"], args.protocol),
        penalty=penalty,
        penalty_origin=origin,
        walk_in_place=facts["walk_in_place"],
        walk_forward=facts["walk_forward"],
        long_duration=long_duration,
        trials=args.trials,
        traces=min(args.traces, args.trials),
        obstacle_trials=args.obstacle_trials,
        seed=args.seed,
        runner=args.runner,
        source=source,
        suite=_suite_classes(args.suite),
        suite_trials=args.suite_trials,
        trial_protocol=facts.get("trial_protocol"),
    )


def _evaluated_point(args: argparse.Namespace, params: dict[str, float]
                     ) -> tuple[dict | None, dict[str, float], list[str], str]:
    """The config (``--config``, else the study's stored one), the evaluated gains (``--params``, else the
    study's recommendation), their names, and where they came from."""
    cfg_dict = None
    source = ""
    if args.config is not None:
        from mfgait.experiment.config import load_config

        cfg_dict = load_config(args.config).to_dict()
        source = f"config {args.config}"
    if args.study is not None:
        from mfgait.report.build import study_recommendation
        from mfgait.report.data import load_study_data

        data = load_study_data(args.study)
        if cfg_dict is None:
            cfg_dict = (data.extra.get("options") or {}).get("config")
        if params:
            unknown = [n for n in params if n not in data.param_names]
            names = data.param_names + unknown
            missing = [n for n in data.param_names if n not in params]
            if missing:
                raise ConfigError(f"--params: the study learns {', '.join(data.param_names)}; missing {missing[0]}")
            source = f"--params with the setup of study {args.study}"
        else:
            rec = study_recommendation(data)
            if rec is None or rec.get("x") is None:
                from mfgait.experiment.learner import no_recommendation_reason

                now = data.extra.get("recommendation_now")
                why = no_recommendation_reason(now if isinstance(now, dict) else None, len(data.complete()),
                                               data.method)
                raise ConfigError(f"{args.study}: the study has no recommendation: {why}. Evaluate chosen gains "
                                  "with --params NAME=VALUE ...")
            params = {n: float(v) for n, v in zip(data.param_names, rec["x"], strict=True)}
            names = data.param_names
            source = f"recommendation of study {args.study}"
    else:
        names = list(params)
        source = source or "--params"
    return cfg_dict, params, names, source


def _choose_world(args: argparse.Namespace, cfg_dict: dict | None) -> None:
    """``--world``: default "real" for a config with a real backend (operator or command), else "proxy"; "real"
    is checked against the config (``args.real_config`` set)."""
    if args.world is None:
        backend = ((cfg_dict or {}).get("real") or {}).get("backend")
        args.world = "real" if backend in ("operator", "command") else "proxy"
    if args.world == "real":
        backend = ((cfg_dict or {}).get("real") or {}).get("backend")
        if backend not in ("operator", "command"):
            raise ConfigError(f"--world real needs a study or --config whose [real] backend is operator or command "
                              f"(it is {backend!r})")
        if backend == "command" and args.config is None:
            raise ConfigError("--world real with [real] backend = \"command\": give --config CONFIG, the config whose "
                              "command you trust (a command line stored in a study file is not run)")
        if args.workers != 1:
            raise ConfigError("--workers: real trials run one at a time")
        args.real_config = dict((cfg_dict or {}).get("real") or {})


def _suite_classes(names: list[str] | None) -> list[str]:
    """``--suite`` (all classes), ``--suite A B`` (those), or no option (none), validated."""
    from mfgait.sim.disturbance_classes import SUITE_CLASSES, check_class

    if names is None:
        return []
    if not names:
        return list(SUITE_CLASSES)
    out = []
    for n in names:
        check_class(n, "--suite")
        if n in out:
            raise ConfigError(f"--suite: class {n!r} given twice")
        out.append(n)
    return out


def _with_protocol(overrides: dict, protocol: str | None) -> dict:
    """World overrides with ``--protocol NAME`` (a named disturbance bundle) added."""
    if protocol is None:
        return overrides
    from mfgait.sim.disturbances import check_protocol

    return {**overrides, "protocol": check_protocol(protocol, "--protocol")}


def run(args: argparse.Namespace) -> int:
    from mfgait.report.eval_report import format_table, run_evaluation
    from mfgait.report.eval_run import load_log_runner

    setup = build_setup(args)
    load_log_runner(setup.runner)  # fail early on a bad --runner
    if args.out is not None:
        out = Path(args.out)
    elif args.study is not None:
        out = Path("runs") / f"{Path(args.study).stem}-evaluation"
    else:
        out = Path("runs") / "evaluation"
    from mfgait.report.data import prepare_out_dir

    prepare_out_dir(out)
    print(f"evaluating ({setup.source}) in the {setup.world} world, {setup.plane} plane:", file=sys.stderr)
    for g in ("optimized", "default"):
        vals = setup.optimized if g == "optimized" else setup.default
        print(f"  {g}: " + ", ".join(f"{n}={vals[n]:.4g}" for n in setup.param_names), file=sys.stderr)
    if setup.world == "real":
        from mfgait.errors import AbortRequested
        from mfgait.report.eval_real import make_backend, run_real_evaluation

        backend = make_backend(args.real_config, out / "evaluation-trials")
        try:
            res = run_real_evaluation(setup, out, backend)
        except AbortRequested as exc:
            print(f"aborted: {exc}. Everything told so far is stored in {out / 'evaluation.db'}; run the same "
                  "command again to go on.", file=sys.stderr)
            return 1
        finally:
            backend.close()
    else:
        res = run_evaluation(setup, out, workers=args.workers)
    print(format_table(res))
    print(f"wrote {out / 'evaluation.json'} and {len(res['figures'])} figures in {out}")
    return 0
