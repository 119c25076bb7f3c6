"""Benchmark problems: formulas against scalar re-implementations of the references, optima by dense search."""

import math

import numpy as np
import pytest

from mfgait.bench import BUILTIN, dense_minimum, load_problem
from mfgait.bench.gp_prior import GPPriorSample
from mfgait.errors import ConfigError

RNG = np.random.default_rng(42)


# ----- scalar references, written from the published formulas (one point at a time, plain math)
def forrester_ref(x):
    return (6 * x - 2) ** 2 * math.sin(12 * x - 4)


def forrester_low_ref(x):  # A f + B (x - 0.5) - C with A = 0.5, B = 10, C = -5
    return 0.5 * forrester_ref(x) + 10 * (x - 0.5) - (-5)


def currin_ref(x1, x2):
    factor = 1 - math.exp(-1 / (2 * x2)) if x2 > 0 else 1.0
    return factor * (2300 * x1**3 + 1900 * x1**2 + 2092 * x1 + 60) / (100 * x1**3 + 500 * x1**2 + 4 * x1 + 20)


def currin_low_ref(x1, x2):
    lo = max(0.0, x2 - 0.05)
    return 0.25 * (currin_ref(x1 + 0.05, x2 + 0.05) + currin_ref(x1 + 0.05, lo)
                   + currin_ref(x1 - 0.05, x2 + 0.05) + currin_ref(x1 - 0.05, lo))


def park_ref(x1, x2, x3, x4):  # Park (1991) function 1, as printed (x1 > 0)
    return x1 / 2 * (math.sqrt(1 + (x2 + x3**2) * x4 / x1**2) - 1) + (x1 + 3 * x4) * math.exp(1 + math.sin(x3))


def park_low_ref(x1, x2, x3, x4):
    return (1 + math.sin(x1) / 10) * park_ref(x1, x2, x3, x4) - 2 * x1 + x2**2 + x3**2 + 0.5


def branin_ref(x1, x2):
    a, b, c, r, s, t = 1, 5.1 / (4 * math.pi**2), 5 / math.pi, 6, 10, 1 / (8 * math.pi)
    return a * (x2 - b * x1**2 + c * x1 - r) ** 2 + s * (1 - t) * math.cos(x1) + s


def hartmann3_ref(x, alpha=(1.0, 1.2, 3.0, 3.2)):
    A = [[3, 10, 30], [0.1, 10, 35], [3, 10, 30], [0.1, 10, 35]]
    P = [[0.3689, 0.1170, 0.2673], [0.4699, 0.4387, 0.7470], [0.1091, 0.8732, 0.5547], [0.0381, 0.5743, 0.8828]]
    return -sum(alpha[i] * math.exp(-sum(A[i][j] * (x[j] - P[i][j]) ** 2 for j in range(3))) for i in range(4))


def _points(problem, n=200):
    b = np.asarray(problem.bounds)
    return b[:, 0] + RNG.random((n, b.shape[0])) * (b[:, 1] - b[:, 0])


