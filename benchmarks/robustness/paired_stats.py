"""Paired statistics of `mfgait evaluate` results: how sure is "better" and "falls more often"?

`mfgait evaluate` runs both gain sets on the same seeds (the same disturbance draws), so its trials come in
pairs. For each evaluation.json (or a directory holding ``*-eval/evaluation.json``) this prints

- the standard trials' improvement over the default gains (mean cost, as `mfgait evaluate` reports it) with
  the paired standard error of the mean difference and a 95 % t interval, in % of the default's mean cost;
- per class of the robustness suite: the falls of both, the discordant pairs (b: only the optimized gains
  fell, c: only the default fell) and the exact one-sided McNemar p-value of "the optimized gains fall more
  often" (P(X >= b), X ~ Bin(b + c, 1/2); McNemar 1947), the test that fits same-seed pairs.

    python benchmarks/robustness/paired_stats.py runs/robustness/learn [more dirs or files]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats


def _files(paths: list[Path]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        if p.is_dir():
            out += sorted(p.glob("*-eval/evaluation.json")) + sorted(p.glob("evaluation.json"))
        else:
            out.append(p)
    return out


def standard_pairs(ev: dict) -> dict:
    """Improvement (%) of the mean standard cost, its paired SE and 95 % interval (% of the default's mean)."""
    opt = np.asarray(ev["standard"]["optimized"]["costs"], dtype=float)
    dft = np.asarray(ev["standard"]["default"]["costs"], dtype=float)
    base = float(dft.mean())
    diff = (dft - opt) / base * 100.0  # positive: the optimized gains are cheaper
    n = diff.size
    se = float(diff.std(ddof=1) / np.sqrt(n)) if n > 1 else float("nan")
    half = float(stats.t.ppf(0.975, n - 1) * se) if n > 1 else float("nan")
    return {"n": n, "better": float(diff.mean()), "se": se, "lo": float(diff.mean()) - half,
            "hi": float(diff.mean()) + half}


def suite_pairs(ev: dict) -> dict[str, dict]:
    """Per suite class: falls of both, discordant pairs and the one-sided exact McNemar p."""
    pairs: dict[str, dict[int, dict[str, bool]]] = {}
    for t in ev.get("trials", []):
        test = str(t.get("test", ""))
        if not test.startswith("suite:"):
            continue
        pairs.setdefault(test[len("suite:"):], {}).setdefault(int(t["seed"]), {})[t["group"]] = bool(t["fell"])
    out = {}
    for cls, by_seed in pairs.items():
        both = [v for v in by_seed.values() if "optimized" in v and "default" in v]
        b = sum(v["optimized"] and not v["default"] for v in both)
        c = sum(v["default"] and not v["optimized"] for v in both)
        p = float(stats.binom.sf(b - 1, b + c, 0.5)) if b + c else 1.0
        out[cls] = {"n": len(both), "opt_falls": sum(v["optimized"] for v in both),
                    "default_falls": sum(v["default"] for v in both), "b": b, "c": c, "p_more": p}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("paths", nargs="+", type=Path)
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    files = _files(args.paths)
    if not files:
        print("no evaluation.json found", file=sys.stderr)
        return 2
    table = {}
    for f in files:
        ev = json.loads(f.read_text())
        name = f.parent.name.removesuffix("-eval")
        st, su = standard_pairs(ev), suite_pairs(ev)
        table[name] = {"standard": st, "suite": su}
        print(f"{name}: better {st['better']:.1f} % +- {st['se']:.1f} (paired SE, {st['n']} trials), "
              f"95 % interval {st['lo']:.1f} to {st['hi']:.1f} %")
        for cls, r in su.items():
            flag = "  more falls" if r["opt_falls"] > r["default_falls"] else ""
            print(f"    {cls:11s} falls {r['opt_falls']:2d}/{r['default_falls']:2d} of {r['n']}  discordant "
                  f"{r['b']}:{r['c']}  p(falls more) {r['p_more']:.2f}{flag}")
    if args.json:
        args.json.write_text(json.dumps(table, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
