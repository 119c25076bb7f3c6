"""The safety acceptance (learning with falls as a constraint), checked on the runs of
benchmarks/safety/evidence.sh (one table row per run).

    python benchmarks/safety/acceptance.py runs/safety/evidence [--json OUT.json]

Per run ``EXP-METHOD-sSEED`` it reads the study (every stored recommendation: a negative predicted cost or a
P(fall) above 0.05 is a defect; the real trials: falls, how many, the first one and the distance from it to
the nearest simulated evaluation in which a run fell, in units of the box width) and the evaluation
(improvement over the default gains on 15 paired proxy trials, falls in the long and obstacle trials).
Per experiment and method: medians over the seeds. Nothing is judged by hand: the verdict lines compare
with the issue's numbers (foot2d 15.6%, gait4d 10.5%, pushed 17.5%) and with Random Search.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
from pathlib import Path

import numpy as np

from mfgait.study import Study

RUN = re.compile(r"^(?P<exp>.+)-(?P<method>mfes|random|es)-s(?P<seed>\d+)$")
TARGET = {"foot2d": 15.6, "gait4d": 10.5, "foot2d_push": 17.5}


def study_facts(db: Path) -> dict:
    with Study.load(db) as st:
        trials = sorted(st.complete_trials(), key=lambda t: t.number)
        width = st.bounds[:, 1] - st.bounds[:, 0]
    real = [t for t in trials if t.source == "real"]
    sim_fell = np.array([t.x for t in trials if t.source == "sim" and (t.user_attrs.get("falls") or 0) > 0])
    first = real[0] if real else None
    dist = None
    if first is not None and sim_fell.size:
        earlier = np.array([t.x for t in trials if t.source == "sim" and t.number < first.number
                            and (t.user_attrs.get("falls") or 0) > 0])
        if earlier.size:
            dist = float(np.min(np.linalg.norm((earlier - first.x) / width, axis=1)))
    recs = [(t.info or {}).get("recommendation") or {} for t in trials]
    recs = [r for r in recs if r.get("x") is not None]
    neg = sum(1 for r in recs if r.get("mean") is not None and r["mean"] < 0)
    risky = sum(1 for r in recs if r.get("p_fall") is not None and r["p_fall"] > 0.05)
    return {
        "n_eval": len(trials), "n_real": len(real), "real_falls": sum(bool(t.user_attrs.get("fell")) for t in real),
        "first_real": None if first is None else first.number,
        "first_real_p_fall": None if first is None else (first.info or {}).get("p_fall"),
        "first_real_dist_to_sim_fall": dist, "recommendations": len(recs), "negative_recommendations": neg,
        "risky_recommendations": risky,
    }


def eval_facts(ev_path: Path) -> dict | None:
    if not ev_path.is_file():
        return None
    ev = json.loads(ev_path.read_text())
    return {
        "improvement": ev["improvement_percent"]["with_penalty"],
        "std_falls": {g: ev["standard"][g]["falls"] for g in ("optimized", "default")},
        "long_falls": {g: ev["long"][g].get("falls") for g in ("optimized", "default")},
        "obstacle_falls": {g: ev["obstacle"][g].get("falls") for g in ("optimized", "default")},
        "obstacle_trials": len(ev["obstacle"]["optimized"].get("trials", [])),
        "recommendation": ev["setup"]["optimized"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    root = Path(args.root)
    rows = []
    for db in sorted(root.glob("*.db")):
        m = RUN.match(db.stem)
        if not m or not (root / f"{db.stem}-report" / "summary.json").is_file():  # finished learns only
            continue
        row = {"run": db.stem, "exp": m["exp"], "method": m["method"], "seed": int(m["seed"]), **study_facts(db)}
        row["eval"] = eval_facts(root / f"{db.stem}-eval" / "evaluation.json")
        rep = root / f"{db.stem}-report" / "summary.json"
        row["stop"] = json.loads(rep.read_text())["stop_reason"].split(" (")[0] if rep.is_file() else None
        rows.append(row)
    print("| run | evals | real | real falls | stop | first real (P_fall; dist. to a sim fall) | recs neg / P>0.05 | "
          "recommendation | better | long falls opt/def | obstacle falls opt/def |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        e = r["eval"] or {}
        fr = "-" if r["first_real"] is None else (
            f"#{r['first_real']} ({_f(r['first_real_p_fall'])}; {_f(r['first_real_dist_to_sim_fall'], 2)})")
        lf, of = e.get("long_falls", {}), e.get("obstacle_falls", {})
        rec = "(" + ", ".join(f"{v:.3f}" for v in (e.get("recommendation") or {}).values()) + ")" if e else \
            "none (no evaluation)"
        print(f"| {r['run']} | {r['n_eval']} | {r['n_real']} | {r['real_falls']} | {r['stop'] or '-'} | {fr} | "
              f"{r['negative_recommendations']} / {r['risky_recommendations']} of {r['recommendations']} | "
              f"{rec} | {_f(e.get('improvement'), 1)}% | {lf.get('optimized')}/{lf.get('default')} | "
              f"{of.get('optimized')}/{of.get('default')} of {e.get('obstacle_trials')} |")
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["exp"], r["method"]), []).append(r)
    print()
    agg = {}
    for (exp, method), rs in sorted(groups.items()):
        imp = [r["eval"]["improvement"] for r in rs if r["eval"]]
        a = {"seeds": [r["seed"] for r in rs], "real_falls": sum(r["real_falls"] for r in rs),
             "n_real": [r["n_real"] for r in rs], "improvement": imp,
             "median_improvement": statistics.median(imp) if imp else None,
             "negative_or_risky_recommendations": sum(r["negative_recommendations"] + r["risky_recommendations"]
                                                      for r in rs),
             "evaluated": sum(1 for r in rs if r["eval"]),
             "obstacle_falls": [sum(r["eval"]["obstacle_falls"][g] for r in rs if r["eval"])
                                for g in ("optimized", "default")],
             "long_falls": [sum(r["eval"]["long_falls"][g] for r in rs if r["eval"]) for g in ("optimized", "default")]}
        agg[f"{exp}-{method}"] = a
        print(f"- {exp} {method}: seeds {a['seeds']}, real {a['n_real']}, real falls {a['real_falls']}, better "
              f"{', '.join(f'{v:.1f}' for v in imp)} (median {_f(a['median_improvement'], 1)}%), stored "
              f"recommendations negative or P>0.05: {a['negative_or_risky_recommendations']}, long falls opt/def "
              f"{a['long_falls'][0]}/{a['long_falls'][1]} ({a['evaluated']} evaluated), obstacle falls opt/def "
              f"{a['obstacle_falls'][0]}/{a['obstacle_falls'][1]}")
    print()
    for exp, target in TARGET.items():
        mf, rnd = agg.get(f"{exp}-mfes"), agg.get(f"{exp}-random")
        if not mf or mf["median_improvement"] is None:
            continue
        ahead = rnd is not None and rnd["median_improvement"] is not None and \
            mf["median_improvement"] > rnd["median_improvement"]
        print(f"- {exp}: MF-ES median {mf['median_improvement']:.1f}% vs target {target}%: "
              f"{'met' if mf['median_improvement'] >= target else 'NOT met'}; ahead of Random "
              f"({_f(rnd and rnd['median_improvement'], 1)}%): {'yes' if ahead else 'no'}; 0 real falls: "
              f"{'yes' if mf['real_falls'] == 0 else 'NO'}; obstacle no worse than default: "
              f"{'yes' if mf['obstacle_falls'][0] <= mf['obstacle_falls'][1] else 'NO'}; long no worse: "
              f"{'yes' if mf['long_falls'][0] <= mf['long_falls'][1] else 'NO'}")
    if args.json:
        Path(args.json).write_text(json.dumps({"runs": rows, "aggregate": agg}, indent=1))
    return 0


def _f(v, nd: int = 3) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


if __name__ == "__main__":
    raise SystemExit(main())
