"""MF-ES with the thesis's coupling against the fitted one, real-only ES, and ES's "harm floor", side by side.

    python benchmarks/multifidelity/coupling.py --out OUT.json [--problems P,...] [--seeds 10] [--budget 20]
    python benchmarks/multifidelity/acceptance.py OUT.json --mf mfes-fit --es es-fit

Methods (all with the library's default fitted model ``ModelSpec()``, as ``benchmarks.peers.compare``'s
``*-fit`` methods, on the same seeds and initial designs: ``--init-real`` real points for every method, plus
``--init-sim`` simulations for MF-ES, whose cost counts):

- ``mfes-fit``: MF-ES, ``coupling = "shared"`` (the default, (4.20));
- ``mfes-fitted``: MF-ES, ``coupling = "fitted"`` (:mod:`mfgait.bo.sim_coupling`: the simulation's weight rho
  fitted, and the independent model when it predicts the held-out real observations better);
- ``es-fit``: real-only ES at the budget;
- ``es-floor``: real-only ES at the budget minus the cost of MF-ES's initial simulations. An MF-ES that knew
  the simulation to be useless, and so bought none beyond its initial design, could at best do what ES does
  with the rest of the budget: its median final regret is a floor for "do no harm" at this budget and
  design, whatever the method.

The JSON has the shape of ``benchmarks.peers.compare``'s (``runs`` with ``problem``, ``method``, ``seed`` and
the run's ``trace``), so ``acceptance.py`` reads it.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from benchmarks.peers.compare import _WithModel  # noqa: E402

from mfgait.bench import problems  # noqa: E402
from mfgait.bench.runner import run_one  # noqa: E402
from mfgait.bo import ModelSpec  # noqa: E402

BUILT_IN = "forrester,currin,park,branin,hartmann3,gp-prior-1d,gp-prior-2d"
METHODS = ("mfes-fit", "mfes-fitted", "es-fit", "es-floor")


def _one(problem, method: str, seed: int, budget: float, path: Path, init_real: int, init_sim: int) -> dict:
    if method == "mfes-fit":
        return run_one(_WithModel(problem, ModelSpec()), "mfes", seed, budget, path, init_real, init_sim)
    if method == "mfes-fitted":
        return run_one(_WithModel(problem, ModelSpec(coupling="fitted")), "mfes", seed, budget, path, init_real,
                       init_sim)
    if method == "es-fit":
        return run_one(_WithModel(problem, ModelSpec()), "es", seed, budget, path, init_real, 0)
    floor = budget - init_sim * float(problem.costs["sim"])
    return run_one(_WithModel(problem, ModelSpec()), "es", seed, floor, path, init_real, 0)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--problems", default=BUILT_IN)
    p.add_argument("--methods", default=",".join(METHODS))
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--budget", type=float, default=20.0)
    p.add_argument("--init-real", type=int, default=2)
    p.add_argument("--init-sim", type=int, default=2)
    args = p.parse_args(argv)
    methods = [m for m in args.methods.split(",") if m]
    unknown = sorted(set(methods) - set(METHODS))
    if unknown:
        p.error(f"unknown method(s) {', '.join(unknown)}; known: {', '.join(METHODS)}")
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    runs = []
    t0 = time.time()
    with tempfile.TemporaryDirectory(prefix="mfgait-coupling-") as tmp:
        for name in args.problems.split(","):
            prob = problems.load_problem(name)
            for seed in range(args.seeds):
                for m in methods:
                    r = _one(prob, m, seed, args.budget, Path(tmp) / "run.db", args.init_real, args.init_sim)
                    runs.append({"problem": name, "method": m, "seed": seed, "trace": r["trace"],
                                 "error": r.get("error")})
            med = {m: statistics.median(x["trace"][-1]["regret"] for x in runs if x["problem"] == name
                                        and x["method"] == m) for m in methods}
            print(name, " ".join(f"{m} {v:.4g}" for m, v in med.items()), flush=True)
    meta = {"command": " ".join(sys.argv), "commit": commit, "machine": platform.node(),
            "budget": args.budget, "init_real": args.init_real, "init_sim": args.init_sim,
            "seconds": round(time.time() - t0, 1)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"meta": meta, "runs": runs}))
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
