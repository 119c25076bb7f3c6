"""``python -m benchmarks.peers.compare``: mfgait's MF-ES against emukit and BoTorch, side by side.

Every (problem, seed) task runs every method in one process, one after the other, on exactly the
protocol of ``mfgait bench`` (``mfgait.bench.runner``): the same built-in problem objects (bounds,
costs, optimum), the same seeded initial design (``initial_design``: ``init_real`` real points shared by
all methods, plus ``init_sim`` sim points for every method that uses the sim source), the same budget
rule (query while the cumulative cost is below the budget), and mfgait's own ``summarize`` for the
regret statistics. mfgait's methods run through ``run_one`` (a real Study); the peers through
``benchmarks.peers.loop.run_peer``.

The JSON (``--out``) is written after every task, so an interrupted run continues with ``--resume``.
At the end the peer section of ``benchmarks/RESULTS.md`` (between ``<!-- peers:begin -->`` and
``<!-- peers:end -->``) is rewritten; nothing else in that file changes.

Example::

    python -m benchmarks.peers.compare --seeds 10 --budget 20 --out benchmarks/out/peers.json --jobs 2 --speed
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

MFGAIT_METHODS = ("mfes", "es", "ei", "random", "mfes-fit", "es-fit")
PEER_METHODS = ("emukit-miso-es", "botorch-mf-mes", "botorch-mf-kg")
DEFAULT_METHODS = ("mfes", "es", "mfes-fit", "es-fit", "emukit-miso-es", "botorch-mf-mes", "botorch-mf-kg")
FRACTIONS = (0.25, 0.5, 0.75, 1.0)


# --------------------------------------------------------------------------------------- settings
def peer_settings(args: argparse.Namespace) -> dict:
    """The constructor options of each peer (recorded in the JSON and in RESULTS.md)."""
    return {
        "emukit-miso-es": {
            "num_representer_points": args.representer_points,
            "num_samples": 100,
            "n_optimization_restarts": args.emukit_restarts,
            "num_anchor_samples": args.emukit_anchors,
        },
        "botorch-mf-mes": {"n_candidates": 1000, "num_restarts": args.mes_restarts, "raw_samples": args.mes_raw},
        "botorch-mf-kg": {
            "num_fantasies": args.kg_fantasies,
            "num_restarts": args.kg_restarts,
            "raw_samples": args.kg_raw,
            "maxiter": args.kg_maxiter,
        },
    }


def make_peer(name: str, settings: dict):
    if name == "emukit-miso-es":
        from benchmarks.peers.emukit_miso import EmukitMisoES

        return EmukitMisoES(**settings[name])
    from benchmarks.peers.botorch_mf import BotorchMFKG, BotorchMFMES

    if name == "botorch-mf-mes":
        return BotorchMFMES(**settings[name])
    if name == "botorch-mf-kg":
        return BotorchMFKG(**settings[name])
    raise ValueError(f"unknown peer {name!r}; choose from {', '.join(PEER_METHODS)}")


def limit_threads(n: int) -> None:
    """The same number of BLAS / torch threads for every method (the machine is shared)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(n)
    try:
        import torch

        torch.set_num_threads(n)
    except ImportError:
        pass


# --------------------------------------------------------------------------------------- one task
def agnostic_spec(bounds, values: list[float]):
    """The model of the methods ``*-fit``: mfgait's default, which knows only the run's data, as the peers do.

    The problem's offline-fitted hyperparameters are not used: ``ModelSpec()`` refits ARD lengthscales, signal
    stds and noises by MAP at every proposal around a prior scaled by the data seen so far
    (:mod:`mfgait.bo.hyperfit`; RQ kernel). ``bounds`` and ``values`` (the initial design) are not needed any
    more: the library scales the prior itself.
    """
    from mfgait.bo import ModelSpec

    return ModelSpec()


class _WithModel:
    """``problem`` with another ``model`` attribute (everything else delegated)."""

    def __init__(self, problem, model):
        self._problem, self.model = problem, model

    def __call__(self, x, source):
        return self._problem(x, source)

    def __getattr__(self, name):
        return getattr(self._problem, name)


