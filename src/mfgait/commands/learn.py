"""``mfgait learn CONFIG``: run a study to its stop rule (MF-ES over sim and real, or Random Search)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "learn",
        help="learn gains with MF-ES (or Random Search) over simulation and real trials",
        description="Run the study of an experiment config to its stop rule. Interrupted (Ctrl-C, kill)? Run the "
        "same command again: it resumes, re-running a trial that was asked but never told.",
    )
    p.add_argument("config", type=Path, help="experiment config (TOML), e.g. examples/foot2d.toml")
    p.add_argument("--study", type=Path, default=None,
                   help="study database (default: runs/<name>-<method>.db); created if missing, resumed if present")
    p.add_argument("--robot", default=None, metavar="NAME|DIR",
                   help="robot of the sim and proxy worlds (overrides [sim] robot): a shipped name or a directory")
    p.add_argument("--workers", type=int, default=None, help="simulation worker processes (default: [sim] workers)")
    p.add_argument("--method", choices=("mfes", "random", "es"), default=None,
                   help="mfes (default from [experiment] method); random (Random Search, Algorithm 1, rho 0.125, "
                        "real source only); es (Entropy Search on the real source only; with [real] backend = "
                        "\"sim\" a simulation-only run)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", dest="overrides",
                   help="set a config value for this run (repeatable; VALUE in TOML syntax), e.g. --set "
                        "safety.p_fall_real=0.01; validated like the file")
    p.add_argument("--no-calibration", action="store_true",
                   help="ignore <config>.calibration.toml and use the config's [model] values")
    p.add_argument("--report", type=Path, default=None, metavar="DIR",
                   help="when the study has stopped, also write its report (as `mfgait report STUDY --out DIR`)")
    p.add_argument("--dashboard", action="store_true",
                   help="serve the live dashboard of the study while learning (see `mfgait dashboard`)")
    from mfgait.commands.dashboard import add_server_options

    add_server_options(p, "dashboard TCP port (with --dashboard)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mfgait.errors import ConfigError
    from mfgait.experiment.config import load_config
    from mfgait.experiment.learn import learn

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: must be >= 1")
    cfg = load_config(args.config, use_calibration=not args.no_calibration, overrides=args.overrides)
    if args.robot is not None:
        from mfgait.experiment.config import set_robot

        set_robot(cfg.sim, cfg.real, args.robot, "--robot", force=True)
    server = _start_dashboard(args, cfg) if args.dashboard else None
    try:
        summary = learn(cfg, study_path=args.study, method=args.method, workers=args.workers)
    finally:
        if server is not None:
            server.stop()
    if summary.aborted:
        return 1
    if args.report is not None:
        from mfgait.report.build import build_report
        from mfgait.report.data import load_study_data

        rep = build_report(load_study_data(str(summary.study_path)), args.report, 5, None, 35)
        print(f"report: {len(rep.figures)} figures and {rep.out / 'index.html'}")
    return 0


def _start_dashboard(args: argparse.Namespace, cfg):  # noqa: ANN001 - ExperimentConfig, imported lazily
    """The dashboard as its own low-priority child process (:mod:`mfgait.dashboard.process`), serving the study
    that ``learn`` opens or creates; stopped when learning ends."""
    from mfgait.commands.dashboard import require_stack
    from mfgait.dashboard.process import NICENESS, DashboardProcess
    from mfgait.dashboard.server import check_port, resolve_token
    from mfgait.experiment.study_setup import default_study_path

    require_stack()
    token = resolve_token(args.host, args.token)
    if args.study is None:
        args.study = default_study_path(cfg, args.method or cfg.method)
    server = DashboardProcess(args.study, args.host, check_port(args.port), token, tuple(args.allow_host))
    print(f"dashboard: {server.start()} (process {server.proc.pid}, nice {NICENESS})", flush=True)
    from mfgait.commands.dashboard import page_token_note

    print(page_token_note(server.page_token, token), flush=True)
    return server
