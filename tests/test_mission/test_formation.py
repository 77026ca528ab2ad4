"""Formation slots (eq. 27), slot assignment, herding tilt, parking spots."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mission.formation import (
    assign_slots,
    formation_slots,
    herding_alpha,
    herding_directions,
    parking_spots,
    tetrahedron_directions,
)
from mission.targets import flee_velocity

coords = st.floats(-500, 500, allow_nan=False)


def test_tetrahedron_is_regular_leader_above_and_balanced():
    d = tetrahedron_directions()
    np.testing.assert_allclose(d[0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(d.sum(axis=0), 0.0, atol=1e-9)
    edges = [np.linalg.norm(d[i] - d[j]) for i, j in itertools.combinations(range(4), 2)]
    np.testing.assert_allclose(edges, np.sqrt(8 / 3), rtol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.tuples(coords, coords, coords), st.floats(0.5, 10))
def test_slots_lie_on_sphere_and_translate_with_target(t, rho):
    target = np.array(t)
    slots = formation_slots(target, tetrahedron_directions(), rho)
    np.testing.assert_allclose(np.linalg.norm(slots - target, axis=1), rho, rtol=1e-9)
    shift = np.array([12.5, -3.0, 7.0])
    np.testing.assert_allclose(
        formation_slots(target + shift, tetrahedron_directions(), rho), slots + shift, atol=1e-9
    )
    assert slots[0][2] == pytest.approx(target[2] + rho)


def test_slots_vectorised_over_targets():
    targets = np.array([[0.0, 0, 10], [5.0, 5, 5]])
    s = formation_slots(targets, tetrahedron_directions(), 3.0)
    assert s.shape == (2, 4, 3)
    np.testing.assert_allclose(s[1], formation_slots(targets[1], tetrahedron_directions(), 3.0))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 4))
def test_assignment_minimises_total_path_length(seed, m):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-50, 50, (m, 3))
    slots = formation_slots(rng.uniform(-5, 5, 3), tetrahedron_directions(), 3.0)
    got = assign_slots(pos, slots)
    assert len(set(got.tolist())) == m
    total = np.linalg.norm(pos - slots[got], axis=1).sum()
    best = min(
        np.linalg.norm(pos - slots[list(p)], axis=1).sum()
        for p in itertools.permutations(range(4), m)
    )
    assert total == pytest.approx(best)


def test_assignment_trivial_case_keeps_members_at_their_own_slots():
    slots = formation_slots(np.zeros(3), tetrahedron_directions(), 3.0)
    order = np.array([2, 0, 3, 1])
    np.testing.assert_array_equal(assign_slots(slots[order] + 0.1, slots), order)


@pytest.mark.parametrize(
    "disp", [[30.0, 0, 0], [-20.0, -20.0, -2.0], [0.0, 0.0, -15.0], [0.0, 0, 8.0], [3.0, 4, 0]]
)
def test_herding_slots_stay_on_sphere_and_make_the_target_flee_to_the_spot(disp):
    disp = np.array(disp)
    alpha = herding_alpha(disp, 0.35, 10.0)
    dirs = herding_directions(tetrahedron_directions(), disp, alpha)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, rtol=1e-12)
    target = np.array([50.0, 50.0, 20.0])
    v, _ = flee_velocity(target[None], target + 3.0 * dirs, 5.0, 8.0)
    assert np.linalg.norm(v) > 0.5
    cos = v[0] @ disp / (np.linalg.norm(v) * np.linalg.norm(disp))
    assert cos > 0.95


def test_herding_is_balanced_at_the_spot():
    dirs = herding_directions(tetrahedron_directions(), np.zeros(3), 0.3)
    np.testing.assert_allclose(dirs, tetrahedron_directions())
    v, sensed = flee_velocity(np.zeros((1, 3)), 3.0 * dirs, 5.0, 8.0)
    assert sensed[0]
    np.testing.assert_allclose(v, 0.0, atol=1e-9)


def test_herding_alpha_saturates():
    a = herding_alpha(np.array([[0.0, 0, 0], [5.0, 0, 0], [40.0, 0, 0]]), 0.35, 10.0)
    np.testing.assert_allclose(a, [0.0, 0.175, 0.35])


@pytest.mark.parametrize("count", [1, 2, 3, 4, 7])
def test_parking_spots_apart_and_inside(count):
    lo, hi = np.array([-10.0, -10.0, 0.0]), np.array([210.0, 210.0, 90.0])
    spots = parking_spots(np.array([0.0, 0.0, 5.0]), count, 8.0, lo, hi, 4.0)
    assert spots.shape == (count, 3)
    assert np.all(spots >= lo + 4.0 - 1e-9) and np.all(spots <= hi - 4.0 + 1e-9)
    for a, b in itertools.combinations(spots, 2):
        assert np.linalg.norm(a - b) >= 8.0 - 1e-9
    assert np.all(np.linalg.norm(spots - [0, 0, 5], axis=1) <= 8.0 * (1 + np.sqrt(count)))


def test_two_parking_spots_symmetric_about_an_open_endpoint():
    spots = parking_spots(
        np.array([100.0, 100.0, 5.0]), 2, 8.0, np.zeros(3), np.full(3, 200.0), 4.0
    )
    np.testing.assert_allclose(spots.mean(axis=0), [100.0, 100.0, 5.0])
