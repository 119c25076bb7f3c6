"""Fit the default GP hyperparameters of the analytic benchmark problems (see mfgait.bench.problems).

For each problem: a 64-point scrambled Sobol sample (seed 0) of the box; maximum-likelihood fits
(scikit-learn ``GaussianProcessRegressor``, 5 restarts) to the sim values and to the differences
real - sim: an ARD squared-exponential fit gives the relative lengthscales per dimension and an
isotropic RQ fit (alpha free in [0.1, 20]) the overall lengthscale and alpha. The spec takes the
geometric mean of the sim and error lengthscales, the sim fit's alpha (at least 0.25), and the sample
std and mean of the sim values and of the differences as std_sim, mean_sim, std_err, mean_err (ML
signal stds of these deterministic, trended functions came out several times their actual range).
Prints the values to copy (rounded) into ``problems.py``.

    python benchmarks/fit_problem_models.py
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.stats import qmc
from sklearn.exceptions import ConvergenceWarning
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, RationalQuadratic, WhiteKernel

from mfgait.bench.problems import BUILTIN


def fit(X: np.ndarray, y: np.ndarray, widths: np.ndarray) -> tuple[np.ndarray, float, float]:
    """(lengthscales, alpha, mean) of an ML fit. sklearn's RQ is isotropic, so inputs are scaled to [0,1]
    and an ARD-SE fit supplies the relative lengthscales; the RQ fit supplies the overall scale."""
    mean = float(np.mean(y))
    yc = y - mean
    d = X.shape[1]
    ard = ConstantKernel(np.var(yc) + 1e-12, (1e-8, 1e8)) * RBF(np.full(d, 0.3), (1e-3, 1e2))
    ard = ard + WhiteKernel(1e-6, (1e-10, 1))
    gp = GaussianProcessRegressor(ard, n_restarts_optimizer=5, random_state=0).fit(X, yc)
    rel = np.asarray(gp.kernel_.k1.k2.length_scale, dtype=float).reshape(-1)
    geo = float(np.exp(np.mean(np.log(rel))))
    rq = ConstantKernel(np.var(yc) + 1e-12, (1e-8, 1e8)) * RationalQuadratic(0.3, 1.0, (1e-3, 1e2), (0.1, 20.0))
    gp2 = GaussianProcessRegressor(rq + WhiteKernel(1e-6, (1e-10, 1)), n_restarts_optimizer=5, random_state=0)
    gp2.fit(X / 1.0, yc)
    iso = float(gp2.kernel_.k1.k2.length_scale)
    ls = rel / geo * iso * widths
    return ls, float(gp2.kernel_.k1.k2.alpha), mean


def main() -> None:
    warnings.simplefilter("ignore", ConvergenceWarning)
    for name, make in BUILTIN.items():
        if name.startswith("gp-prior"):
            continue
        p = make()
        b = np.asarray(p.bounds, dtype=float)
        widths = b[:, 1] - b[:, 0]
        U = qmc.Sobol(b.shape[0], scramble=True, seed=0).random(64)
        X = b[:, 0] + U * widths
        ys, yr = p.evaluate(X, "sim"), p.evaluate(X, "real")
        ls_s, alpha, m_s = fit(U, ys, widths)
        ls_e, _, m_e = fit(U, yr - ys, widths)
        ls = np.sqrt(ls_s * ls_e)
        std_s, std_e = float(np.std(ys)), float(np.std(yr - ys))
        print(f"{name}: lengthscales={np.round(ls, 3).tolist()} (sim {np.round(ls_s, 3).tolist()}, "
              f"err {np.round(ls_e, 3).tolist()}) alpha={alpha:.3g} std_sim={std_s:.3g} std_err={std_e:.3g} "
              f"mean_sim={m_s:.3g} mean_err={m_e:.3g}")


if __name__ == "__main__":
    main()