CASES = {
    "forrester": (lambda x: forrester_ref(x[0]), lambda x: forrester_low_ref(x[0])),
    "currin": (lambda x: -currin_ref(*x), lambda x: -currin_low_ref(*x)),
    "park": (lambda x: -park_ref(*x), lambda x: -park_low_ref(*x)),
    "branin": (lambda x: branin_ref(*x),
               lambda x: 10 * math.sqrt(branin_ref(x[0] - 2, x[1] - 2)) + 2 * (x[0] - 0.5) - 3 * (3 * x[1] - 1) - 1),
    "hartmann3": (hartmann3_ref, lambda x: hartmann3_ref(x, (1.02, 1.18, 2.8, 3.4))),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_formulas_match_scalar_references(name):
    p = BUILTIN[name]()
    real_ref, sim_ref = CASES[name]
    X = _points(p)
    if name == "park":
        X[:, 0] = np.maximum(X[:, 0], 1e-3)  # the printed formula divides by x1
    np.testing.assert_allclose(p.evaluate(X, "real"), [real_ref(x) for x in X], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(p.evaluate(X, "sim"), [sim_ref(x) for x in X], rtol=1e-12, atol=1e-12)
    assert p(X[0], "real") == pytest.approx(real_ref(X[0]), rel=1e-12)


def test_park_uses_x3_squared_not_emukits_x2_plus_x3():
    p = BUILTIN["park"]()
    x = np.array([0.3, 0.2, 0.9, 0.7])
    emukit = -(x[0] / 2 * (math.sqrt(1 + (x[1] + x[2]) * x[3] / x[0] ** 2) - 1)
               + (x[0] + 3 * x[3]) * math.exp(1 + math.sin(x[2])))
    assert abs(p(x, "real") - emukit) > 1e-2
    assert p(np.array([0.0, 0.5, 0.5, 0.5]), "real") == pytest.approx(
        -park_ref(1e-9, 0.5, 0.5, 0.5), rel=1e-6)  # continuous at x1 = 0


def test_known_literature_optima():
    assert BUILTIN["forrester"]().optimum == pytest.approx(-6.020740, abs=1e-6)
    assert BUILTIN["branin"]().optimum == pytest.approx(0.397887, abs=1e-6)
    assert BUILTIN["hartmann3"]().optimum == pytest.approx(-3.86278, abs=1e-5)
    for x in ([-math.pi, 12.275], [math.pi, 2.275], [9.42478, 2.475]):  # Branin's three minimizers
        assert branin_ref(*x) == pytest.approx(0.397887, abs=1e-5)


@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_optimum_by_dense_search(name):
    p = BUILTIN[name]()
    d = len(p.bounds)
    value, x = dense_minimum(p.f_real, p.bounds, n={1: 100_000, 2: 250_000, 3: 216_000}.get(d, 200_000), seed=7)
    # the stated optimum is attained (at argmin) and no dense-search point is below it
    assert value >= p.optimum - 1e-7 * max(1.0, abs(p.optimum))
    assert value == pytest.approx(p.optimum, abs=1e-6 * max(1.0, abs(p.optimum)))
    assert p(np.asarray(p.argmin), "real") == pytest.approx(p.optimum, abs=1e-5 * max(1.0, abs(p.optimum)))
    b = np.asarray(p.bounds)
    assert np.all(x >= b[:, 0]) and np.all(x <= b[:, 1])


def test_forrester_low_fidelity_is_in_the_wrong_basin():
    p = BUILTIN["forrester"]()
    _, x_sim = dense_minimum(p.f_sim, p.bounds, n=100_000)
    assert x_sim[0] < 0.2 and abs(p.argmin[0] - 0.7572) < 1e-3
    assert p(x_sim, "real") > p.optimum + 5


def test_gp_prior_samples_are_seeded_and_have_the_prior_covariance():
    a, b, c = GPPriorSample(1, 3), GPPriorSample(1, 3), GPPriorSample(1, 4)
    x = np.linspace(0, 1, 17)[:, None]
    np.testing.assert_array_equal(a.real(x), b.real(x))
    assert not np.allclose(a.real(x), c.real(x))
    # at the grid nodes the spline passes through the sampled values
    np.testing.assert_allclose(a.real(a.axis[:, None]), a.grid_values["real"], atol=1e-10)
    # over many seeds: Var f_real = 0.6^2 + 0.8^2 = 1, Cov(f_sim, f_real) = 0.36, RQ correlation at 0.2
    samples = [GPPriorSample(1, k, grid=21).grid_values for k in range(800)]
    s = np.array([g["sim"] for g in samples])
    r = np.array([g["real"] for g in samples])
    i, j = 4, 8  # x = 0.2, 0.4 (tolerances: about 4 standard errors)
    assert np.var(r[:, i]) == pytest.approx(1.0, abs=0.25)
    assert np.mean(s[:, i] * r[:, i]) == pytest.approx(0.36, abs=0.12)
    rq_at_02 = (1 + 1.0 / (2 * 0.25)) ** -0.25  # r = 0.2/0.2 = 1
    assert np.mean(r[:, i] * r[:, j]) == pytest.approx(rq_at_02, abs=0.17)
    assert np.mean(s[:, i] * s[:, j]) == pytest.approx(0.36 * rq_at_02, abs=0.1)


def test_gp_prior_2d_problem_and_seed_syntax():
    p = load_problem("gp-prior-2d@5")
    assert p.name == "gp-prior-2d@5" and len(p.bounds) == 2
    assert p.model.std_sim == pytest.approx(0.6) and p.model.std_err == pytest.approx(0.8)
    assert p.model.noise_sim == 0.001 and p.model.noise_real == 0.05


class _UserProblem:
    bounds = [(0.0, 2.0)]
    costs = {"sim": 1.0, "real": 4.0}
    optimum = 0.0

    def __call__(self, x, source):
        return float((x[0] - 1.0) ** 2 + (0.1 if source == "sim" else 0.0))


USER = _UserProblem()
NO_BOUNDS = object()


def test_load_user_problem_and_errors():
    p = load_problem("test_bench_problems:USER")
    assert p is USER
    assert load_problem("test_bench_problems:_UserProblem").costs == {"sim": 1.0, "real": 4.0}
    for bad, msg in [("no_such_problem", "unknown problem"), ("no_such_module_xyz:obj", "cannot import"),
                     ("test_bench_problems:MISSING", "no attribute"),
                     ("test_bench_problems:NO_BOUNDS", "no 'bounds'"), ("gp-prior-2d@x", "seed")]:
        with pytest.raises(ConfigError, match=msg):
            load_problem(bad)


def test_truth_tests_sim_right_and_wrong_about_the_optimum():
    """The nearly-right simulation's minimizer is (almost) the real one; the unrelated one's is far off."""
    right, wrong = BUILTIN["truth-biased"](), BUILTIN["truth-unrelated"]()
    x = np.random.default_rng(0).uniform(-5, 5, (4000, 2))
    ref = 0.5 * np.sum(x**4 - 16 * x**2 + 5 * x, axis=1)  # Styblinski-Tang, written out
    np.testing.assert_allclose(right.evaluate(x, "real"), ref, rtol=1e-12, atol=1e-10)
    bias = right.evaluate(x, "sim") - ref
    assert 1.0 <= bias.min() and bias.max() <= 5.0 and np.std(bias) < 0.05 * np.std(ref)
    _, x_right = dense_minimum(right.f_sim, right.bounds)
    _, x_wrong = dense_minimum(wrong.f_sim, wrong.bounds)
    assert right(x_right, "real") - right.optimum < 0.01
    assert wrong(x_wrong, "real") - wrong.optimum > 100
    assert abs(np.corrcoef(ref, wrong.evaluate(x, "sim"))[0, 1]) < 0.3
    assert right.model.fit and wrong.model.fit  # the default model, no offline hyperparameters
