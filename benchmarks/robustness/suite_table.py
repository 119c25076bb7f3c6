"""The robustness suites of finished robust-protocol runs (benchmarks/robustness/run_robust.sh) side by side.

    python benchmarks/robustness/suite_table.py RUNS_DIR

For every ``EXP-METHOD-sSEED-eval/evaluation.json`` under RUNS_DIR: the evaluated gains, the improvement over the
default gains in the protocol's 15 standard trials, and per suite class the falls of the optimized gains against
the default's (same seeds). Then, per experiment and method, the classes in which the optimized gains fell more
often than the default's, and the number of seeds with no such class. Only reads the files.
"""

from __future__ import annotations

import json
import re
import statistics
import sys
from pathlib import Path

RUN = re.compile(r"^(?P<exp>.+)-(?P<method>mfes|random|es)-s(?P<seed>\d+)-eval$")


def main(argv: list[str]) -> int:
    root = Path(argv[1] if len(argv) > 1 else "runs/robustness")
    rows = []
    for path in sorted(root.glob("*-eval/evaluation.json")):
        m = RUN.match(path.parent.name)
        if m is None:
            continue
        ev = json.loads(path.read_text())
        classes = ev.get("suite", {}).get("classes", {})
        falls = {c: (v["optimized"]["falls"], v["default"]["falls"], v["optimized"]["n"]) for c, v in classes.items()}
        rows.append((m["exp"], m["method"], int(m["seed"]), ev["setup"]["optimized"], ev["improvement_percent"], falls))
    if not rows:
        print(f"no evaluation.json under {root}")
        return 1
    names = list(rows[0][5])
    print("| run | gains | better (protocol, 15 trials) | " + " | ".join(names) + " |")
    print("|---|---|---|" + "---|" * len(names))
    for exp, method, seed, gains, imp, cl in rows:
        g = ", ".join(f"{v:.3f}" for v in gains.values())
        better = imp.get("with_penalty") if isinstance(imp, dict) else imp
        cells = [f"{cl[c][0]}/{cl[c][1]}" + (" **worse**" if cl[c][0] > cl[c][1] else "") for c in names]
        print(f"| {exp}-{method}-s{seed} | ({g}) | {better:.1f} % | " + " | ".join(cells) + " |")
    print()
    for key in sorted({(r[0], r[1]) for r in rows}):
        sel = [r for r in rows if (r[0], r[1]) == key]
        worse = {r[2]: [c for c in names if r[5][c][0] > r[5][c][1]] for r in sel}
        imps = [r[4].get("with_penalty") if isinstance(r[4], dict) else r[4] for r in sel]
        print(f"{key[0]} {key[1]}: seeds {[r[2] for r in sel]}, better {', '.join(f'{v:.1f}' for v in imps)} "
              f"(median {statistics.median(imps):.1f} %); seeds with no class worse than the default: "
              f"{sum(1 for w in worse.values() if not w)} of {len(sel)}; worse classes {worse}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv))
