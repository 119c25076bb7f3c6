"""What it costs in expected falls to make a gain set the simulation says falls safe enough to recommend.

A learner under a fall budget may recommend gains only where its fall model predicts P_real(fall) <=
``p_fall_recommend`` (0.05), and pays for each real trial the predicted P_real(fall) there (the budget's
spending, mfgait.bo.fall_budget). Where the simulation falls and the robot does not, the only way to learn that
is real trials there. This script takes a finished MF-ES study's fall model (all its data, its fits) and
target gain sets (e.g. the real trials of a Random Search study that were at least ``--better`` cheaper than
the default gains and did not fall) and adds real walks (real trials that did not fall: the most favourable
outcome for the learner) until the target's P_real(fall) is at most ``p_fall_recommend``, refitting the fall
model (with its error-latent fit) after every walk, in two ways:

- ``direct``: every walk at the target itself;
- ``path``: every walk at the point farthest along the segment from the study's recommendation to the target
  whose P_real(fall) is at most ``--cap`` (the per-trial cap; a safe-expansion path, SafeOpt's expanders).

It prints, per target, the walks needed and the expected falls they cost (the sum of the predicted P_real(fall)
at each walk when it was made), against the study's budget. A walk count or a cost above what the budget
allows means that no learner with this fall model can recommend that gain set within the budget, even if the
robot never falls.

    python benchmarks/safety/certify_cost.py runs/o/gait4d-mfes-s0.db --targets runs/o/gait4d-random-s*.db \\
        --default-cost 0.0343 --better 0.30
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from mfgait.bo.fall_fitting import fit_fall_model
from mfgait.bo.fall_model import FallData
from mfgait.study import Study


def _targets(paths: list[Path], default_cost: float, better: float, limit: int) -> list[np.ndarray]:
    pts: list[tuple[float, np.ndarray]] = []
    for p in paths:
        with Study.load(p) as s:
            for t in s.complete_trials():
                if t.source == "real" and not t.fell and t.value <= (1.0 - better) * default_cost:
                    pts.append((float(t.value), np.asarray(t.x, dtype=float)))
    pts.sort(key=lambda v: v[0])
    return [x for _, x in pts[:limit]]


def _with_walk(falls: FallData, x: np.ndarray) -> FallData:
    return FallData(np.vstack([falls.X, x[None]]), np.r_[falls.delta, 1], np.r_[falls.k, 0.0], np.r_[falls.n, 1.0])


def certify(view, target: np.ndarray, start: np.ndarray, mode: str, p_rec: float, cap: float, max_walks: int
            ) -> dict:
    """Walks (no fall) until P_real(fall) at ``target`` <= p_rec; ``mode`` "direct" or "path"."""
    falls = FallData(view.falls.X, view.falls.delta, view.falls.k, view.falls.n)
    bounds = view.bounds
    widths = bounds[:, 1] - bounds[:, 0]
    ls = view.models.spec.resolved_lengthscales(bounds)
    fspec = view.options.fall_model
    gp = view.models.safety.fall_gp
    p0 = float(gp.p_fall(target[None], 1.0)[0])
    spent, walks, p = 0.0, [], p0
    segment = start[None] + np.linspace(0.0, 1.0, 101)[:, None] * (target - start)[None]
    while p > p_rec and len(walks) < max_walks:
        if mode == "direct":
            x = target
        else:
            ps = gp.p_fall(segment, 1.0)
            ok = np.flatnonzero(ps <= cap)
            if not ok.size:
                return {"p0": p0, "walks": len(walks), "spent": spent, "p": p, "stuck": True}
            x = segment[int(ok.max())]
        px = float(gp.p_fall(x[None], 1.0)[0])
        spent += px
        walks.append(x.tolist())
        falls = _with_walk(falls, x)
        gp = fit_fall_model(falls, ls, fspec, widths)
        p = float(gp.p_fall(target[None], 1.0)[0])
    return {"p0": p0, "walks": len(walks), "spent": spent, "p": p, "stuck": False, "reached": p <= p_rec}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("study", type=Path, help="a finished MF-ES study (its fall model)")
    ap.add_argument("--targets", type=Path, nargs="+", required=True, help="studies whose good real trials are targets")
    ap.add_argument("--default-cost", type=float, required=True)
    ap.add_argument("--better", type=float, default=0.30)
    ap.add_argument("--limit", type=int, default=5, help="the best this many targets")
    ap.add_argument("--cap", type=float, default=0.05, help="the per-trial cap of the path (default 0.05)")
    ap.add_argument("--max-walks", type=int, default=30)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    with Study.load(args.study) as s:
        view = s.model_after()
        budget = s.options.get("fall_budget")
        p_rec = float(s.options.get("p_fall_recommend", 0.05))
        rec = s.trials[-1].info.get("recommendation") or {}
        start = np.asarray(rec.get("x") or view.X[np.argmin(view.y)], dtype=float)
        state = s.fall_budget()
    if view.falls is None:
        print(f"{args.study}: no fall model", file=sys.stderr)
        return 2
    targets = _targets(args.targets, args.default_cost, args.better, args.limit)
    spent = None if state is None else state.spent
    print(f"{args.study.name}: budget {budget}, spent {spent if spent is None else round(spent, 3)}; "
          f"recommendation {np.round(start, 3).tolist()}; {len(targets)} targets at least {args.better:.0%} better")
    out = []
    for x in targets:
        row = {"target": x.tolist()}
        for mode in ("direct", "path"):
            row[mode] = certify(view, x, start, mode, p_rec, args.cap, args.max_walks)
        out.append(row)
        d, pth = row["direct"], row["path"]
        print(f"  {np.round(x, 2).tolist()}: P_real(fall) now {d['p0']:.3f}; direct {d['walks']} walks costing "
              f"{d['spent']:.2f} expected falls (P then {d['p']:.3f}); path {pth['walks']} walks costing "
              f"{pth['spent']:.2f} (P then {pth['p']:.3f}{', stuck' if pth['stuck'] else ''})")
    if args.json:
        args.json.write_text(json.dumps({"study": str(args.study), "budget": budget, "rows": out}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