def _mfgait_run(problem, method: str, seed: int, budget: float, workdir: Path, init_real: int, init_sim: int,
                label: str) -> dict:
    from mfgait.bench.runner import SIM_METHODS, initial_design, run_one
    from mfgait.study import Study

    path = workdir / f"{label}-{method}-seed{seed}.db"
    base = method.removesuffix("-fit")
    if base != method:  # the same design run_one evaluates, so the prior centre uses no extra evaluation
        design = initial_design(problem, seed, init_real, init_sim if base in SIM_METHODS else 0)
        problem = _WithModel(problem, agnostic_spec(problem.bounds, [problem(x, s) for x, s in design]))
    run = run_one(problem, base, seed, budget, path, init_real, init_sim, None, None, label=label)
    run["method"] = method
    study = Study.load(path)
    try:
        props = [t.info for t in study.trials if t.info.get("origin") == "proposed"]
    finally:
        study.close()
    run["proposal_seconds"] = [float(i["seconds_propose"]) for i in props if i.get("seconds_propose") is not None]
    run["recommend_seconds"] = [float(i["seconds_recommend"]) for i in props if i.get("seconds_recommend") is not None]
    for suffix in ("", "-wal", "-shm"):
        Path(str(path) + suffix).unlink(missing_ok=True)
    return run


def run_task(problem_name: str, seed: int, methods: list[str], budget: float, init_real: int, init_sim: int,
             settings: dict, threads: int, workdir: str) -> list[dict]:
    """All ``methods`` on one (problem, seed); returns their runs (mfgait's run shape plus timings)."""
    limit_threads(threads)
    from benchmarks.peers.loop import run_peer

    from mfgait.bench import load_problem
    from mfgait.bench.runner import SIM_METHODS, initial_design

    problem = load_problem(problem_name)
    wd = Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    runs = []
    for m in methods:
        t0 = time.perf_counter()
        try:
            if m in MFGAIT_METHODS:
                run = _mfgait_run(problem, m, seed, budget, wd, init_real, init_sim, problem_name.replace("@", "_"))
                run["uses_sim"] = m.removesuffix("-fit") in SIM_METHODS
            else:
                design = initial_design(problem, seed, init_real, init_sim)
                run = run_peer(problem, make_peer(m, settings), seed, budget, design)
                run["uses_sim"] = True
                run["settings"] = settings[m]
        except Exception as exc:  # a crash of one method is a result to report, not a reason to stop the others
            run = {"trace": [], "error": f"{type(exc).__name__}: {exc}",
                   "traceback": traceback.format_exc(limit=-6)}
            print(f"  {problem_name} {m} seed {seed}: FAILED {run['error']}", file=sys.stderr, flush=True)
        run.update(problem=problem_name, method=m, seed=int(seed), wall_seconds=time.perf_counter() - t0)
        run.pop("db", None)
        last = run["trace"][-1] if run["trace"] else {}
        print(f"  {problem_name} {m} seed {seed}: cost {last.get('cost', 0):g}, {last.get('n_real', 0)} real, "
              f"regret {last.get('regret')!s:.8}, {run['wall_seconds']:.0f} s", file=sys.stderr, flush=True)
        runs.append(run)
    return runs


