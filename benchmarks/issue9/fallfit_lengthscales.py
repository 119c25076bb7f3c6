"""The fall classifier's lengthscales in a study, with and without the fit (``[safety] fit_fall_model``).

    python benchmarks/issue9/fallfit_lengthscales.py STUDY.db [--every 50] [--points 4096]

At every ``--every``-th proposal: the cost model's lengthscales (GP units, the classifier's lengthscales
without the fit and the fit's prior centre), the classifier's lengthscales that proposal used (the fitted ones
when the study has the option, else the same), and for both classifiers on the proposal's fall data the least
predicted P_real(fall) over a scrambled Sobol set of the box and the share of the set with P_real(fall) <=
p_fall_real (the set where a real trial may run), and the wall time of the fitted classifier (fit and
conditioning, :func:`mfgait.bo.fall_model.fit_fall_model`) against the fixed one on that data. The study is
only read.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
from scipy.stats import qmc

from mfgait.bo.fall_model import FallSpec, fit_fall_model
from mfgait.study import Study


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study")
    ap.add_argument("--every", type=int, default=50)
    ap.add_argument("--points", type=int, default=4096)
    args = ap.parse_args(argv)
    with Study.load(args.study) as st:
        lo, hi = st.bounds[:, 0], st.bounds[:, 1]
        P = qmc.scale(qmc.Sobol(st.bounds.shape[0], seed=0).random(args.points), lo, hi)
        props = [t for t in sorted(st.complete_trials(), key=lambda t: t.number) if t.origin == "proposed"]
        print("| proposal | fall data | cost lengthscales | classifier lengthscales | min P_real fixed / fitted | "
              "share P_real <= p_fall_real fixed / fitted | seconds fixed / fitted |")
        print("|---|---|---|---|---|---|---|")
        for t in props[:: args.every] + ([props[-1]] if props and (len(props) - 1) % args.every else []):
            view = st.model_at(t.number)
            if view.falls is None or not len(view.falls):
                continue
            spec = view.models.spec
            ls_cost = np.asarray(spec.resolved_lengthscales(st.bounds), dtype=float)
            fspec = FallSpec.from_options(view.options)
            t0 = time.perf_counter()
            fixed = fit_fall_model(view.falls, ls_cost, replace(fspec, fit=False))
            t1 = time.perf_counter()
            fit_fall_model(view.falls, ls_cost, replace(fspec, fit=True), st.bounds[:, 1] - st.bounds[:, 0])
            t2 = time.perf_counter()
            used = view.models.safety.fall_gp
            thr = view.p_fall_real
            pf, pu = fixed.p_fall(P, 1.0), used.p_fall(P, 1.0)
            ls_used = used.kernel.kernel_sim.lengthscales
            print(f"| {t.number} | {len(view.falls)} | {_v(ls_cost)} | {_v(ls_used)} | {pf.min():.3f} / "
                  f"{pu.min():.3f} | {np.mean(pf <= thr):.3f} / {np.mean(pu <= thr):.3f} | "
                  f"{t1 - t0:.3f} / {t2 - t1:.3f} |")
    return 0


def _v(a: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in a) + ")"


if __name__ == "__main__":
    raise SystemExit(main())
