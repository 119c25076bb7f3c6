"""The bisection driver of the MF-ES regression on currin (benchmarks/RESULTS.md, "Where the cost goes").

Run from the root of any tree (a worktree of an old commit, with ``PYTHONPATH=$PWD/src``):
``python PATH/TO/model_variants.py MODE OUT.json [compare args...]``. It runs
``python -m benchmarks.peers.compare --problems currin --methods mfes-fit --seeds 5 --budget 30 --init-real 2
--init-sim 4 --jobs 1`` of that tree with the ``mfes-fit`` model chosen by MODE and prints the per-seed and
median final regrets. MODE: ``default`` (the tree's own harness), ``old`` (the explicit data-scaled SE spec of
the harness at ce16847, centred on itself with ``prior="spec"`` where that exists), ``olddata`` (the same
spec with the tree's default prior), or a JSON dict of ``ModelSpec`` fields. ``MF_OPTIONS='{"source_rule":
"dh"}'`` adds method options; ``MF_PATCH=realargmax`` sends the threshold rule's real query to the real
argmax, ``MF_PATCH=noise=F`` sets the data prior's noise fraction.
"""
# ruff: noqa: E402
import dataclasses
import json
import os
import statistics
import sys

sys.path.insert(0, os.getcwd())
spec_mode = sys.argv[1]
out = sys.argv[2]
extra = sys.argv[3:]
import benchmarks.peers.compare as C
import numpy as np

from mfgait.bo import ModelSpec


def old_spec(bounds, values):
    b = np.asarray(bounds, dtype=float)
    v = np.asarray(values, dtype=float)
    std = float(np.std(v)) if v.size > 1 else 1.0
    std = max(std, 1e-6 * max(1.0, float(np.max(np.abs(v))) if v.size else 1.0))
    kw = {}
    if spec_mode == "old" and "prior" in {f.name for f in dataclasses.fields(ModelSpec)}:
        kw["prior"] = "spec"
    return ModelSpec(kernel="se", lengthscales=((b[:, 1] - b[:, 0]) / 4.0).tolist(), std_sim=std,
                     std_err=0.5 * std, mean_sim=float(np.mean(v)) if v.size else 0.0, mean_err=0.0,
                     noise_sim=0.01 * std, noise_real=0.01 * std, fit=True, **kw)


if spec_mode in ("old", "olddata"):
    C.agnostic_spec = old_spec
elif spec_mode.startswith("{"):
    kw = json.loads(spec_mode)
    C.agnostic_spec = lambda bounds, values: ModelSpec(**kw)
if os.environ.get("MF_OPTIONS"):
    import mfgait.bench.runner as R
    _orig = R.run_one
    _opts = json.loads(os.environ["MF_OPTIONS"])

    def _run_one(problem, method, seed, budget, path, init_real=2, init_sim=2, options=None, *a, **k):
        return _orig(problem, method, seed, budget, path, init_real, init_sim, {**(options or {}), **_opts}, *a, **k)
    R.run_one = _run_one
for patch in os.environ.get("MF_PATCH", "").split(","):
    if patch == "realargmax":
        import mfgait.bo.methods as M
        _orig_rule = M.MultiFidelityES._apply_source_rule

        def _rule(self, pb, models, u, best, x, chosen, reason, info, _orig_rule=_orig_rule):
            x2, c2, r2 = _orig_rule(self, pb, models, u, best, x, chosen, reason, info)
            if c2 == "real" and chosen == "sim" and "real" in best:
                return best["real"][0], "real", r2
            return x2, c2, r2
        M.MultiFidelityES._apply_source_rule = _rule
    elif patch.startswith("noise="):
        import mfgait.bo.hyperfit as H
        H.NOISE_FRAC = float(patch[6:])
argv = ["--problems", "currin", "--methods", "mfes-fit", "--seeds", "5", "--budget", "30", "--init-real", "2",
        "--init-sim", "4", "--jobs", "1", "--threads", "1", "--no-results", "--out", out] + extra
rc = C.main(argv)
data = json.load(open(out))
regs = [r["trace"][-1]["regret"] for r in data["runs"] if r["method"] == "mfes-fit"]
print("per-seed", regs)
print("median", statistics.median(regs))
