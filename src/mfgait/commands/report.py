"""``mfgait report STUDY --out DIR``: figures and an HTML page from a study database alone."""

from __future__ import annotations

import argparse
import sys

from mfgait.errors import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="figures and an HTML report of a study (from its database alone)",
        description="Write the report of a study: GP posterior surfaces (2D studies), KLD with the stop marker, "
        "evaluations per source, cost per iteration, the penalty function, summary.json and index.html.",
    )
    p.add_argument("study", metavar="STUDY", help="study database file")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created if needed)")
    p.add_argument("--snapshots", type=int, default=5, help="iterations shown in the posterior sequence (default 5)")
    p.add_argument(
        "--kld-threshold",
        type=float,
        default=None,
        metavar="EPS",
        help="draw where this KLD threshold would stop (default: the study's stop rule)",
    )
    p.add_argument("--resolution", type=int, default=35, help="grid points per axis for the surfaces (default 35)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mfgait.report.build import build_report
    from mfgait.report.data import load_study_data, prepare_out_dir

    if not 1 <= args.snapshots <= 12:
        raise ConfigError(f"--snapshots must be between 1 and 12, got {args.snapshots}")
    if not 5 <= args.resolution <= 200:
        raise ConfigError(f"--resolution must be between 5 and 200, got {args.resolution}")
    if args.kld_threshold is not None and not args.kld_threshold > 0:
        raise ConfigError(f"--kld-threshold must be > 0, got {args.kld_threshold}")
    data = load_study_data(args.study)
    prepare_out_dir(args.out)
    rep = build_report(data, args.out, args.snapshots, args.kld_threshold, args.resolution)
    s = rep.summary
    comp = s["complete_per_source"]
    print(f"study {args.study}: {s['n_trials']} trials, complete " + ", ".join(f"{k} {v}" for k, v in comp.items()))
    for note in rep.notes:
        print(f"note: {note}")
    print(f"stop reason: {s['stop_reason'] or 'not stopped'}")
    rec = s.get("recommendation")
    if rec:
        xs = ", ".join(f"{n}={v:.4g}" for n, v in zip(data.param_names, rec["x"], strict=True))
        pred = "" if rec.get("mean") is None else f" (predicted {rec['mean']:.4g} +- {rec['std']:.4g})"
        print(f"recommendation: {xs}{pred}")
    print(f"wrote {len(rep.figures)} figures, summary.json and {rep.out / 'index.html'}", file=sys.stdout)
    return 0
