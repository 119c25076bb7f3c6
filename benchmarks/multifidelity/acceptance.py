"""The simulation-must-pay checks on a ``benchmarks.peers.compare`` JSON: MF-ES's median final regret against
real-only ES's at equal cost, per problem.

``python benchmarks/multifidelity/acceptance.py RUNS.json [--mf mfes-fit] [--es es-fit]``

Prints one row per problem (median [q25, q75] final regret of every method, the ratio MF / ES) and the
checks: ratio <= 1.1 on every built-in problem and <= 0.5 on at least 4 of the 7; <= 0.5 on ``truth-biased``;
<= 1.25 on ``truth-unrelated``. A problem with fewer seeds than the others is said so.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

TRUTH_LIMITS = {"truth-biased": 0.5, "truth-unrelated": 1.25}


def final_regrets(data: dict, problem: str, method: str) -> list[float]:
    return [float(r["trace"][-1]["regret"]) for r in data["runs"]
            if r["problem"] == problem and r["method"] == method and not r.get("error") and r.get("trace")
            and r["trace"][-1].get("regret") is not None]


def table(data: dict, mf: str, es: str) -> tuple[str, dict[str, float]]:
    methods = list(dict.fromkeys(r["method"] for r in data["runs"]))
    problems = list(dict.fromkeys(r["problem"] for r in data["runs"]))
    head = "| problem | seeds | " + " | ".join(f"`{m}`" for m in methods) + f" | `{mf}` / `{es}` |"
    lines = [head, "|" + "---|" * (len(methods) + 3)]
    ratios = {}
    for p in problems:
        cells, n = [], set()
        for m in methods:
            v = final_regrets(data, p, m)
            n.add(len(v))
            cells.append("-" if not v else
                         f"{np.median(v):.3g} [{np.percentile(v, 25):.2g}, {np.percentile(v, 75):.2g}]")
        a, b = final_regrets(data, p, mf), final_regrets(data, p, es)
        if a and b and len(a) == len(b):
            ratios[p] = float(np.median(a) / max(np.median(b), 1e-300))
        seeds = "/".join(str(k) for k in sorted(n))
        lines.append(f"| {p} | {seeds} | " + " | ".join(cells) + f" | {ratios.get(p, float('nan')):.3g} |")
    return "\n".join(lines), ratios


def checks(ratios: dict[str, float]) -> list[str]:
    out = []
    builtin = {p: r for p, r in ratios.items() if p not in TRUTH_LIMITS}
    bad = [p for p, r in builtin.items() if r > 1.1]
    half = [p for p, r in builtin.items() if r <= 0.5]
    out.append(f"ratio <= 1.1 on every built-in problem: {'yes' if not bad else 'NO'} "
               f"({len(builtin) - len(bad)} of {len(builtin)}; over: {', '.join(bad) or 'none'})")
    out.append(f"ratio <= 0.5 on at least 4 of 7: {'yes' if len(half) >= 4 else 'NO'} ({len(half)}: "
               f"{', '.join(half) or 'none'})")
    for p, lim in TRUTH_LIMITS.items():
        if p in ratios:
            out.append(f"{p}: ratio {ratios[p]:.3g} <= {lim:g}: {'yes' if ratios[p] <= lim else 'NO'}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("json", type=Path)
    ap.add_argument("--mf", default="mfes-fit")
    ap.add_argument("--es", default="es-fit")
    a = ap.parse_args(argv)
    try:
        data = json.loads(a.json.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        print(f"acceptance: cannot read {a.json}: {exc}", file=sys.stderr)
        return 2
    text, ratios = table(data, a.mf, a.es)
    print(text)
    print()
    for line in checks(ratios):
        print("- " + line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
