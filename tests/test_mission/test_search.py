"""Search patterns: sweep path geometry, spreading, the rake's advantage, random waypoints."""

import numpy as np
import pytest

from mission.search import (
    coverage_path,
    nearest_arclength,
    path_arclength,
    path_point,
    rake_offsets,
    random_waypoints,
    spread_along_path,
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
