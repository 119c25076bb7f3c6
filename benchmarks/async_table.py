"""The table of docs/RESULTS.md (g) from the JSON files of benchmarks/async_real.py.

    python benchmarks/async_table.py runs/async
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    root = Path(argv[1] if len(argv) > 1 else "runs/async")
    rows = {}
    for f in sorted(root.glob("foot2d-*-s*.json")):
        d = json.loads(f.read_text())
        rows[(d["mode"], d["seed"])] = d
    print("| seed | mode | real / sim evaluations (sims while a real trial was out) | wall clock to the 20th real "
          "trial | improvement over default (15 trials), with / without penalty | recommendation (P, D) |")
    print("|---|---|---|---|---|---|")
    ratios = []
    for seed in sorted({s for _, s in rows}):
        for mode in ("seq", "async"):
            d = rows.get((mode, seed))
            if d is None:
                continue
            imp = d["improvement_percent"]
            during = "" if d["sims_during_real"] is None else f" ({d['sims_during_real']})"
            rec = ", ".join(f"{v:.3f}" for v in d["recommendation"]["x"])
            print(f"| {seed} | {mode} | {d['n_real']} / {d['n_sim']}{during} | {d['wall_s_to_last_real']:.1f} s | "
                  f"{imp['with_penalty']:.1f}% / {imp['without_penalty']:.1f}% | ({rec}) |")
        if ("seq", seed) in rows and ("async", seed) in rows:
            ratios.append(rows[("async", seed)]["wall_s_to_last_real"] / rows[("seq", seed)]["wall_s_to_last_real"])
    if ratios:
        print(f"\nasync / seq wall clock to the 20th real trial: {', '.join(f'{r:.3f}' for r in ratios)} "
              f"(median {statistics.median(ratios):.3f})")
    for mode in ("seq", "async"):
        imps = [d["improvement_percent"]["with_penalty"] for (m, _), d in rows.items() if m == mode]
        if imps:
            print(f"{mode}: median improvement {statistics.median(imps):.1f}% over seeds")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
