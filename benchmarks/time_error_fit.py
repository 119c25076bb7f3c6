"""Seconds of one type-II fit of the fall classifier's error latent (``mfgait.bo.fall_error_fit.fit_error_latent``)
on the fall data of the ``learn`` speed study (``mfgait.bench.speed.fitted_study``: 4-D, n trials, odd ones
real, falls where x0 > 0.8), one BLAS thread, ``--repeats`` times:

    python benchmarks/time_error_fit.py --n 1000 --repeats 5

The study's options are written out here (not taken from ``mfgait.bench.speed``), so the same script times
an older tree too: ``PYTHONPATH=OLD/src python benchmarks/time_error_fit.py``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from mfgait.bench.speed import fitted_study
from mfgait.bo.fall_error_fit import fit_error_latent
from mfgait.bo.fall_model import FallSpec

OPTIONS = {"n_representers": 50, "falls": "constraint", "transform": "log", "fall_model": {"fit_err": True},
           "fall_budget": 0.5, "real_teach": True}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--d", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    with tempfile.TemporaryDirectory(prefix="mfgait-error-fit-") as tmp:
        st, _ = fitted_study(Path(tmp) / "s.db", args.d, args.n, "mfes", dict(OPTIONS), falls=True)
        falls = st.model_data()[3]
        ls = np.asarray(st.fitted_model().lengthscales, dtype=float)
        st.close()
    seconds = []
    with threadpool_limits(1, "blas"):
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            fit = fit_error_latent(falls, FallSpec(fit_err=True), ls, np.ones(args.d))
            seconds.append(time.perf_counter() - t0)
    print(f"fall outcomes {len(falls)} (real {int(falls.delta.sum())}), {fit.evaluations} evaluations, "
          f"std_err {fit.std_err:.4f}: median {np.median(seconds):.3f} s ({' '.join(f'{s:.3f}' for s in seconds)})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
