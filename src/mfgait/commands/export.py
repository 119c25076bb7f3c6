"""``mfgait export STUDY --optuna URL``: a study as Optuna studies (one per source), for optuna-dashboard."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="export a study to Optuna storage (one Optuna study per source)",
        description="Write the study's trials to an Optuna storage through Optuna's API: one study "
        "'<name>-<source>' per source, with parameters (FloatDistribution from the bounds), values, states and "
        "user attributes (fell, falls, reason, source, ...); a fallen, excluded or abandoned trial becomes FAIL "
        "(user attribute mfgait_fail_as), so Optuna never calls a fall best. All or nothing: a failed export "
        "leaves nothing in the storage. Open it with optuna-dashboard URL or "
        "optuna.load_study(study_name=..., storage=URL). Needs pip install 'mfgait[optuna]'.",
    )
    p.add_argument("study", metavar="STUDY", help="study database file")
    p.add_argument("--optuna", required=True, metavar="URL", help="Optuna storage URL, e.g. sqlite:///out.db")
    p.add_argument("--name", default=None, metavar="PREFIX",
                   help="prefix of the Optuna study names (default: the study's name)")
    p.add_argument("--replace", action="store_true",
                   help="overwrite Optuna studies of the same names in that storage (default: refuse, exit 2)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from mfgait.export.optuna import _import_optuna, export_optuna
    from mfgait.study import Study

    optuna = _import_optuna()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with Study.load(args.study) as study:
        written = export_optuna(study, args.optuna, args.name, replace=args.replace)
    for w in written:
        print(f"{w.study_name}: {w.n_trials} trials ({w.n_complete} complete) -> {args.optuna}")
    return 0
