"""spec_in_gp_units for the log transform against the explicit delta-method formulas (bo/cost_transform.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mfgait.bo.cost_transform import spec_in_gp_units
from mfgait.bo.spec import ModelSpec


def _oracle(mu_sim: float, c_real: float, s: ModelSpec) -> dict[str, float]:
    """log mu_sim, log(c_real / mu_sim), and every std divided by the real level c_real."""
    return {"mean_sim": math.log(mu_sim), "mean_err": math.log(c_real / mu_sim), "std_sim": s.std_sim / c_real,
            "std_err": s.std_err / c_real, "noise_sim": s.noise_sim / c_real, "noise_real": s.noise_real / c_real}


def test_negative_mean_err_maps_to_a_real_level_below_the_simulation() -> None:
    """The shipped calibration after the gait retune: the proxy is cheaper than the simulation (mu_eps < 0)."""
    s = ModelSpec(std_sim=0.832 * 0.128, std_err=0.555 * 0.128, mean_sim=0.0488, mean_err=-0.0159,
                  noise_sim=0.00215, noise_real=0.00112)
    g = spec_in_gp_units("log", s, np.zeros(0), np.zeros(0))
    want = _oracle(0.0488, 0.0488 - 0.0159, s)
    for key, value in want.items():
        assert getattr(g, key) == pytest.approx(value, rel=1e-12), key
    assert g.mean_err < 0 and math.exp(g.mean_sim + g.mean_err) == pytest.approx(0.0329)
    # data do not move the levels when the spec's means are positive
    h = spec_in_gp_units("log", s, np.array([0, 1]), np.array([0.2, 0.9]))
    assert h.mean_err == pytest.approx(want["mean_err"]) and h.std_sim == pytest.approx(want["std_sim"])


def test_non_positive_real_mean_without_data_takes_the_simulation_level() -> None:
    """mean_sim + mean_err <= 0 (hand-set) and no data yet: the real level is the simulation's, not 1.

    Before, c_real was 1: mean_err = log(1 / 0.05) = +3.0 claimed a real cost 20 times the simulation's and
    every std was left in cost units (divided by 1)."""
    s = ModelSpec(std_sim=0.03, std_err=0.02, mean_sim=0.05, mean_err=-0.06, noise_sim=0.001, noise_real=0.002)
    g = spec_in_gp_units("log", s, np.zeros(0), np.zeros(0))
    for key, value in _oracle(0.05, 0.05, s).items():
        assert getattr(g, key) == pytest.approx(value, rel=1e-12), key
    # with real data the observed real median is the level
    g = spec_in_gp_units("log", s, np.array([0, 1, 1, 1]), np.array([0.05, 0.02, 0.03, 0.04]))
    for key, value in _oracle(0.05, 0.03, s).items():
        assert getattr(g, key) == pytest.approx(value, rel=1e-12), key


@pytest.mark.parametrize("name", ["identity", "log"])
def test_band_of_moments_against_scipy_and_monte_carlo(name) -> None:
    """The displayed median and 90 % band: from the latent N(m, v) (band) and from the cost-unit moments that
    a study stores (band_of_moments), against scipy's normal / log-normal quantiles and a Monte Carlo draw."""
    from scipy.stats import lognorm, norm

    from mfgait.bo.cost_transform import band, band_of_moments, to_cost

    m, v = -2.6, 1.7  # a wide log-normal: its mean and std lie far in the tail
    b = band(name, np.array(m), np.array(v))
    dist = norm(m, math.sqrt(v)) if name == "identity" else lognorm(s=math.sqrt(v), scale=math.exp(m))
    assert [float(b[k]) for k in ("median", "lower", "upper")] == pytest.approx(
        [dist.median(), dist.ppf(0.05), dist.ppf(0.95)], rel=1e-12)
    c = to_cost(name, np.array(m), np.array(v))
    assert band_of_moments(name, float(c["mean"]), float(c["std"])) == pytest.approx(
        (dist.median(), dist.ppf(0.05), dist.ppf(0.95)), rel=1e-9)
    draws = dist.rvs(size=400_000, random_state=np.random.default_rng(3))
    assert np.quantile(draws, [0.05, 0.5, 0.95]) == pytest.approx([dist.ppf(0.05), dist.median(), dist.ppf(0.95)],
                                                                  rel=0.02, abs=1e-3)
    if name == "log":
        assert float(c["mean"]) > 2 * dist.median()  # the mean is pulled into the tail
        assert band_of_moments("log", -1.0, 0.5) is None  # a log-normal's mean is positive
