"""Built-in two-source benchmark problems and the loader of user problems (``module:attr``).

A problem has ``bounds`` (list of (low, high)), ``costs`` ({"sim": 1, "real": 3} by default), a call
``problem(x, source) -> float``, ``optimum`` (the minimum of the real source) and ``model``, the
default GP hyperparameters for the methods (which keep them fixed, as the thesis does).

The hyperparameters of the analytic problems come from ``benchmarks/fit_problem_models.py``:
maximum-likelihood fits (scikit-learn) to a 64-point Sobol sample of the sim source and of the
difference real - sim give the lengthscales (geometric mean of the two fits, clipped to at most the
box width) and alpha (the sim fit's, at least 0.25); std_sim/mean_sim and std_err/mean_err are the
sample std and mean of the sim values and of the differences; all rounded. The noise stds are small
(the functions are deterministic): 1 % of the total signal std.

Exception: Forrester's fit gives alpha = 20 (nearly SE); with it the p_min EP of ``mfgait.bo`` failed
(``LinAlgError`` in a Cholesky factorization, 1-D, 50 representers) in most runs, so Forrester uses
the thesis default alpha = 0.25 (see benchmarks/RESULTS.md). The GP-prior
problems use the generating hyperparameters of Marco's mfES example.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from mfgait.bench import functions as fn
from mfgait.bench.gp_prior import ALPHA, LENGTHSCALE, STD_ERR, STD_SIM, GPPriorSample
from mfgait.bo import ModelSpec
from mfgait.errors import ConfigError

DEFAULT_COSTS = {"sim": 1.0, "real": 3.0}


@dataclass
class Problem:
    """A two-source problem: minimize ``f_real`` over the box; ``f_sim`` is the cheap biased source."""

    name: str
    bounds: list[tuple[float, float]]
    f_real: Callable[[np.ndarray], np.ndarray]
    f_sim: Callable[[np.ndarray], np.ndarray] | None
    optimum: float | None
    model: ModelSpec
    costs: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_COSTS))
    argmin: list[float] | None = None
    description: str = ""

    def __call__(self, x: np.ndarray, source: str) -> float:
        return float(self.evaluate(np.asarray(x, dtype=float).reshape(1, -1), source)[0])

    def evaluate(self, X: np.ndarray, source: str) -> np.ndarray:
        """Vectorized values at the rows of ``X`` on ``source``."""
        if source == "real":
            return np.asarray(self.f_real(X), dtype=float)
        if source == "sim" and self.f_sim is not None:
            return np.asarray(self.f_sim(X), dtype=float)
        raise ValueError(f"problem {self.name!r} has no source {source!r}")


def dense_minimum(f: Callable[[np.ndarray], np.ndarray], bounds: list[tuple[float, float]], n: int = 200_000,
                  seed: int = 0, refine: int = 10) -> tuple[float, np.ndarray]:
    """Minimum of ``f`` over the box by a dense (grid or uniform random) search plus L-BFGS-B refinement."""
    b = np.asarray(bounds, dtype=float)
    d = b.shape[0]
    per = int(round(n ** (1.0 / d)))
    if per**d <= 2 * n and d <= 3:
        axes = [np.linspace(lo, hi, per) for lo, hi in b]
        X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, d)
    else:
        X = b[:, 0] + np.random.default_rng(seed).random((n, d)) * (b[:, 1] - b[:, 0])
    y = f(X)
    best_val, best_x = float(np.min(y)), X[int(np.argmin(y))]
    for i in np.argsort(y)[:refine]:
        res = minimize(lambda z: float(f(z[None])[0]), X[i], method="L-BFGS-B", bounds=[tuple(r) for r in b])
        if res.fun < best_val:
            best_val, best_x = float(res.fun), np.asarray(res.x)
    return best_val, best_x


def _spec(ls: list[float], alpha: float, std_sim: float, std_err: float, mean_sim: float, mean_err: float
          ) -> ModelSpec:
    noise = 0.01 * math.hypot(std_sim, std_err)
    return ModelSpec(kernel="rq", lengthscales=ls, alpha=alpha, std_sim=std_sim, std_err=std_err,
                     mean_sim=mean_sim, mean_err=mean_err, noise_sim=noise, noise_real=noise, fit=False)


def forrester() -> Problem:
    return Problem(
        "forrester", [(0.0, 1.0)], fn.forrester_real, fn.forrester_sim, -6.020740055767083,
        _spec([0.33], 0.25, 4.1, 3.1, 5.2, -4.8), argmin=[0.7572487144081974],
        description="Forrester, low fidelity 0.5 f + 10(x-0.5) + 5 with its minimum in the wrong basin",
    )


def currin() -> Problem:
    return Problem(
        "currin", [(0.0, 1.0), (0.0, 1.0)], fn.currin_real, fn.currin_sim, -13.798722044728438,
        _spec([0.22, 0.63], 0.4, 2.6, 0.21, -7.5, -0.09), argmin=[0.2166666, 0.0],
        description="negated Currin exponential (maximized in the MF literature), Xiong et al. low fidelity",
    )


def park() -> Problem:
    return Problem(
        "park", [(0.0, 1.0)] * 4, fn.park_real, fn.park_sim, -25.589254158867116,
        _spec([1.0, 1.0, 1.0, 1.0], 1.0, 5.0, 0.62, -9.6, 0.62), argmin=[1.0, 1.0, 1.0, 1.0],
        description="negated Park function 1 with (x2 + x3^2) as in the reference",
    )


def branin() -> Problem:
    return Problem(
        "branin", [(-5.0, 10.0), (0.0, 15.0)], fn.branin_real, fn.branin_sim, 0.39788735772973816,
        _spec([4.1, 14.3], 0.25, 60.0, 72.0, 13.8, 40.6), argmin=[np.pi, 2.275],
        description="Branin with the medium fidelity of the MF Branin as the sim source",
    )


def hartmann3() -> Problem:
    return Problem(
        "hartmann3", [(0.0, 1.0)] * 3, fn.hartmann3_real, fn.hartmann3_sim, -3.862779787332721,
        _spec([0.72, 0.18, 0.11], 2.6, 0.97, 0.06, -0.97, 0.008), argmin=[0.114614, 0.555649, 0.852547],
        description="Hartmann-3 as a minimization (emukit codes the negation); sim uses alpha + 2 delta",
    )


# The truth tests: the same real function, a simulation that is right about the optimum and one that is wrong
# everywhere. No offline hyperparameters: they use the library default model (ModelSpec(), MAP-fitted), as a
# new problem would.
_ST_OPT, _ST_X = -78.33233140754282, [-2.903534027771178] * 2


def truth_biased() -> Problem:
    return Problem(
        "truth-biased", [(-5.0, 5.0)] * 2, fn.styblinski_tang, fn.nearly_right_sim, _ST_OPT, ModelSpec(),
        argmin=list(_ST_X),
        description="truth test: Styblinski-Tang, sim = real + a small smooth bias (its minimizer's real regret "
                    "is 0.003)",
    )


def truth_unrelated() -> Problem:
    return Problem(
        "truth-unrelated", [(-5.0, 5.0)] * 2, fn.styblinski_tang, fn.unrelated_sim, _ST_OPT, ModelSpec(),
        argmin=list(_ST_X),
        description="truth test: Styblinski-Tang, sim = an unrelated wave (its minimizer's real regret is 129)",
    )


def gp_prior(dim: int, seed: int = 0) -> Problem:
    sample = GPPriorSample(dim, seed)
    bounds = [(0.0, 1.0)] * dim
    opt, xopt = dense_minimum(sample.real, bounds, n=20_000 if dim == 1 else 40_000)
    spec = ModelSpec(kernel="rq", lengthscales=[LENGTHSCALE] * dim, alpha=ALPHA, std_sim=STD_SIM, std_err=STD_ERR,
                     mean_sim=0.0, mean_err=0.0, noise_sim=0.001, noise_real=0.05, fit=False)
    return Problem(f"gp-prior-{dim}d" + (f"@{seed}" if seed else ""), bounds, sample.real, sample.sim, opt, spec,
                   argmin=xopt.tolist(), description=f"MF-GP prior sample (mfES settings), {dim}-D, seed {seed}")


BUILTIN: dict[str, Callable[[], Problem]] = {
    "forrester": forrester,
    "currin": currin,
    "park": park,
    "branin": branin,
    "hartmann3": hartmann3,
    "gp-prior-1d": lambda: gp_prior(1),
    "gp-prior-2d": lambda: gp_prior(2),
    "truth-biased": truth_biased,
    "truth-unrelated": truth_unrelated,
}


def _check_user_problem(obj: object, spec: str) -> object:
    for attr in ("bounds", "costs"):
        if not hasattr(obj, attr):
            raise ConfigError(f"problem {spec!r}: the object has no {attr!r} attribute")
    if not callable(obj):
        raise ConfigError(f"problem {spec!r}: the object is not callable as problem(x, source)")
    try:
        b = np.asarray(obj.bounds, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"problem {spec!r}: bounds must be a list of (low, high), got {obj.bounds!r}") from exc
    if b.ndim != 2 or b.shape[1] != 2 or not np.all(np.isfinite(b)) or np.any(b[:, 0] >= b[:, 1]):
        raise ConfigError(f"problem {spec!r}: bounds must be a list of finite (low, high) with low < high, "
                          f"got {obj.bounds!r}")
    costs = obj.costs
    if not isinstance(costs, dict) or "real" not in costs or not set(costs) <= {"sim", "real"}:
        raise ConfigError(f"problem {spec!r}: costs must be a dict with 'real' (and optionally 'sim'), got {costs!r}")
    for k, v in costs.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
            raise ConfigError(f"problem {spec!r}: cost of {k!r} must be a finite number > 0, got {v!r}")
    return obj


def load_problem(spec: str) -> object:
    """A built-in problem by name (``forrester``, ``gp-prior-2d@3`` ...) or a user object ``module:attr``.

    A user object needs ``bounds``, ``costs`` and ``__call__(x, source)``; ``optimum`` (the real minimum,
    for regret) and ``model`` (a ModelSpec or its dict) are optional. If ``attr`` names a function or
    class without ``bounds``, it is called without arguments to build the problem.
    """
    if ":" in spec:
        modname, _, attr = spec.partition(":")
        try:
            mod = importlib.import_module(modname)
        except ImportError as exc:
            raise ConfigError(f"problem {spec!r}: cannot import module {modname!r} ({exc})") from exc
        try:
            obj = getattr(mod, attr)
        except AttributeError as exc:
            raise ConfigError(f"problem {spec!r}: module {modname!r} has no attribute {attr!r}") from exc
        if not hasattr(obj, "bounds") and callable(obj):
            obj = obj()
        return _check_user_problem(obj, spec)
    name, _, seed = spec.partition("@")
    if name in ("gp-prior-1d", "gp-prior-2d") and seed:
        if not seed.isdigit():
            raise ConfigError(f"problem {spec!r}: the seed after '@' must be a non-negative integer")
        return gp_prior(int(name[9]), int(seed))
    if name not in BUILTIN or seed:
        raise ConfigError(f"unknown problem {spec!r}; built-in: {', '.join(BUILTIN)} (or module:attr)")
    return BUILTIN[name]()
