"""Why MF-ES chose (or did not choose) real experiments: dH_real / (u_real / u_sim * dH_sim) over iterations.

    python benchmarks/source_choice/dh_ratio.py runs/gait_learning/foot2d-mfes-s0.db \
        runs/gait_learning/gait4d-mfes-s0.db ...

MF-ES (4.21) queries the real source when max dH_real / u_real > max dH_sim / u_sim, i.e. when the printed
ratio exceeds 1. The dH values are the ones each proposal stored (``info["dH"]``, at each source's best point).
"""

from __future__ import annotations

import sys

import numpy as np

from mfgait.report.data import load_study_data


def main(paths: list[str]) -> int:
    for path in paths:
        d = load_study_data(path)
        u = d.costs.get("real", 1.0) / d.costs.get("sim", 1.0)
        rows = []
        for t in sorted(d.trials, key=lambda t: t.number):
            dh = (t.info or {}).get("dH") or {}
            if dh.get("sim") is not None and dh.get("real") is not None:
                rows.append((t.number, dh["sim"], dh["real"]))
        r = np.array(rows).reshape(-1, 3)
        print(f"{path}: u_real / u_sim = {u:g}, {len(r)} proposals")
        for q in (10, 50, 100, 150, 200, 250, 295):
            sel = r[(r[:, 0] >= q - 5) & (r[:, 0] < q + 5)]
            if len(sel):
                print(f"  iterations {q - 5}-{q + 4}: median dH_sim {np.median(sel[:, 1]):.4f}, dH_real "
                      f"{np.median(sel[:, 2]):.4f}, dH_real / (u dH_sim) {np.median(sel[:, 2] / (u * sel[:, 1])):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
