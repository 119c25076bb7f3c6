"""The fall classifier's lengthscales in a study, with and without the fit (``[safety] fit_fall_model``).

    python benchmarks/safety/fallfit_lengthscales.py STUDY.db [--every 50] [--points 4096]

At every ``--every``-th proposal, on the fall data that proposal saw: the cost model's lengthscales (GP units:
the classifier's lengthscales without the fit, and the fit's prior centre), the lengthscales of the fit
(``[safety] fit_fall_model``, :func:`mfgait.bo.fall_fitting.fit_fall_model`), and for both classifiers the least
predicted P_real(fall) over a scrambled Sobol set of the box, the share of the set with P_real(fall) <=
p_fall_real (where a real trial may run), and the wall time of building the classifier. A study made without
the option gives the fit's counterfactual on its own history; with it, the fitted classifier is checked to be
the proposal's. The study is only read.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
from scipy.stats import qmc

from mfgait.bo.fall_fitting import fit_fall_model
from mfgait.bo.fall_model import FallSpec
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
        used_fit = bool(FallSpec.from_options(st.options).fit)
        print(f"{args.study}: the proposals used the {'fitted' if used_fit else 'fixed'} classifier")
        print("| proposal | fall data | cost lengthscales | fitted lengthscales | min P_real fixed / fitted | "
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
            fitted = fit_fall_model(view.falls, ls_cost, replace(fspec, fit=True), st.bounds[:, 1] - st.bounds[:, 0])
            t2 = time.perf_counter()
            if used_fit:  # the proposal's own classifier is the fitted one
                assert np.array_equal(view.models.safety.fall_gp.kernel.kernel_sim.lengthscales,
                                      fitted.kernel.kernel_sim.lengthscales)
            thr = view.p_fall_real
            pf, pu = fixed.p_fall(P, 1.0), fitted.p_fall(P, 1.0)
            ls_used = fitted.kernel.kernel_sim.lengthscales
            print(f"| {t.number} | {len(view.falls)} | {_v(ls_cost)} | {_v(ls_used)} | {pf.min():.3f} / "
                  f"{pu.min():.3f} | {np.mean(pf <= thr):.3f} / {np.mean(pu <= thr):.3f} | "
                  f"{t1 - t0:.3f} / {t2 - t1:.3f} |")
    return 0


def _v(a: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:.2f}" for x in a) + ")"


if __name__ == "__main__":
    raise SystemExit(main())
