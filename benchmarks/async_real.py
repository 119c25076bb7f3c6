"""Sequential against asynchronous learning when a real trial takes minutes.

foot2d (examples/foot2d.toml, MuJoCo simulation and reality proxy) with a benchmark-only real backend that
sleeps ``--real-seconds`` (default 60, a supervised trial's set-up and reset) before the proxy trial, so
the real trial takes as long as on a robot while the simulation runs as usual. For one seed and mode:

    python benchmarks/async_real.py --mode seq --seed 0      # [real] async = false
    python benchmarks/async_real.py --mode async --seed 0    # [real] async = true

Changes to the example config, the same for both modes: ``[experiment] seed``, ``[stop] eps_kld = "none"``
and ``max_iter = 2000`` (both loops run to ``max_real = 20`` real trials, so "wall clock to the 20th real
trial" exists for both; the asynchronous loop makes many more simulations, which would reach foot2d's
``max_iter = 120`` long before), ``[real] async``. Then ``mfgait evaluate STUDY --world proxy --trials 15``
(evaluation seeds 1000-1014, as in docs/RESULTS.md). Writes ``OUT/foot2d-<mode>-s<seed>.{db,log,json}`` and
the evaluation folder; the JSON holds the wall clock at each real trial (seconds from the study's creation),
the numbers of simulations and the improvement over the default gains.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
import tomllib
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


class SlowProxy:
    """The proxy backend after a sleep of ``seconds``: a real trial that takes minutes (benchmark only)."""

    def __init__(self, inner, seconds: float) -> None:
        self.inner = inner
        self.seconds = seconds
        self.name = inner.name

    def run(self, request):
        time.sleep(self.seconds)
        return self.inner.run(request)

    def close(self) -> None:
        self.inner.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=("seq", "async"), required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--real-seconds", type=float, default=60.0)
    ap.add_argument("--max-real", type=int, default=20)
    ap.add_argument("--config", default=str(ROOT / "examples" / "foot2d.toml"))
    ap.add_argument("--out", default="runs/async_real")
    ap.add_argument("--eval-trials", type=int, default=15)
    args = ap.parse_args(argv)

    from mfgait.experiment.config import parse_config
    from mfgait.experiment.learn import learn
    from mfgait.experiment.study_setup import make_real_backend
    from mfgait.study import Study

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tag = f"{Path(args.config).stem}-{args.mode}-s{args.seed}"
    db = out / f"{tag}.db"
    data = tomllib.loads(Path(args.config).read_text())
    data["experiment"]["seed"] = args.seed
    data.setdefault("stop", {}).update({"eps_kld": "none", "max_iter": 2000, "max_real": args.max_real})
    data.setdefault("real", {})["async"] = args.mode == "async"
    cfg = parse_config(data, out / f"{tag}.toml")
    real = SlowProxy(make_real_backend(cfg, db), args.real_seconds)
    t0 = time.time()
    with open(out / f"{tag}.log", "a") as log:
        summary = learn(cfg, db, out=log, real=real)
    learn_wall = time.time() - t0
    with Study.load(db) as st:
        trials = st.trials
        created = datetime.fromisoformat(st.created)
    reals = [t for t in trials if t.source == "real" and t.state == "complete"]
    at = [(datetime.fromisoformat(t.datetime_complete) - created).total_seconds() for t in reals]
    ev_dir = out / f"{tag}-eval"
    t1 = time.time()
    ev = subprocess.run([sys.executable, "-m", "mfgait.cli", "evaluate", str(db), "--world", "proxy", "--trials",
                         str(args.eval_trials), "--workers", "1", "--out", str(ev_dir)],
                        capture_output=True, text=True)
    (out / f"{tag}.eval.log").write_text(ev.stdout + ev.stderr)
    imp = None
    if ev.returncode == 0:
        imp = json.loads((ev_dir / "evaluation.json").read_text())["improvement_percent"]
    res = {
        "mode": args.mode, "seed": args.seed, "real_seconds": args.real_seconds,
        "n_real": len(reals), "n_sim": sum(t.source == "sim" and t.state == "complete" for t in trials),
        "sims_during_real": summary.extra.get("sims_during_real"),
        "stop_reason": summary.stop_reason,
        "wall_s_at_real_trial": [round(a, 1) for a in at],
        "wall_s_to_last_real": round(at[-1], 1) if at else None,
        "learn_wall_s": round(learn_wall, 1), "evaluate_wall_s": round(time.time() - t1, 1),
        "recommendation": summary.recommendation,
        "improvement_percent": imp, "evaluate_returncode": ev.returncode,
    }
    (out / f"{tag}.json").write_text(json.dumps(res, indent=2))
    print(json.dumps({k: res[k] for k in ("mode", "seed", "n_real", "n_sim", "wall_s_to_last_real",
                                            "improvement_percent")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
