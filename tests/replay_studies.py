"""Record small fixed studies through the public commands, for the replay test (tests/test_replay.py).

Three deterministic runs, each through the command a user types:

- ``mfgait learn examples/foot2d.toml`` for 12 evaluations (u_real lowered to 2 and the fall constraint
  opened, so that both sources are chosen within 12 evaluations);
- ``mfgait learn examples/gait4d.toml`` for 6 evaluations (simulations: the 4-D fit and fall model);
- ``mfgait bench --problem forrester --methods mfes,es,ei,random --seeds 1 --budget 15``.

Every trial's number, state, source, origin, params, value, proposal ``info`` and ``user_attrs`` is kept,
without the wall-clock timings and paths (they differ between runs), and the benchmark's traces without
their seconds. Floats are kept as JSON numbers (Python's shortest round-trip repr), so comparing the loaded
records compares every float bit for bit.

Bit-for-bit equality holds on one machine only (BLAS kernels, CPU instruction sets), so the record carries
a fingerprint of the machine (CPU model, library versions, the BLAS threadpoolctl reports); the test skips on
another machine.

    python tests/replay_studies.py --write      # regenerate tests/data/replay_golden.json
    python tests/replay_studies.py --out P.json # record into P.json (what the test does)
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import platform
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "data" / "replay_golden.json"
REGENERATE = "python tests/replay_studies.py --write"

#: ``mfgait learn`` runs: name -> (config, --set overrides)
LEARN_RUNS: dict[str, tuple[str, list[str]]] = {
    "foot2d": ("examples/foot2d.toml", ["stop.max_iter=12", "stop.max_real=12", "sources.real=2.0",
                                        "safety.p_fall_real=1.0", "sim.trials=2"]),
    "gait4d": ("examples/gait4d.toml", ["stop.max_iter=6", "stop.max_real=6", "sim.trials=1"]),
}
BENCH_ARGS = ["--problem", "forrester", "--methods", "mfes,es,ei,random", "--seeds", "1", "--budget", "15"]

#: keys whose values are wall-clock times or machine paths, dropped at any depth
_VOLATILE = {"timing", "seconds", "seconds_propose", "seconds_recommend", "realtime_factor", "log_path",
             "median_ask_seconds", "db"}


def fingerprint() -> dict[str, Any]:
    """What bit-for-bit equality depends on: CPU, Python, numpy, scipy, mujoco and the BLAS in use.

    Only the BLAS libraries count: an OpenMP runtime that another test of the same process happened to load
    (scikit-learn) changes no result here and must not make the replay skip.
    """
    import mujoco
    import numpy as np
    import scipy
    import scipy.linalg
    from threadpoolctl import threadpool_info

    scipy.linalg.cho_factor(np.eye(3))  # load the BLAS/LAPACK libraries before asking threadpoolctl
    cpu = platform.processor() or ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    blas = sorted(
        ({k: str(p.get(k)) for k in ("user_api", "internal_api", "version", "architecture", "num_threads")}
         for p in threadpool_info() if p.get("user_api") == "blas"),
        key=lambda p: json.dumps(p, sort_keys=True),
    )
    return {"cpu": cpu, "machine": platform.machine(), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "mujoco": mujoco.__version__, "blas": blas}


def _clean(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items() if k not in _VOLATILE}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    return obj


def _trials(db: Path) -> list[dict]:
    from mfgait.study import Study

    with Study.load(db) as study:
        return [_clean({"number": t.number, "state": t.state, "source": t.source, "origin": t.origin,
                        "params": t.params, "value": t.value, "raw": t.raw, "reason": t.reason,
                        "info": t.info, "user_attrs": t.user_attrs}) for t in study.trials]


def _cli(argv: list[str]) -> None:
    from mfgait.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        rc = main(argv)
    if rc != 0:
        raise RuntimeError(f"mfgait {' '.join(argv)} exited {rc}:\n{out.getvalue()[-3000:]}")


def record() -> dict[str, Any]:
    """Run the fixed studies in a temporary directory and return their record."""
    runs: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="mfgait-replay-") as tmp:
        work = Path(tmp)
        for name, (config, sets) in LEARN_RUNS.items():
            db = work / f"{name}.db"
            argv = ["learn", str(ROOT / config), "--study", str(db), "--workers", "1", "--no-calibration"]
            for s in sets:
                argv += ["--set", s]
            _cli(argv)
            runs[name] = _trials(db)
        bench_dir, bench_json = work / "bench", work / "bench.json"
        _cli(["bench", *BENCH_ARGS, "--workdir", str(bench_dir), "--json", str(bench_json), "--quiet"])
        result = json.loads(bench_json.read_text())
        runs["bench"] = {
            "traces": [_clean({k: r[k] for k in ("method", "seed", "stop_reason", "error", "trace")})
                       for r in result["runs"]],
            "studies": {db.stem: _trials(db) for db in sorted(bench_dir.glob("*.db"))},
        }
    return {"regenerate": REGENERATE, "learn_runs": {k: [c, s] for k, (c, s) in LEARN_RUNS.items()},
            "bench_args": BENCH_ARGS, "fingerprint": fingerprint(), "runs": runs}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", action="store_true", help=f"regenerate {GOLDEN.relative_to(ROOT)}")
    g.add_argument("--out", type=Path, help="write the record here")
    args = p.parse_args(argv)
    path = GOLDEN if args.write else args.out
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record(), indent=1, allow_nan=True) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
