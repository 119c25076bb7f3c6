"""Markdown tables for benchmarks/RESULTS.md from the JSON files written by ``mfgait bench --json``.

    python benchmarks/results_tables.py benchmarks/out/sample-efficiency-*.json
    python benchmarks/results_tables.py --speed benchmarks/out/speed.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _cell(entry: dict) -> str:
    if "median" not in entry:
        return "n/a"
    return f"{entry['median']:.3g} [{entry['q25']:.3g}, {entry['q75']:.3g}]"


def efficiency_table(data: dict) -> str:
    budgets = data["budgets"]
    seeds = len(data["seeds"])
    lines = [f"**{data['problem']}** (optimum {data['optimum']:.6g}, costs {data['costs']}, {seeds} seeds; "
             f"inference regret median [q25, q75]; n_real = median real evaluations)", ""]
    lines.append("| method | " + " | ".join(f"cost {b:g}" for b in budgets) + " | n_real at end |")
    lines.append("|---" * (len(budgets) + 2) + "|")
    for m, per in data["summary"].items():
        cells = [_cell(per[f"{b:g}"]) for b in budgets]
        failed = per[f"{budgets[0]:g}"].get("failed_runs", 0)
        if failed:
            m = f"{m} ({failed} of {seeds} runs failed, left out)"
        nreal = per[f"{budgets[-1]:g}"].get("median_n_real")
        lines.append(f"| {m} | " + " | ".join(cells) + f" | {'-' if nreal is None else f'{nreal:g}'} |")
    secs = {}
    for r in data["runs"]:
        secs.setdefault(r["method"], []).append(r["seconds"])
    lines.append("")
    lines.append("wall-clock per run (mean s): " + ", ".join(f"{m} {sum(v) / len(v):.1f}" for m, v in secs.items()))
    return "\n".join(lines)


def speed_table(data: dict) -> str:
    lines = ["| d | n | median ask() [s] | of which propose [s] | recommend [s] | all repeats [s] |",
             "|---|---|---|---|---|---|"]
    for r in data["results"]:
        if "error" in r:
            lines.append(f"| {r['d']} | {r['n']} | {r['error']} | | | |")
            continue
        reps = ", ".join(f"{t:.3f}" for t in r["ask_seconds"])
        p, q = r.get("median_propose_seconds"), r.get("median_recommend_seconds")
        lines.append(f"| {r['d']} | {r['n']} | {r['median_ask_seconds']:.3f} | "
                     f"{'-' if p is None else f'{p:.3f}'} | {'-' if q is None else f'{q:.3f}'} | {reps} |")
    return "\n".join(lines)


def compare_table(files: list[Path], a: str = "mfes", others: tuple[str, ...] = ("es", "ei", "random")) -> str:
    """For each problem and budget: is the median regret of ``a`` below that of each other method?"""
    lines = ["| problem | " + " | ".join(f"{a} < {o}" for o in others) + " |", "|---" * (len(others) + 1) + "|"]
    for f in files:
        data = json.loads(f.read_text())
        cells = []
        for o in others:
            marks = []
            for b in data["budgets"]:
                ea, eo = data["summary"].get(a, {}).get(f"{b:g}", {}), data["summary"].get(o, {}).get(f"{b:g}", {})
                if "median" not in ea or "median" not in eo:
                    marks.append("?")
                else:
                    marks.append("yes" if ea["median"] < eo["median"] else "no")
            cells.append(" / ".join(marks))
        lines.append(f"| {data['problem']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--speed", action="store_true")
    ap.add_argument("--compare", action="store_true", help="mfes vs the others, median regret, at each budget")
    args = ap.parse_args()
    if args.compare:
        print(compare_table(args.files))
        return
    for f in args.files:
        data = json.loads(f.read_text())
        print(speed_table(data) if args.speed else efficiency_table(data))
        print()


if __name__ == "__main__":
    main()
