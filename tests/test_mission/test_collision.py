"""FCL distance queries against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from mission.collision import CollisionWorld, cylinder_clearance

# One building: radius 2 m, 10 m tall (centre height 5 m), at (5, 5).
CYL = np.array([[5.0, 5.0, 5.0, 2.0]])


@pytest.mark.parametrize(
    ("point", "expected", "nearest"),
    [
        ([10.0, 5.0, 3.0], 3.0, [7.0, 5.0, 3.0]),  # beside, below the top: radial distance
        ([5.5, 5.0, 12.0], 2.0, [5.5, 5.0, 10.0]),  # above the roof: vertical distance
        ([9.0, 5.0, 13.0], 13.0**0.5, [7.0, 5.0, 10.0]),  # above and outside: roof edge
        ([5.0, 6.5, 9.6], -0.4, [5.0, 6.5, 10.0]),  # inside, nearer the roof than the wall
        ([5.0, 6.8, 5.0], -0.2, [5.0, 7.0, 5.0]),  # inside, near the wall
    ],
)
def test_sphere_cylinder_distance_matches_closed_form(
    point: list[float], expected: float, nearest: list[float]
) -> None:
    world = CollisionWorld(CYL, np.array([0.3]))
    p = np.array([point])
    dist, near, idx = world.nearest_building(p)
    assert dist[0] == pytest.approx(expected, abs=1e-4)
    assert cylinder_clearance(p, CYL)[0, 0] == pytest.approx(expected, abs=1e-12)
    assert idx[0] == 0
    assert near[0] == pytest.approx(nearest, abs=2e-3)


def test_random_points_match_closed_form_and_pick_nearest_building() -> None:
    rng = np.random.default_rng(3)
    cyl = np.array([[0.0, 0.0, 4.0, 1.5], [12.0, -3.0, 10.0, 3.0], [-8.0, 9.0, 2.5, 1.0]])
    n = 200
    p = rng.uniform([-20, -20, 0], [25, 20, 25], size=(n, 3))
    world = CollisionWorld(cyl, np.full(n, 0.3))
    dist, _, idx = world.nearest_building(p)
    closed = cylinder_clearance(p, cyl)
    np.testing.assert_allclose(dist, closed.min(axis=1), atol=2e-3, rtol=1e-4)
    assert np.mean(idx == closed.argmin(axis=1)) > 0.99


def test_buildings_within_returns_every_building_in_range() -> None:
    cyl = np.array([[0.0, 0.0, 2.0, 1.0], [10.0, 0.0, 5.0, 2.0]])
    world = CollisionWorld(cyl, np.full(2, 0.3))
    p = np.array([[4.0, 0.0, 1.0], [30.0, 0.0, 1.0]])
    veh, bld, dist, near = world.buildings_within(p, 5.0)
    assert veh.tolist() == [0, 0]
    assert bld.tolist() == [0, 1]
    np.testing.assert_allclose(dist, [3.0, 4.0], atol=1e-4)
    np.testing.assert_allclose(near, [[1.0, 0.0, 1.0], [8.0, 0.0, 1.0]], atol=1e-3)


def test_sphere_sphere_pairs_match_centre_distances() -> None:
    rng = np.random.default_rng(5)
    n = 40
    p = rng.uniform(-10, 10, size=(n, 3))
    world = CollisionWorld(np.zeros((0, 4)), np.full(n, 0.3))
    world.update(p)
    i, j, d = world.vehicle_pairs_within(4.0)
    full = np.linalg.norm(p[:, None] - p[None], axis=2)
    ei, ej = np.nonzero(np.triu(full < 4.0, k=1))
    assert (i.tolist(), j.tolist()) == (ei.tolist(), ej.tolist())
    np.testing.assert_allclose(d, full[ei, ej], rtol=1e-12)
    # After moving, the broad phase follows.
    p2 = p + rng.normal(0, 2.0, size=p.shape)
    world.update(p2)
    i2, _j2, _ = world.vehicle_pairs_within(4.0)
    full2 = np.linalg.norm(p2[:, None] - p2[None], axis=2)
    assert len(i2) == int(np.triu(full2 < 4.0, k=1).sum())


def test_no_buildings_gives_infinite_distance() -> None:
    world = CollisionWorld(np.zeros((0, 4)), np.array([0.3]))
    dist, near, idx = world.nearest_building(np.zeros((1, 3)))
    assert np.isinf(dist[0]) and np.isnan(near[0]).all() and idx[0] == -1


def test_buildings_within_prefilter_keeps_every_pair_fcl_puts_in_range() -> None:
    # Reference: FCL's distance for every (vehicle, building) pair, no broad phase.
    rng = np.random.default_rng(11)
    cyl = np.array([[0.0, 0.0, 4.0, 1.5], [12.0, -3.0, 10.0, 3.0], [-8.0, 9.0, 2.5, 1.0]])
    n = 150
    p = rng.uniform([-20, -20, 0], [25, 20, 25], size=(n, 3))
    reach = rng.uniform(0.5, 15.0, size=n)
    world = CollisionWorld(cyl, np.full(n, 0.3))
    veh, bld, dist, _ = world.buildings_within(p, reach)
    expected = []
    for v in range(n):
        for k in range(cyl.shape[0]):
            d, _, _ = CollisionWorld(cyl[k : k + 1], np.array([0.3])).nearest_building(p[v : v + 1])
            if d[0] < reach[v]:
                expected.append((v, k, d[0]))
    assert list(zip(veh.tolist(), bld.tolist(), strict=True)) == [(v, k) for v, k, _ in expected]
    np.testing.assert_allclose(dist, [d for _, _, d in expected], rtol=1e-12)
    assert len(expected) > 20  # the ranges reach buildings often enough to test something


def test_pairs_at_the_range_boundary_are_excluded() -> None:
    p = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [0.0, 3.0, 0.0]])
    world = CollisionWorld(np.zeros((0, 4)), np.full(3, 0.3))
    world.update(p)
    i, j, d = world.vehicle_pairs_within(4.0)  # 0-1 at exactly 4 m: not closer than the range
    assert (i.tolist(), j.tolist()) == ([0], [2])
    np.testing.assert_allclose(d, [3.0])
