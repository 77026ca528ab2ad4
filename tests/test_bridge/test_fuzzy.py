"""The completed Sugeno rule base: paper rules kept, origin, odd symmetry, firing, interpolation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from bridge.fuzzy import (
    DEFAULT_RULES,
    RuleBase,
    memberships,
    position_ref,
    sugeno,
    sugeno_interp,
)

R = DEFAULT_RULES
finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)


def _term(names: tuple[str, ...], name: str) -> int:
    return names.index(name)


def test_the_papers_four_rules_are_in_the_table() -> None:
    d, c = R.distance_names, R.closing_names
    t = R.table
    for speed in ("slow", "closing fast", "opening fast"):
        assert t[_term(d, "far"), _term(c, speed)] == 0.5
    assert t[_term(d, "middle"), _term(c, "closing fast")] == 0.3
    assert t[_term(d, "close"), _term(c, "closing fast")] == -0.5
    assert t[_term(d, "close"), _term(c, "slow")] == 0.0
    assert t[_term(d, "middle"), _term(c, "slow")] == 0.5  # the rule the print leaves out


@pytest.mark.parametrize("method", ["interp", "sugeno"])
def test_origin_gives_exactly_zero(method: str) -> None:
    out = position_ref(R, np.zeros(3), np.zeros(3), method)  # type: ignore[arg-type]
    assert np.all(out == 0.0)


@given(st.lists(st.tuples(finite, finite), min_size=1, max_size=20))
def test_output_is_odd_in_the_error_and_bounded(pairs: list[tuple[float, float]]) -> None:
    e, de = np.array(pairs).T
    ref = position_ref(R, e, de)
    np.testing.assert_array_equal(position_ref(R, -e, -de), -ref)
    assert np.all(np.abs(ref) <= 0.5)


def test_every_input_fires_rules_with_total_strength_one() -> None:
    rng = np.random.default_rng(0)
    d = np.concatenate([[0.0, 1e-12, 1.5, 3.2, 50.0, 1e9, np.inf], rng.uniform(0, 100, 500)])
    c = np.concatenate([[0.0, -1e9, 1e9, -np.inf, np.inf, 20.0, -20.0], rng.normal(0, 15, 500)])
    total = memberships(R, d, c).sum(axis=(1, 2))
    np.testing.assert_allclose(total, 1.0, rtol=0, atol=1e-12)


def test_interpolated_surface_matches_the_rule_base() -> None:
    rng = np.random.default_rng(1)
    d = np.concatenate([R.distance_m, rng.uniform(0, 80, 5000), rng.exponential(2, 2000)])
    c = np.concatenate(
        [R.closing_mps[: R.distance_m.size], rng.normal(0, 12, 5000), rng.normal(0, 2, 2000)]
    )
    np.testing.assert_allclose(sugeno_interp(R, d, c), sugeno(R, d, c), rtol=0, atol=1e-12)


def test_small_errors_see_a_linear_pd_law() -> None:
    # the origin cell is exactly linear: ref = 0.25 e + e' / 3 (no steady-state error)
    rng = np.random.default_rng(2)
    e = rng.uniform(-1.4, 1.4, 200)
    de = rng.uniform(-1.4, 1.4, 200) * 0.5
    closing = -np.sign(e) * de
    inside = (closing >= 0) & (closing <= 1.5)
    np.testing.assert_allclose(
        position_ref(R, e, de)[inside], 0.25 * e[inside] + de[inside] / 3.0, atol=1e-12
    )


def test_continuous_through_zero_error() -> None:
    de = np.linspace(-10, 10, 41)
    left = position_ref(R, np.full_like(de, -1e-9), de)
    right = position_ref(R, np.full_like(de, 1e-9), de)
    np.testing.assert_allclose(left, right, atol=1e-9)


def test_braking_from_speed_near_the_setpoint() -> None:
    # 5 m short of the setpoint, closing at 10 m/s: brake hard; at 1 m/s: accelerate
    assert position_ref(R, np.array([5.0]), np.array([-10.0]))[0] == -0.5
    assert position_ref(R, np.array([5.0]), np.array([-1.0]))[0] > 0.3


def test_rule_base_rejects_a_row_that_breaks_continuity() -> None:
    table = R.table.copy()
    table[0, 0] = 0.4
    with pytest.raises(ValueError, match="odd"):
        RuleBase(R.distance_m, R.closing_mps, table, R.distance_names, R.closing_names)
