"""``mfgait bench``: sample-efficiency comparison of the methods on two-source problems, or ``--speed``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from mfgait.errors import ConfigError


def _methods(text: str) -> list[str]:
    from mfgait.bo import METHODS

    out = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in out if m not in METHODS]
    if bad or not out:
        raise argparse.ArgumentTypeError(f"unknown method {bad[0] if bad else text!r}; choose from {','.join(METHODS)}")
    return out


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from exc
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text!r}")
    return v


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from exc
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return v


def _sizes(text: str) -> list[tuple[int, int]]:
    out = []
    for item in text.split(","):
        d, sep, n = item.strip().partition(":")
        try:
            dn = (int(d), int(n))
        except ValueError:
            dn = (0, 0)
        if not sep or dn[0] < 1 or dn[1] < 1:
            raise argparse.ArgumentTypeError(f"expected D:N pairs with D, N >= 1 (e.g. 4:150,4:1000), got {text!r}")
        out.append(dn)
    return out


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench", help="benchmark the optimization methods on two-source problems",
        description="Run each method on a two-source problem for several seeds until a total cost budget is "
                    "spent; print median and quartiles of inference regret at 25/50/75/100% of the budget. "
                    "With --speed: seconds per ask() against the number of observations (fixed model), and "
                    "with the default MAP fit at n = 150 and 1000 in 4-D (the fit's share).",
    )
    p.add_argument("--problem", default="forrester",
                   help="built-in problem (forrester, currin, park, branin, hartmann3, gp-prior-1d, gp-prior-2d, "
                        "gp-prior-2d@SEED) or module:attr")
    p.add_argument("--methods", type=_methods, default=["mfes", "es", "ei", "random"],
                   help="comma-separated methods (default mfes,es,ei,random)")
    p.add_argument("--seeds", type=_count, default=10, help="number of seeds 0..N-1 (default 10)")
    p.add_argument("--budget", type=_positive, default=60.0, help="total cost budget per run (default 60)")
    p.add_argument("--sim-cost", type=_positive, default=None, help="override the problem's sim cost")
    p.add_argument("--real-cost", type=_positive, default=None, help="override the problem's real cost")
    p.add_argument("--init-real", type=_count, default=2, help="initial real points (all methods; default 2)")
    p.add_argument("--init-sim", type=_count, default=2, help="initial sim points (mfes only; default 2)")
    p.add_argument("--option", action="append", default=[], metavar="KEY=JSON",
                   help="an option passed to the method (repeatable), e.g. --option n_representers=50")
    p.add_argument("--workdir", type=Path, default=None, help="keep the study databases here (default: temporary)")
    p.add_argument("--json", type=Path, default=None, help="write the full result (traces) as JSON here")
    p.add_argument("--plot", type=Path, default=None, metavar="P.png",
                   help="write the sample-efficiency figure here: median inference regret against cumulative cost, "
                        "quartile bands, one line per method")
    p.add_argument("--speed", action="store_true", help="run the speed benchmark instead")
    p.add_argument("--repeats", type=_count, default=3, help="--speed: asks timed per setting (default 3)")
    p.add_argument("--sizes", type=_sizes, default=None, metavar="D:N,...",
                   help="--speed: only these (dimension, observations) settings, for the fixed-model rows and the "
                        "fitted rows, e.g. 4:150,4:1000 (default: the fixed rows for d 2, 4 and n 50-600, the "
                        "fitted rows for 4:150,4:1000)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def _options(items: list[str]) -> dict:
    out = {}
    for item in items:
        key, sep, val = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"--option {item!r}: expected KEY=VALUE")
        try:
            out[key] = json.loads(val)
        except json.JSONDecodeError:
            out[key] = val
    return out


def _code_version() -> dict:
    """The git commit of the source tree and whether src/ has uncommitted changes (for the record)."""
    import subprocess

    root = Path(__file__).resolve().parents[3]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "src"], capture_output=True,
                               text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return {}
    return {"commit": commit or None, "uncommitted_src_changes": bool(dirty)}


def _write_json(path: Path | None, result: dict) -> None:
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(result, indent=1) + "\n")
    except OSError as exc:
        raise ConfigError(f"--json {path}: cannot write ({exc})") from exc


def run(args: argparse.Namespace) -> int:
    progress = None if args.quiet else sys.stderr
    options = _options(args.option)
    result: dict
    if args.speed:
        from mfgait.bench.speed import format_speed, format_speed_fit, run_speed, run_speed_fit

        opts = {"n_representers": 50, **options}
        code = _code_version()
        result = run_speed(repeats=max(1, args.repeats), options=opts, progress=progress, settings=args.sizes)
        fit_settings = {"settings": args.sizes} if args.sizes is not None else {}
        result["fit"] = run_speed_fit(repeats=max(1, args.repeats), options=opts, progress=progress, **fit_settings)
        result["command"] = " ".join(["mfgait", *sys.argv[1:]])
        result["code"] = code
        _write_json(args.json, result)
        print(format_speed(result))
        print(format_speed_fit(result["fit"]))
        return 0

    if args.seeds < 1:
        raise ConfigError(f"--seeds {args.seeds}: at least 1 seed is needed (seeds 0..N-1 are run)")
    from mfgait.bench.problems import load_problem
    from mfgait.bench.runner import format_table, run_benchmark

    problem = load_problem(args.problem)
    if args.plot is not None and getattr(problem, "optimum", None) is None:
        raise ConfigError(f"--plot {args.plot}: problem {args.problem!r} has no 'optimum', so no regret to draw")
    if args.sim_cost is not None or args.real_cost is not None:
        costs = dict(problem.costs)
        if args.sim_cost is not None:
            costs["sim"] = args.sim_cost
        if args.real_cost is not None:
            costs["real"] = args.real_cost
        problem.costs = costs
    if progress is not None:
        print(f"mfgait bench: {args.problem}, methods {','.join(args.methods)}, {args.seeds} seeds, "
              f"budget {args.budget:g}, costs {problem.costs}", file=progress, flush=True)
    code = _code_version()  # at the start: the code the runs import
    result = run_benchmark(problem, args.methods, list(range(args.seeds)), args.budget, args.workdir,
                           args.init_real, args.init_sim, options, progress=progress, problem_name=args.problem)
    result["command"] = " ".join(["mfgait", *sys.argv[1:]])
    result["code"] = code
    _write_json(args.json, result)
    if args.plot is not None:
        from mfgait.bench.efficiency_plot import plot_efficiency

        plot_efficiency({args.problem: (result["runs"], args.budget)}, args.plot)
    if getattr(problem, "optimum", None) is None:
        print("(the problem has no 'optimum': regret is not available; see rec_value in the JSON)")
    print(format_table(result["summary"], result["budgets"],
                       f"inference regret on {args.problem}: median [q25, q75] (median real evaluations), "
                       f"{args.seeds} seeds, costs {problem.costs}"))
    return 0
