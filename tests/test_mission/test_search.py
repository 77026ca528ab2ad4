"""Search patterns: sweep path geometry, spreading, the rake's advantage, random waypoints."""

import numpy as np
import pytest

from mission.search import (
    coverage_grid,
    coverage_path,
    grid_cells,
    leg_points,
    leg_scores,
    nearest_arclength,
    outside_cylinders,
    path_arclength,
    path_point,
    rake_offsets,
    random_waypoints,
    spread_along_path,
    staleness_value,
)
from mission.targets import flee_velocity

LO, HI = np.array([0.0, 0.0, 4.0]), np.array([100.0, 60.0, 40.0])


def test_coverage_path_stays_in_box_and_spaces_lanes():
    wp = coverage_path(LO, HI, 6.0)
    assert np.all(wp >= LO) and np.all(wp <= HI)
    np.testing.assert_array_equal(wp[0], wp[-1])
    ys = np.unique(wp[:, 1])
    zs = np.unique(wp[:, 2])
    assert np.diff(ys).max() <= 6.0 + 1e-9 and ys.min() <= 3.0 + 1e-9
    assert np.diff(zs).max() <= 6.0 + 1e-9
    # Every lane spans the box in X.
    assert set(np.round(wp[:, 0], 9)) == {0.0, 100.0}


def test_layer_spacing_is_separate():
    wp = coverage_path(LO, HI, 20.0, 3.0)
    assert len(np.unique(wp[:, 1])) == 3
    assert len(np.unique(wp[:, 2])) == 12


def test_path_point_interpolates_and_wraps():
    wp = np.array([[0.0, 0, 0], [10.0, 0, 0], [10.0, 10, 0], [0.0, 0, 0]])
    cum = path_arclength(wp)
    assert cum[-1] == pytest.approx(20 + np.sqrt(200))
    p, t = path_point(wp, cum, np.array([5.0, 15.0, 5.0 + cum[-1], -1.0]))
    np.testing.assert_allclose(p[0], [5, 0, 0])
    np.testing.assert_allclose(p[1], [10, 5, 0])
    np.testing.assert_allclose(p[2], p[0])
    np.testing.assert_allclose(t[1], [0, 1, 0])
    assert nearest_arclength(np.array([10.2, 6.0, 0.0]), wp, cum, 0.5) == pytest.approx(16.0)


def test_spread_along_path_is_equally_spaced():
    wp = coverage_path(LO, HI, 6.0)
    cum = path_arclength(wp)
    pos = np.random.default_rng(1).uniform(LO, HI, (5, 3))
    s = np.sort(spread_along_path(pos, wp, cum))
    np.testing.assert_allclose(np.diff(s), cum[-1] / 5)


def test_rake_offsets_centred():
    np.testing.assert_allclose(rake_offsets(4, 5.0), [-7.5, -2.5, 2.5, 7.5])


def _min_distance(pursuer_y, target_y, target_z=0.0, range_m=5.0, flee=8.0):
    ps = np.zeros((len(pursuer_y), 3))
    ps[:, 0], ps[:, 1] = -12.0, pursuer_y
    pt = np.array([[0.0, target_y, target_z]])
    best = np.inf
    for _ in range(200):
        ps[:, 0] += 18.0 * 0.01
        v, _ = flee_velocity(pt, ps, range_m, flee)
        pt = pt + v * 0.01
        best = min(best, float(np.linalg.norm(ps - pt, axis=1).min()))
    return best


def test_a_fleeing_target_escapes_a_lone_searcher_but_not_a_rake():
    # 2.6 m beside one searcher's track: inside its 3 m radius, but it flees out in time.
    assert _min_distance([0.0], 2.6) > 3.0
    # The same target midway between two rake neighbours 5.5 m apart is detected.
    assert _min_distance([-0.15, 5.35], 2.6) <= 3.0