# --------------------------------------------------------------------------------------- speed row
def speed_row(methods: list[str], settings: dict, d: int, n: int, repeats: int, threads: int) -> list[dict]:
    """Seconds per proposal at ``n`` observations in ``d`` dimensions, the same history for every method.

    The history is that of ``mfgait bench --speed`` (``mfgait.bench.speed``): ``n`` uniform points from
    ``default_rng([0, d, n])``, sources alternating sim/real, values of its ``smooth_function``, costs sim 1
    and real 3. mfgait: ``propose`` then ``recommend`` with the speed benchmark's model (RQ, lengthscales
    0.25, std_sim 1, std_err 0.5, noises 0.01 / 0.05; 50 representer points by default); peers: their
    ``propose`` (hyperparameter fit + acquisition) whose recommendation part is timed separately. Each
    call is timed in wall and CPU seconds (CPU time is less disturbed by other users of the machine).
    """
    import numpy as np

    limit_threads(threads)
    from benchmarks.peers.common import Stopwatch

    from mfgait.bench.speed import smooth_function
    from mfgait.bo import ModelSpec, propose, recommend

    rng0 = np.random.default_rng([0, d, n])
    X = rng0.random((n, d))
    src = ["real" if i % 2 else "sim" for i in range(n)]
    delta = np.array([1 if s == "real" else 0 for s in src])
    y = np.array([float(smooth_function(X[i], s)[0]) for i, s in enumerate(src)])
    bounds = np.array([[0.0, 1.0]] * d)
    costs = {"sim": 1.0, "real": 3.0}
    rows = []
    for m in methods:
        tot, cpu, prop, fit, acq, rec = [], [], [], [], [], []
        if m in MFGAIT_METHODS:
            spec = ModelSpec(kernel="rq", lengthscales=[0.25] * d, alpha=0.25, std_sim=1.0, std_err=0.5,
                             noise_sim=0.01, noise_real=0.05, fit=False)
            base = m.removesuffix("-fit")
            if base != m:  # MAP fit inside propose (timed), from the data's prior centre as in the runs
                spec = agnostic_spec(bounds, y)
            for k in range(repeats):
                with Stopwatch() as sp:
                    p = propose(base, bounds, costs, spec, X, delta, y, np.random.default_rng([0, n, k]))
                used = ModelSpec.from_dict(p.info["fitted_spec"]) if "fitted_spec" in p.info else spec
                with Stopwatch() as sr:  # as Study.ask: the recommendation reuses the proposal's fit
                    recommend(bounds, used, X, delta, y, np.random.default_rng([0, n, k, 1]))
                if "fit" in p.info.get("timing", {}):
                    fit.append(p.info["timing"]["fit"])
                tot.append(sp.wall + sr.wall)
                cpu.append(sp.cpu + sr.cpu)
                prop.append(sp.wall)
                rec.append(sr.wall)
        else:
            peer = make_peer(m, settings)
            for k in range(repeats):
                p = peer.propose(bounds, costs, X, delta, y, seed=k)
                tot.append(p.info["seconds"] + p.info["rec_s"])
                cpu.append(p.info["cpu_s"] + p.info.get("rec_cpu_s", 0.0))
                prop.append(p.info["seconds"])
                fit.append(p.info["fit_s"])
                acq.append(p.info["acq_s"])
                rec.append(p.info["rec_s"])

        def med(v: list[float]) -> float | None:
            return float(np.median(v)) if v else None

        rows.append({"method": m, "d": d, "n": n, "repeats": repeats, "median_seconds": med(tot),
                     "median_cpu_seconds": med(cpu), "median_propose_seconds": med(prop),
                     "median_fit_seconds": med(fit), "median_acq_seconds": med(acq),
                     "median_recommend_seconds": med(rec), "seconds": tot})
        print(f"  speed {m} d={d} n={n}: {rows[-1]['median_seconds']:.2f} s", file=sys.stderr, flush=True)
    return rows


# --------------------------------------------------------------------------------------- hardware
def hardware() -> dict:
    def sh(cmd: str) -> str:
        try:
            return subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    versions = {}
    for mod in ("numpy", "scipy", "torch", "botorch", "gpytorch", "GPy", "emukit", "mfgait"):
        try:
            versions[mod] = __import__(mod).__version__
        except (ImportError, AttributeError):
            versions[mod] = None
    return {"nproc": sh("nproc"), "lscpu_head": sh("lscpu | head"), "python": platform.python_version(),
            "loadavg": sh("cat /proc/loadavg"), "versions": versions}


