"""Streaming filters == offline filters == their formulas (brute force per window)."""

import math

import numpy as np
import pytest

from mfgait.gait.filters import (
    DECAY,
    HOLD,
    INTEGRATE,
    HalfLifeIntegrator,
    MeanFilter,
    WLBFSlope,
    half_life_factor,
    half_life_integrate,
    mean_filter,
    sharp_deadband,
    sharp_deadband_array,
    smooth_deadband,
    smooth_deadband_array,
    wlbf_slope,
)


def test_smooth_deadband_formula_and_c1():
    r = 0.05
    for x in np.linspace(-0.3, 0.3, 601):
        want = math.copysign(x * x / (4 * r), x) if abs(x) < 2 * r else x - math.copysign(r, x)
        assert smooth_deadband(float(x), r) == pytest.approx(want, abs=1e-15)
    assert smooth_deadband(r, r) == pytest.approx(0.25 * r)
    assert smooth_deadband(2 * r, r) == pytest.approx(r)
    assert smooth_deadband(-2 * r, r) == pytest.approx(-r)
    # C1 at |x| = 2r: one-sided slopes both 1
    h = 1e-7
    left = (smooth_deadband(2 * r, r) - smooth_deadband(2 * r - h, r)) / h
    right = (smooth_deadband(2 * r + h, r) - smooth_deadband(2 * r, r)) / h
    assert left == pytest.approx(1.0, abs=1e-5) and right == pytest.approx(1.0, abs=1e-5)
    x = np.linspace(-0.3, 0.3, 601)
    assert smooth_deadband_array(x, r) == pytest.approx([smooth_deadband(float(v), r) for v in x], abs=1e-15)
    assert smooth_deadband(0.123, 0.0) == 0.123
    assert smooth_deadband_array(x, 0.0) == pytest.approx(x)


def test_sharp_deadband():
    r = 0.1
    assert sharp_deadband(0.05, r) == 0.0
    assert sharp_deadband(-0.099, r) == 0.0
    assert sharp_deadband(0.3, r) == pytest.approx(0.2)
    assert sharp_deadband(-0.3, r) == pytest.approx(-0.2)
    x = np.linspace(-0.5, 0.5, 101)
    assert sharp_deadband_array(x, r) == pytest.approx([sharp_deadband(float(v), r) for v in x])


@pytest.mark.parametrize("n", [1, 2, 10, 35])
def test_mean_filter_online_offline_bruteforce(n):
    rng = np.random.default_rng(n)
    x = rng.normal(size=400) + 5.0
    f = MeanFilter(n)
    online = np.array([f.update(float(v)) for v in x])
    offline = mean_filter(x, n)
    brute = np.array([x[max(0, k - n + 1) : k + 1].mean() for k in range(x.size)])
    assert online == pytest.approx(brute, abs=1e-12)
    assert offline == pytest.approx(brute, abs=1e-12)
    f.reset()
    assert f.update(2.0) == 2.0


@pytest.mark.parametrize("n", [2, 3, 10, 35])
def test_wlbf_slope_online_offline_polyfit(n):
    rng = np.random.default_rng(10 + n)
    dt = 0.01
    x = np.cumsum(rng.normal(size=300)) * 0.01 + 3.0
    t = np.arange(x.size) * dt
    f = WLBFSlope(n, dt)
    online = np.array([f.update(float(v)) for v in x])
    offline = wlbf_slope(x, n, dt=dt)
    offline_t = wlbf_slope(x, n, t=t + 100.0)  # time origin must not matter
    brute = np.zeros(x.size)
    for k in range(1, x.size):
        s = max(0, k - n + 1)
        brute[k] = np.polyfit(t[s : k + 1], x[s : k + 1], 1)[0]
    assert online == pytest.approx(brute, abs=1e-8)
    assert offline == pytest.approx(brute, abs=1e-8)
    assert offline_t == pytest.approx(brute, abs=1e-6)
    assert online[0] == 0.0


def test_wlbf_slope_exact_on_a_line_and_nonuniform_times():
    f = WLBFSlope(35, 0.01)
    for k in range(200):
        v = f.update(0.7 * k * 0.01 - 2.0)
    assert v == pytest.approx(0.7, rel=1e-10)
    t = np.cumsum(np.random.default_rng(0).uniform(0.005, 0.02, 100))
    assert wlbf_slope(-1.5 * t + 4, 20, t=t)[1:] == pytest.approx(-1.5, rel=1e-9)
    with pytest.raises(ValueError, match="exactly one"):
        wlbf_slope(t, 5)


