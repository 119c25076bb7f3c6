"""``mfgait calibrate CONFIG``: estimate mu_sim, mu_eps, sigma_sim, sigma_eps and s_tot (thesis Sec. 5.2)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="estimate the GP prior means, noise levels and signal std from evaluations at the default gains",
        description="Evaluate the default gains on each source (and the simulation at random points) and write "
        "<config>.calibration.toml next to the config; `mfgait learn` then uses those [model] values.",
    )
    p.add_argument("config", type=Path, help="experiment config (TOML)")
    p.add_argument("--robot", default=None, metavar="NAME|DIR",
                   help="robot of the sim and proxy worlds (overrides [sim] robot): a shipped name or a directory")
    p.add_argument("--workers", type=int, default=None, help="simulation worker processes (default: [sim] workers)")
    p.add_argument("--out", type=Path, default=None, help="where to write (default: <config>.calibration.toml)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mfgait.errors import ConfigError
    from mfgait.experiment.calibrate import run_calibration, write_calibration
    from mfgait.experiment.config import load_config
    from mfgait.experiment.study_setup import make_real_backend, make_sim_batch

    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: must be >= 1")
    cfg = load_config(args.config, use_calibration=False)
    if args.robot is not None:
        from mfgait.experiment.config import set_robot

        set_robot(cfg.sim, cfg.real, args.robot, "--robot", force=True)
    sim = make_sim_batch(cfg, args.workers)
    real = make_real_backend(cfg, Path("runs") / f"{cfg.name}-calibrate.db")
    try:
        cal = run_calibration(cfg, sim, real)
    finally:
        sim.close()
        real.close()
    path = write_calibration(cfg, cal, args.out)
    print("estimates: " + ", ".join(f"{k} = {v:.4g}" for k, v in cal.model.items()))
    print(f"penalty scale: default cost = {cal.default_cost:.4g}, s = {cal.s:.4g}, psi_J = {cal.psi_j:.4g}")
    print(f"wrote {path}")
    return 0
