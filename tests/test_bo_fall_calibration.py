"""The real-fall calibration check (mfgait.bo.fall_calibration) against brute-force enumeration of all
outcomes, the binomial distribution (equal probabilities) and Monte Carlo (learn's warning:
tests/test_experiment_falls.py)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.stats import binom

from mfgait.bo.fall_calibration import check, upper_tail


def _enumerated_tail(p, k):
    total = 0.0
    for outcome in itertools.product((0, 1), repeat=len(p)):
        if sum(outcome) >= k:
            total += float(np.prod([pi if o else 1.0 - pi for pi, o in zip(p, outcome, strict=True)]))
    return total


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_upper_tail_matches_enumeration(seed):
    p = np.random.default_rng(seed).random(11) * 0.4
    for k in range(0, 13):
        assert upper_tail(p, k) == pytest.approx(_enumerated_tail(p, k), abs=1e-13)


def test_upper_tail_is_the_binomial_tail_for_equal_probabilities():
    for n, q in ((30, 0.05), (100, 0.03), (7, 0.5)):
        for k in range(0, n + 2):
            assert upper_tail(np.full(n, q), k) == pytest.approx(binom.sf(k - 1, n, q), rel=1e-9, abs=1e-15)


def test_upper_tail_against_monte_carlo():
    rng = np.random.default_rng(5)
    p = rng.random(60) * 0.1
    draws = (rng.random((200_000, p.size)) < p).sum(1)
    for k in (1, 3, 6, 9):
        mc = float(np.mean(draws >= k))
        assert upper_tail(p, k) == pytest.approx(mc, abs=4 * np.sqrt(mc * (1 - mc) / draws.size) + 1e-4)


def test_check_flags_falls_the_model_did_not_expect():
    calm = check(np.full(20, 0.04), np.zeros(20, bool))
    assert calm.observed == 0 and calm.p_value == 1.0 and not calm.under_predicts
    one = check(np.full(20, 0.04), np.eye(1, 20, 3, dtype=bool)[0])  # 1 fall, 0.8 expected: as predicted
    assert one.expected == pytest.approx(0.8) and not one.under_predicts
    three = check(np.full(20, 0.02), np.isin(np.arange(20), [2, 9, 15]))  # 3 falls, 0.4 expected
    assert three.under_predicts and three.p_value == pytest.approx(binom.sf(2, 20, 0.02))
    with pytest.raises(ValueError, match="2 predictions for 3 outcomes"):
        check([0.1, 0.2], [True, False, False])
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        upper_tail([0.1, 1.5], 1)