def test_random_waypoints_in_box_and_seeded():
    a = random_waypoints(500, LO, HI, np.random.default_rng(5))
    b = random_waypoints(500, LO, HI, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert np.all(a >= LO) and np.all(a <= HI)


# ---------------------------------------------------------------------- cooperative coverage map

BOX_LO, BOX_HI = np.array([0.0, 0.0, 4.0]), np.array([60.0, 48.0, 40.0])
TOWER = np.array([[30.0, 24.0, 10.0, 5.0]])  # from the ground to 20 m


def test_coverage_grid_cells_fill_the_box_and_skip_buildings():
    g = coverage_grid(BOX_LO, BOX_HI, 6.0, 6.0, TOWER, clearance_m=1.0)
    assert g.shape == (10, 8, 6)
    assert np.all(g.size <= 6.0 + 1e-9)
    assert np.all(g.centres >= BOX_LO) and np.all(g.centres <= BOX_HI)
    np.testing.assert_array_equal(grid_cells(g, g.centres), np.arange(g.centres.shape[0]))
    assert grid_cells(g, np.array([[-1.0, 5.0, 10.0], [5.0, 5.0, 41.0]])).tolist() == [-1, -1]
    inside = (np.linalg.norm(g.centres[:, :2] - [30.0, 24.0], axis=1) < 6.0) & (
        g.centres[:, 2] < 21.0
    )
    assert inside.any()
    np.testing.assert_array_equal(g.free, ~inside)
    # The random-waypoint prior: mean 1 over free cells, highest in the middle of the box.
    assert g.prior[g.free].mean() == pytest.approx(1.0)
    mid = grid_cells(g, np.array([[27.0, 27.0, 22.0]]))[0]
    corner = grid_cells(g, np.array([[1.0, 1.0, 5.0]]))[0]
    assert g.prior[mid] > 5.0 * g.prior[corner]
    flat = coverage_grid(BOX_LO, BOX_HI, 6.0, prior_weight=0.0)
    np.testing.assert_allclose(flat.prior, 1.0)


def test_staleness_value_is_zero_just_swept_and_recovers_to_the_prior():
    g = coverage_grid(BOX_LO, BOX_HI, 6.0)
    last = np.full(g.centres.shape[0], -np.inf)
    last[:5] = [100.0, 90.0, 40.0, 0.0, -1e9]
    v = staleness_value(g, last, 100.0, 60.0)
    assert v[0] == 0.0
    assert 0.0 < v[1] < v[2] < v[3] < g.prior[3]
    np.testing.assert_allclose(v[4:], g.prior[4:])


def test_leg_scores_prefer_stale_cells_avoid_buildings_and_other_goals():
    g = coverage_grid(BOX_LO, BOX_HI, 6.0, 6.0, prior_weight=0.0)
    last = np.full(g.centres.shape[0], -np.inf)
    start = np.array([3.0, 3.0, 7.0])
    swept_leg = np.array([57.0, 3.0, 7.0])
    stale_leg = np.array([3.0, 45.0, 7.0])  # a little shorter, so compare per second
    mark = leg_points(start, swept_leg[None, :], 1.0)[0]
    last[grid_cells(g, mark)] = 99.0
    v = staleness_value(g, last, 100.0, 60.0)
    a, b = leg_scores(g, v, start, np.stack([swept_leg, stale_leg]), 18.0)
    assert b > 5.0 * a
    # Through the tower: -inf; beside it: finite.
    through = leg_scores(g, v, np.array([3.0, 24.0, 10.0]), np.array([[57.0, 24.0, 10.0]]),
                         18.0, cylinders=TOWER, clearance_m=1.0)  # fmt: skip
    beside = leg_scores(g, v, np.array([3.0, 14.0, 10.0]), np.array([[57.0, 14.0, 10.0]]),
                        18.0, cylinders=TOWER, clearance_m=1.0)  # fmt: skip
    assert through[0] == -np.inf and np.isfinite(beside[0]) and beside[0] > 0.0
    # A goal next to another searcher's goal loses against the same leg without it.
    alone, crowded = (
        leg_scores(g, v, start, stale_leg[None, :], 18.0, other, 20.0)[0]
        for other in (None, stale_leg[None, :] + 2.0)
    )
    assert crowded < 0.05 * alone


def test_leg_scores_count_the_turn_onto_the_leg():
    """Two legs of equal worth and length, one ahead of a searcher flying east at 18 m/s and
    one behind it: without its velocity they tie; with it the reversal costs |v e - v| / a =
    36 / 5.66 = 6.4 s on top of the 1 s overhead, so the leg ahead scores higher by exactly
    the ratio of the times."""
    g = coverage_grid(BOX_LO, BOX_HI, 6.0, 6.0, prior_weight=0.0)
    v = staleness_value(g, np.full(g.centres.shape[0], -np.inf), 100.0, 60.0)
    start = np.array([30.0, 3.0, 7.0])
    legs = np.array([[57.0, 3.0, 7.0], [3.0, 3.0, 7.0]])  # 27 m east, 27 m west
    flat = leg_scores(g, v, start, legs, 18.0, turn_s=1.0)
    assert flat[0] == pytest.approx(flat[1])
    a = 9.81 * np.tan(np.deg2rad(30.0))
    ahead, behind = leg_scores(g, v, start, legs, 18.0, turn_s=1.0,
                               velocity_enu=np.array([18.0, 0.0, 0.0]), accel_mps2=a)  # fmt: skip
    t_leg = 27.0 / 18.0
    assert ahead == pytest.approx(flat[0])  # no turn: the same as without the velocity
    assert ahead / behind == pytest.approx((t_leg + 1.0 + 36.0 / a) / (t_leg + 1.0))


def test_random_waypoints_avoid_buildings():
    box_lo, box_hi = np.array([20.0, 14.0, 4.0]), np.array([40.0, 34.0, 18.0])  # mostly tower
    wp = random_waypoints(300, box_lo, box_hi, np.random.default_rng(2), TOWER, 1.0)
    assert np.all(outside_cylinders(wp, TOWER, 1.0))
    assert np.all(wp >= box_lo) and np.all(wp <= box_hi)