# --------------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m benchmarks.peers.compare", description=__doc__.split("\n\n")[0])
    p.add_argument("--problems", default="forrester,currin,park,branin,hartmann3,gp-prior-1d,gp-prior-2d",
                   help="comma-separated built-in problems (mfgait.bench names)")
    p.add_argument("--methods", default=",".join(DEFAULT_METHODS),
                   help=f"comma-separated; mfgait: {', '.join(MFGAIT_METHODS)}; peers: {', '.join(PEER_METHODS)}")
    p.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    p.add_argument("--plot", type=Path, default=None, metavar="P.png",
                   help="write the sample-efficiency figure (median regret vs cumulative cost, quartile bands, one "
                        "line per method, a panel per problem); with --report-only --no-results: of --out's runs")
    p.add_argument("--seed-list", default="", help="comma-separated seeds instead of 0..N-1 (spot checks)")
    p.add_argument("--budget", type=float, default=20.0, help="total cost budget per run (default 20)")
    p.add_argument("--budget-for", action="append", default=[], metavar="PROBLEM=C",
                   help="a different budget for one problem (repeatable)")
    p.add_argument("--init-real", type=int, default=2, help="initial real points (default 2, as mfgait bench)")
    p.add_argument("--init-sim", type=int, default=2, help="initial sim points for sim-using methods (default 2)")
    p.add_argument("--representer-points", type=int, default=50, help="emukit MISO-ES representer points (50)")
    p.add_argument("--emukit-restarts", type=int, default=5, help="GPy hyperparameter restarts (tutorial: 5)")
    p.add_argument("--emukit-anchors", type=int, default=100,
                   help="emukit random anchors per source in the runs (default 100; emukit's own default and the "
                        "speed row: 1000)")
    p.add_argument("--mes-restarts", type=int, default=10)
    p.add_argument("--mes-raw", type=int, default=512)
    # KG sized for a 2-core machine (BoTorch's tutorial: 128 fantasies); the file records what ran
    p.add_argument("--kg-fantasies", type=int, default=16)
    p.add_argument("--kg-restarts", type=int, default=2)
    p.add_argument("--kg-raw", type=int, default=64)
    p.add_argument("--kg-maxiter", type=int, default=100)
    p.add_argument("--threads", type=int, default=1, help="BLAS/torch threads per process (default 1)")
    p.add_argument("--jobs", type=int, default=2, help="(problem, seed) tasks in parallel (default 2)")
    p.add_argument("--out", type=Path, default=Path("benchmarks/out/peers.json"))
    p.add_argument("--results", type=Path, default=Path("benchmarks/RESULTS.md"),
                   help="file whose peer section is rewritten (default benchmarks/RESULTS.md)")
    p.add_argument("--no-results", action="store_true", help="do not touch the results file")
    p.add_argument("--resume", action="store_true", help="keep the runs already in --out and add the missing ones")
    p.add_argument("--speed", action="store_true", help="also time one proposal at n=150 in 4-D for every method")
    p.add_argument("--speed-methods", default="mfes,mfes-fit,emukit-miso-es,botorch-mf-mes,botorch-mf-kg")
    p.add_argument("--speed-repeats", type=int, default=3)
    p.add_argument("--speed-kg-repeats", type=int, default=1)
    p.add_argument("--speed-only", action="store_true", help="only the speed row (added to --out with --resume)")
    p.add_argument("--report-only", action="store_true", help="only rewrite the results section from --out")
    p.add_argument("--merge", nargs="*", default=[], metavar="JSON",
                   help="with --report-only: fold the runs of these JSON files into --out first")
    p.add_argument("--workdir", type=Path, default=None, help="study databases of mfgait's runs (default /tmp)")
    return p


