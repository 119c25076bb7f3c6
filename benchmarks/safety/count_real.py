"""Real experiments of a study and the source rule's reasons (benchmarks/source_choice/source_rule.sh).

    python benchmarks/safety/count_real.py STUDY.db ...
"""

from __future__ import annotations

import sys
from collections import Counter

from mfgait.report.data import load_study_data


def main(paths: list[str]) -> int:
    for path in paths:
        trials = sorted(load_study_data(path).complete(), key=lambda t: t.number)
        real = [t.number for t in trials if t.source == "real"]
        why = Counter(((t.info or {}).get("source_rule") or {}).get("why", "-") for t in trials)
        print(f"{path}: {len(trials)} evaluations, {len(real)} real, first real #{real[0] if real else None}")
        for w, n in why.most_common():
            print(f"  {n:4d}  {w}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
