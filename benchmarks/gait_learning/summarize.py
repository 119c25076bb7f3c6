"""Collect the gait-learning runs (benchmarks/gait_learning/run.sh) into runs/gait_learning/summary.json and
print Markdown tables.

    python benchmarks/gait_learning/summarize.py [RUNS_DIR]

Per run (``EXP-METHOD-sSEED``) it reads the report's summary.json (counts, falls, stop, KLD), the evaluation's
evaluation.json (15 paired trials against the default gains) and the wall times (``.time``, else the learn
log's "this run: ... in X s" line). Per experiment and method it gives the median and mean over seeds.
"""

from __future__ import annotations

import json
import re
import statistics
import sys
from pathlib import Path

RUN = re.compile(r"^(?P<exp>.+)-(?P<method>mfes|random|es)-s(?P<seed>\d+)$")


def _load(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.is_file() else None


def collect(root: Path) -> list[dict]:
    runs = []
    for rep in sorted(root.glob("*-report/summary.json")):
        tag = rep.parent.name.removesuffix("-report")
        m = RUN.match(tag)
        if not m:
            continue
        s = _load(rep)
        ev = _load(root / f"{tag}-eval" / "evaluation.json")
        times = _load(root / f"{tag}.time") or {}
        log = root / f"{tag}.learn.log"
        this_run = None
        if log.is_file():
            hit = re.search(r"this run: (\d+) evaluations in ([0-9.]+) s", log.read_text())
            if hit:
                this_run = {"evaluations": int(hit.group(1)), "seconds": float(hit.group(2))}
        row = {
            "run": tag, "exp": m["exp"], "method": m["method"], "seed": int(m["seed"]),
            "n_sim": s["complete_per_source"].get("sim", 0), "n_real": s["complete_per_source"].get("real", 0),
            "n_trials": s["n_trials"], "real_falls": s["real_falls"], "sim_falls": s["sim_falls"],
            "stop_reason": s["stop_reason"], "kld": s["kld"], "recommendation": (s["recommendation"] or {}).get("x"),
            "predicted": [(s["recommendation"] or {}).get("mean"), (s["recommendation"] or {}).get("std")],
            "best_real": s["best_real"], "learn_wall_s": times.get("learn_wall_s"),
            "evaluate_wall_s": times.get("evaluate_wall_s"), "learn_log_this_run": this_run,
        }
        if ev is not None:
            st = ev["standard"]
            row["eval"] = {
                "world": ev["setup"]["world"], "trials": ev["setup"]["trials"],
                "optimized": ev["setup"]["optimized"], "default": ev["setup"]["default"],
                "opt_mean_cost": st["optimized"]["mean_cost"], "opt_std_cost": st["optimized"]["std_cost"],
                "def_mean_cost": st["default"]["mean_cost"], "def_std_cost": st["default"]["std_cost"],
                "opt_mean_integral": st["optimized"]["mean_integral"],
                "def_mean_integral": st["default"]["mean_integral"],
                "opt_falls": st["optimized"]["falls"], "def_falls": st["default"]["falls"],
                "improvement_with_penalty": ev["improvement_percent"]["with_penalty"],
                "improvement_without_penalty": ev["improvement_percent"]["without_penalty"],
                "long_falls": {k: v.get("falls") for k, v in ev["long"].items()},
                "obstacle_falls": {k: v.get("falls") for k, v in ev["obstacle"].items()},
            }
        runs.append(row)
    return runs


def aggregate(runs: list[dict]) -> dict:
    groups: dict[str, list[dict]] = {}
    for r in runs:
        groups.setdefault(f"{r['exp']}-{r['method']}", []).append(r)
    out = {}
    for key, rs in groups.items():
        ev = [r["eval"] for r in rs if "eval" in r]
        agg = {"seeds": [r["seed"] for r in rs], "real_falls_total": sum(r["real_falls"] for r in rs),
               "n_real": [r["n_real"] for r in rs], "n_trials": [r["n_trials"] for r in rs]}
        for field in ("opt_mean_cost", "improvement_with_penalty", "improvement_without_penalty"):
            vals = [e[field] for e in ev]
            if vals:
                agg[field] = {"median": statistics.median(vals), "mean": statistics.fmean(vals), "values": vals}
        out[key] = agg
    return out


def main(argv: list[str]) -> int:
    root = Path(argv[1] if len(argv) > 1 else "runs/gait_learning")
    runs = collect(root)
    summary = {"runs": runs, "aggregate": aggregate(runs)}
    (root / "summary.json").write_text(json.dumps(summary, indent=1))
    print("| run | sim | real | proxy falls | stop | recommendation | optimized cost | default cost | "
          "better (pen.) | better (no pen.) | learn wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in runs:
        e = r.get("eval")
        rec = ", ".join(f"{v:.3f}" for v in r["recommendation"]) if r["recommendation"] else "none"
        wall = r["learn_wall_s"] or (r["learn_log_this_run"] or {}).get("seconds")
        cells = [r["run"], r["n_sim"], r["n_real"], r["real_falls"], r["stop_reason"], f"[{rec}]"]
        if e:
            cells += [f"{e['opt_mean_cost']:.4f} +- {e['opt_std_cost']:.4f}",
                      f"{e['def_mean_cost']:.4f} +- {e['def_std_cost']:.4f}",
                      f"{e['improvement_with_penalty']:.1f}%", f"{e['improvement_without_penalty']:.1f}%"]
        else:
            cells += ["-"] * 4
        cells.append(wall)
        print("| " + " | ".join(str(c) for c in cells) + " |")
    print()
    for key, agg in summary["aggregate"].items():
        print(key, json.dumps(agg))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