def merge(a: dict, b: dict) -> dict:
    """``a`` with the runs, speed rows and settings of ``b`` folded in (``b`` wins on the same run)."""
    out = dict(a)
    key = lambda r: (r["problem"], r["method"], r["seed"])  # noqa: E731
    runs = {key(r): r for r in a.get("runs", [])}
    for r in b.get("runs", []):
        if not r.get("error") or key(r) not in runs:
            runs[key(r)] = r
    out["runs"] = list(runs.values())
    out["commands"] = list(dict.fromkeys(a.get("commands", []) + b.get("commands", [])))
    for k in ("problems", "methods"):
        out[k] = list(dict.fromkeys(a.get(k, []) + b.get(k, [])))
    out["seeds"] = sorted(set(a.get("seeds", [])) | set(b.get("seeds", [])))
    with_runs = {r["problem"] for r in b.get("runs", [])}  # a speed-only file's budgets are not those of runs
    old = a.get("budgets", {})
    out["budgets"] = {**old, **{p: c for p, c in b.get("budgets", {}).items() if p in with_runs or p not in old}}
    run_methods = {r["method"] for r in b.get("runs", [])}
    out["peer_settings"] = {**a.get("peer_settings", {}),
                            **{m: v for m, v in b.get("peer_settings", {}).items()
                               if m in run_methods or m not in a.get("peer_settings", {})}}
    if b.get("speed"):
        have = {r["method"] for r in b["speed"]}
        out["speed"] = [r for r in a.get("speed", []) if r["method"] not in have] + b["speed"]
        out["speed_settings"] = b.get("speed_settings", a.get("speed_settings"))
    for k in ("hardware", "protocol", "mfgait_code", "started", "finished", "hardware_end"):
        if k not in out and k in b:
            out[k] = b[k]
    if b.get("finished", "") > out.get("finished", ""):
        out["finished"] = b["finished"]
    if b.get("started") and b["started"] < out.get("started", "~"):
        out["started"] = b["started"]
    prev = a.get("mfgait_code_all") or ([a["mfgait_code"]] if a.get("mfgait_code") else [])
    if b.get("mfgait_code") and b["mfgait_code"] not in prev:
        out["mfgait_code_all"] = prev + [b["mfgait_code"]]
    return out


def _code_version() -> dict:
    """The git commit of the tree and the files under src/mfgait changed since (the code that ran)."""
    root = Path(__file__).resolve().parents[2]

    def git(*a: str) -> str:
        try:
            return subprocess.run(["git", *a], cwd=root, capture_output=True, text=True, timeout=20).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    changed = [ln for ln in git("status", "--porcelain", "--", "src/mfgait", "benchmarks/peers").splitlines() if ln]
    return {"commit": git("rev-parse", "--short", "HEAD"), "uncommitted": changed}


