"""Cost eq. 23-26 and the choice of the cheapest helpers."""

import numpy as np
import pytest

from mission.allocation import CostWeights, allocation_cost, select_lowest


def test_cost_matches_hand_computed_values():
    w = CostWeights(k1=2.0, k2=0.0, k3=0.5, k4=3.0, k5=4.0, gamma=1.5, epsilon=2.0)
    p = np.array([[3.0, 4.0, 12.0], [0.0, 0.0, 1.0]])  # distances 13 and 1 from the origin
    c = allocation_cost(p, np.zeros(3), 3.0, np.array([18.0, 20.0]), 16.0, w, None)
    g = np.array(
        [0.5 * np.pi * 9 + 3 * 16 + 4 * (18 - 16), 0.5 * np.pi * 9 + 3 * 16 + 4 * (20 - 16)]
    )
    np.testing.assert_allclose(c, 1.5 * 2.0 * np.array([13.0, 1.0]) + 2.0 * g)


def test_paper_defaults_give_distance_plus_46_27():
    c = allocation_cost(
        np.array([[10.0, 0.0, 0.0]]), np.zeros(3), 3.0, 18.0, 16.0, CostWeights(k2=0.0), None
    )
    assert c[0] == pytest.approx(10.0 + np.pi * 9 + 16 + 2)


def test_random_term_is_uniform_in_1_to_distance_and_seeded():
    w = CostWeights(k1=0.0, k3=0.0, k4=0.0, k5=0.0, k2=1.0)
    p = np.tile([[0.0, 0.0, 50.0]], (2000, 1))
    a = allocation_cost(p, np.zeros(3), 3.0, 18.0, 16.0, w, np.random.default_rng(7))
    b = allocation_cost(p, np.zeros(3), 3.0, 18.0, 16.0, w, np.random.default_rng(7))
    c = allocation_cost(p, np.zeros(3), 3.0, 18.0, 16.0, w, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.min() >= 1.0 and a.max() <= 50.0
    assert a.mean() == pytest.approx(25.5, abs=1.0)
    expected = np.random.default_rng(7).uniform(1.0, np.full(2000, 50.0))
    np.testing.assert_array_equal(a, expected)


def test_random_term_requires_a_generator():
    with pytest.raises(ValueError, match="rng"):
        allocation_cost(np.zeros((1, 3)), np.ones(3), 3.0, 18.0, 16.0, CostWeights(), None)


def test_select_lowest_picks_cheapest_with_index_tiebreak():
    cand = np.array([7, 3, 5, 9, 1])
    costs = np.array([4.0, 1.0, 4.0, 0.5, 9.0])
    np.testing.assert_array_equal(select_lowest(cand, costs, 3), [9, 3, 5])
    np.testing.assert_array_equal(select_lowest(cand[:2], costs[:2], 3), [3, 7])
