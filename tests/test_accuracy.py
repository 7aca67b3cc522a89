"""The error-against-run-time helpers on points whose answer is known by construction."""

import math

import numpy as np
import pytest

from jaxsph.studies.accuracy import convergence_order, pareto_front


def test_pareto_front_keeps_exactly_the_points_nothing_beats_in_both():
    cost = [4.0, 1.0, 3.0, 2.0, 5.0, 0.5]
    error = [1.0, 5.0, 4.0, 3.0, 1.0, np.nan]  # 2: beaten by 3 (cheaper, smaller error)
    # by increasing cost: 1 (5.0), 3 (3.0), 0 (1.0); 4 only ties 0's error at a higher cost;
    # 5 is cheapest but its error is not a number
    assert pareto_front(cost, error).tolist() == [1, 3, 0]
    assert pareto_front([], []).tolist() == []


@pytest.mark.parametrize("order", [1.0, 2.0, 4.0])
def test_convergence_order_is_the_exponent_of_a_power_law(order):
    dt = np.array([0.1, 0.05, 0.025, 0.0125])
    # exact power law: the least-squares slope is the exponent to rounding (1e-12)
    assert convergence_order(dt, 3.0 * dt**order) == pytest.approx(order, abs=1e-12)
    # a multiplicative scatter of +-1% moves the slope by at most
    # 2 * ln(1.01/0.99) / ln(8) = 0.019 (the extremes at the two ends)
    noisy = 3.0 * dt**order * np.array([1.01, 0.99, 1.01, 0.99])
    assert convergence_order(dt, noisy) == pytest.approx(order, abs=0.02)


def test_convergence_order_needs_two_finite_positive_points():
    assert math.isnan(convergence_order([0.1], [1.0]))
    assert math.isnan(convergence_order([0.1, 0.2, 0.3], [0.0, np.nan, 1.0]))
    # the bad points are dropped, the rest still give the slope
    assert convergence_order([0.1, 0.2, 0.4, 0.8], [0.01, np.inf, 0.16, 0.64]) == pytest.approx(2.0)