def test_long_streams_do_not_drift():
    # running sums refreshed once per wrap: after 10^5 samples of large offset, still exact
    rng = np.random.default_rng(5)
    x = rng.normal(size=100_000) * 1e-3 + 1e3
    m, w = MeanFilter(10), WLBFSlope(35, 0.01)
    for v in x.tolist():
        mv = m.update(v)
        wv = w.update(v)
    assert mv == pytest.approx(x[-10:].mean(), abs=1e-10)
    t = np.arange(35) * 0.01
    assert wv == pytest.approx(np.polyfit(t, x[-35:], 1)[0], abs=1e-7)


def test_half_life_factor_and_saturation():
    a = half_life_factor(0.01, 5.0)
    assert a == pytest.approx(0.5 ** (1 / 500))
    it = HalfLifeIntegrator(5.0, 0.01)
    # an unfed integrator halves every half-life: integrate 1 once, then 500 zero samples
    it.update(1.0)
    for _ in range(500):
        v = it.update(0.0)
    assert v == pytest.approx(0.5, rel=1e-12)
    it.reset()
    for _ in range(20000):
        v = it.update(0.2)
    assert v == pytest.approx(0.2 / (1 - a), rel=1e-9)
    assert 0.2 / (1 - a) == pytest.approx(0.2 * 500 / math.log(2), rel=1e-2)


def test_integrator_gating_freeze_hold_decay():
    dt = 0.01
    it = HalfLifeIntegrator(2.0, dt, time_to_freeze=0.1, time_to_decay=1.0)
    a = it.a
    for _ in range(50):
        it.update(1.0, used=True)
    v = it.value
    modes = []
    values = []
    for _ in range(200):
        values.append(it.update(1.0, used=False))
        modes.append(it.mode)
    # ticks 1..10 (u <= 0.1 s) still integrate, 11..100 hold, from 101 (u > 1 s) decay
    assert modes[:10] == [INTEGRATE] * 10
    assert set(modes[10:100]) == {HOLD}
    assert set(modes[100:]) == {DECAY}
    vi = v
    for _ in range(10):
        vi = 1.0 + a * vi
    assert values[9] == pytest.approx(vi, rel=1e-12)
    assert values[99] == pytest.approx(vi, rel=1e-12)
    assert values[199] == pytest.approx(vi * a**100, rel=1e-12)
    it.update(1.0, used=True)
    assert it.mode == INTEGRATE


def test_integrator_online_equals_offline():
    rng = np.random.default_rng(7)
    dt = 0.01
    x = rng.normal(size=3000)
    # usage pattern with long gaps so all three modes occur
    used = np.ones(3000, dtype=bool)
    used[300:700] = False
    used[1000:2900] = False
    used[rng.integers(0, 3000, 50)] = True
    it = HalfLifeIntegrator(0.5, dt, 0.1, 2.0)
    online = np.array([it.update(float(v), bool(u)) for v, u in zip(x, used, strict=True)])
    offline = half_life_integrate(x, dt, 0.5, used, 0.1, 2.0)
    assert online == pytest.approx(offline, abs=1e-10)
    # and against the plain recurrence when always used
    ref = np.zeros_like(x)
    acc = 0.0
    a = half_life_factor(dt, 0.5)
    for k, v in enumerate(x):
        acc = v + a * acc
        ref[k] = acc
    assert half_life_integrate(x, dt, 0.5) == pytest.approx(ref, abs=1e-10)


def test_bad_parameters():
    with pytest.raises(ValueError):
        MeanFilter(0)
    with pytest.raises(ValueError):
        WLBFSlope(5, 0.0)
    with pytest.raises(ValueError):
        HalfLifeIntegrator(0.0, 0.01)


@pytest.mark.parametrize("half_life", [0.02, 0.5, 50.0])
def test_offline_integrator_long_runs_any_half_life(half_life):
    # long integrate runs are evaluated blockwise; compare with the plain recurrence
    x = np.random.default_rng(8).normal(size=20000) + 0.3
    a = half_life_factor(0.01, half_life)
    ref = np.empty_like(x)
    acc = 0.7
    for k, v in enumerate(x.tolist()):
        acc = v + a * acc
        ref[k] = acc
    got = half_life_integrate(x, 0.01, half_life, initial=0.7)
    assert np.all(np.isfinite(got))
    assert got == pytest.approx(ref, rel=1e-9, abs=1e-9)
