"""``mfgait trials STUDY``: list a study's trials; abandon an open trial or exclude a complete one from the model.

``--abandon N --why TEXT`` gives up a waiting or running trial (e.g. one that a broken backend would repeat at
every restart); ``--exclude N --why TEXT`` takes a complete trial out of the model (state ``excluded``: it no
longer enters the GP, the recommendation or the best real trial, it stays listed with its cost and the reason,
and it still counts in the budget). Nothing is ever deleted.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from mfgait.errors import ConfigError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "trials",
        help="list a study's trials; abandon an open trial or exclude a complete one from the model",
        description="List the trials of a study (number, state, source, cost, fell, reason). With --abandon N or "
        "--exclude N (and --why TEXT, kept with the trial) change one trial first; nothing is deleted.",
    )
    p.add_argument("study", metavar="STUDY", help="study database file")
    act = p.add_mutually_exclusive_group()
    act.add_argument("--abandon", type=int, metavar="N", default=None,
                     help="give up waiting or running trial N (it will not be re-run)")
    act.add_argument("--exclude", type=int, metavar="N", default=None,
                     help="take complete trial N out of the model (kept and listed, marked excluded)")
    p.add_argument("--why", metavar="TEXT", default=None, help="the reason, stored with the trial (required with "
                   "--abandon and --exclude)")
    p.set_defaults(func=run)


def _fell(t: Any) -> str:
    ua = t.user_attrs or {}
    if "fell" in ua:
        return "yes" if ua["fell"] else "no"
    if isinstance(ua.get("falls"), int) and isinstance(ua.get("runs"), list):
        return f"{ua['falls']}/{len(ua['runs'])}"
    return "-"


def format_trials(trials: list) -> str:
    """The trial table as text."""
    lines = [f"{'#':>4}  {'state':<9}  {'source':<6}  {'cost':>10}  {'fell':>4}  reason"]
    for t in trials:
        cost = f"{t.value:10.4f}" if t.value is not None and math.isfinite(t.value) else f"{'-':>10}"
        lines.append(f"{t.number:>4}  {t.state:<9}  {t.source:<6}  {cost}  {_fell(t):>4}  {t.reason or ''}".rstrip())
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from mfgait.report.data import check_study_file
    from mfgait.study import Study

    number = args.abandon if args.abandon is not None else args.exclude
    if args.why is not None and number is None:
        raise ConfigError("--why goes with --abandon N or --exclude N")
    why = (args.why or "").strip()
    if number is not None and not why:
        raise ConfigError(f"--{'abandon' if args.abandon is not None else 'exclude'} {number}: say why with "
                          "--why TEXT (the reason is kept with the trial)")
    with Study.load(check_study_file(args.study)) as study:
        if args.abandon is not None:
            t = study.abandon(args.abandon, why)
            print(f"trial {t.number} abandoned: {why}")
        elif args.exclude is not None:
            t = study.exclude(args.exclude, why)
            print(f"trial {t.number} excluded from the model (cost {t.value:g} kept): {why}")
        trials = study.trials
        best = ""
        if any(t.source == "real" for t in study.complete_trials()):
            b = study.best_real()
            best = "; best observed real: " + ("none, the robot fell in every complete real trial" if b is None
                                               else f"#{b.number} cost {b.value:.4f} (a fall never counts)")
        print(f"study {args.study}: {len(trials)} trials" + best + (f" (read-only: {study.read_only})"
                                                                       if study.read_only else ""))
        print(format_trials(trials))
    return 0