def _save(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def plot(data: dict, path: Path) -> Path:
    """The sample-efficiency figure of ``mfgait bench --plot`` for every problem of ``data`` (all its methods)."""
    from mfgait.bench.efficiency_plot import plot_efficiency

    budgets = data.get("budgets", {})
    panels = {}
    for prob in data.get("problems", []):
        runs = [r for r in data["runs"] if r["problem"] == prob]
        if runs:
            panels[prob] = (runs, float(budgets.get(prob, data.get("budget", 20.0))))
    return plot_efficiency(panels, path)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from benchmarks.peers.report import write_results

    if args.report_only and args.plot is not None and args.no_results:  # only the figure of a stored run
        plot(json.loads(args.out.read_text()), args.plot)
        return 0
    if args.report_only:
        data = json.loads(args.out.read_text()) if args.out.exists() else {"runs": []}
        for other in args.merge:
            data = merge(data, json.loads(Path(other).read_text()))
        if args.merge:
            cmd = "python -m benchmarks.peers.compare " + " ".join(argv if argv is not None else sys.argv[1:])
            data["commands"] = [*data.get("commands", []), cmd]
            _save(args.out, data)
        write_results(data, args.results)
        print(f"rewrote the peer section of {args.results}", file=sys.stderr)
        return 0

    problems = [s for s in args.problems.split(",") if s]
    methods = [s for s in args.methods.split(",") if s]
    for m in methods:
        if m not in MFGAIT_METHODS + PEER_METHODS:
            print(f"compare: error: unknown method {m!r}", file=sys.stderr)
            return 2
    budgets = {p: args.budget for p in problems}
    for item in args.budget_for:
        name, _, val = item.partition("=")
        budgets[name] = float(val)
    settings = peer_settings(args)
    try:
        seeds = [int(v) for v in args.seed_list.split(",") if v.strip()] or list(range(args.seeds))
    except ValueError:
        print(f"compare: error: --seed-list {args.seed_list!r} is not a comma-separated list of integers",
              file=sys.stderr)
        return 2
    workdir = str(args.workdir or Path("/tmp") / f"mfgait-peers-{os.getpid()}")

    data = {"runs": []}
    if args.resume and args.out.exists():
        data = json.loads(args.out.read_text())
        # crashed runs of this command's problems and methods are tried again; other crash records stay
        data["runs"] = [r for r in data["runs"]
                        if not (r.get("error") and r["problem"] in problems and r["method"] in methods)]
    commands = data.get("commands", [])
    commands.append("python -m benchmarks.peers.compare " + " ".join(argv if argv is not None else sys.argv[1:]))
    data.update({
        "commands": commands,
        "started": data.get("started") or time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "hardware": hardware(),
        "protocol": {"init_real": args.init_real, "init_sim": args.init_sim, "fractions": list(FRACTIONS),
                     "threads": args.threads, "jobs": args.jobs},
        "budgets": {**data.get("budgets", {}), **budgets},
        "problems": list(dict.fromkeys(data.get("problems", []) + problems)),
        "methods": list(dict.fromkeys(data.get("methods", []) + methods)),
        "seeds": sorted(set(data.get("seeds", [])) | set(seeds)),
        "peer_settings": settings,
    })
    done = {(r["problem"], r["method"], r["seed"]) for r in data["runs"]}
    tasks = []
    for prob in problems:  # problem-major: an interrupted run has complete problems
        for seed in seeds:
            todo = [m for m in methods if (prob, m, seed) not in done]
            if todo:
                tasks.append((prob, seed, todo))

    def collect(runs: list[dict]) -> None:
        data["runs"].extend(runs)
        data["finished"] = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime())
        _save(args.out, data)

    if args.speed_only:
        tasks = []
    print(f"compare: {len(tasks)} (problem, seed) tasks, methods {methods}", file=sys.stderr, flush=True)
    import mfgait.bench.runner  # noqa: F401  (loaded before the workers fork: one version of the code for all)
    import mfgait.bo  # noqa: F401

    data["mfgait_code"] = _code_version()
    if args.jobs <= 1:
        for prob, seed, todo in tasks:
            collect(run_task(prob, seed, todo, budgets[prob], args.init_real, args.init_sim, settings,
                             args.threads, workdir))
    else:
        with ProcessPoolExecutor(max_workers=args.jobs) as ex:
            futs = [ex.submit(run_task, prob, seed, todo, budgets[prob], args.init_real, args.init_sim, settings,
                              args.threads, workdir) for prob, seed, todo in tasks]
            for f in as_completed(futs):
                collect(f.result())

    if args.speed or args.speed_only:
        smethods = [s for s in args.speed_methods.split(",") if s]
        ssettings = {**settings, "emukit-miso-es": {**settings["emukit-miso-es"], "num_anchor_samples": 1000}}
        data["speed_settings"] = ssettings
        data["speed"] = []
        for m in smethods:  # emukit at its default 1000 anchors here; KG, the slowest, timed fewer times
            reps = args.speed_kg_repeats if m == "botorch-mf-kg" else args.speed_repeats
            data["speed"] += speed_row([m], ssettings, 4, 150, reps, args.threads)
            _save(args.out, data)
        _save(args.out, data)
    data["hardware_end"] = {"loadavg": hardware()["loadavg"]}
    _save(args.out, data)
    if args.plot is not None:
        plot(data, args.plot)
    if not args.no_results:
        write_results(data, args.results)
        print(f"rewrote the peer section of {args.results}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
