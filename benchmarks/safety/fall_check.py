"""The real falls of finished studies against their fall model's predictions (mfgait.bo.fall_calibration).

    python benchmarks/safety/fall_check.py STUDY.db [STUDY.db ...]

Per study: the real trials proposed under the fall constraint (those with a stored ``p_fall``), the falls
observed and expected (the sum of the predictions), ``P(>= observed)``, and the smallest such p-value at a
fall, i.e. what ``mfgait learn``'s check printed or would have printed after each real fall. Then the same
pooled over the studies of each experiment (file names ``EXP-METHOD-sSEED.db``). The studies are only read.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mfgait.bo.fall_calibration import WARN_BELOW, check, upper_tail
from mfgait.experiment.learner import real_fall_record
from mfgait.study import Study


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("studies", nargs="+")
    args = ap.parse_args(argv)
    pooled: dict[str, tuple[list[float], list[bool]]] = {}
    print("| study | real trials | falls observed | expected | P(>= observed) | smallest P at a fall |")
    print("|---|---|---|---|---|---|")
    for path in args.studies:
        with Study.load(path) as st:
            p, f = real_fall_record(st)
        if not p:
            continue
        at_falls = [check(p[: i + 1], f[: i + 1]).p_value for i in range(len(f)) if f[i]]
        c = check(p, f)
        low = f"{min(at_falls):.3g}" + (" (warned)" if min(at_falls) < WARN_BELOW else "") if at_falls else "-"
        print(f"| {Path(path).stem} | {c.n} | {c.observed} | {c.expected:.2f} | {c.p_value:.3g} | {low} |")
        key = Path(path).stem.rsplit("-s", 1)[0]
        pp, ff = pooled.setdefault(key, ([], []))
        pp.extend(p)
        ff.extend(f)
    print()
    print("| pooled | real trials | falls observed | expected | P(>= observed) | P(no fall) under the model |")
    print("|---|---|---|---|---|---|")
    for key, (p, f) in pooled.items():
        c = check(p, f)
        none = 1.0 - upper_tail(p, 1)
        print(f"| {key} | {c.n} | {c.observed} | {c.expected:.2f} | {c.p_value:.3g} | {none:.3g} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
