"""Search patterns: sweep path geometry, spreading, the rake's advantage, random waypoints."""

import numpy as np
import pytest

from mission.search import (
    coverage_grid,
    coverage_path,
    grid_cells,
    leg_points,
    leg_scores,
    legs_done,
    nearest_arclength,
    outside_cylinders,
    path_arclength,
    path_point,
    rake_offsets,
    random_waypoints,
    spread_along_path,
    staleness_value,
    turn_commands,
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


def test_a_leg_ends_at_its_goal_plane_not_only_on_the_goal():
    """Leg (0,0,10) -> (100,0,10): a searcher 6 m to the side of the goal, 1 m short of it,
    goes on; 0.5 m past the plane it is done (without the plane test it would fly back)."""
    start, goal = np.array([[0.0, 0.0, 10.0]] * 3), np.array([[100.0, 0.0, 10.0]] * 3)
    pos = np.array([[99.0, 6.0, 10.0], [100.5, 6.0, 10.0], [50.0, 0.0, 10.0]])
    catch = np.full(3, 2.7)
    assert legs_done(pos, start, goal, catch).tolist() == [False, True, False]
    assert legs_done(pos, start, goal, catch, at_plane=False).tolist() == [False] * 3
    assert legs_done(goal + np.array([1.0, 1.0, 0.0]), start, goal, catch).all()  # in the radius
    nan_start = np.full((3, 3), np.nan)
    assert legs_done(pos, nan_start, goal, catch).tolist() == [False] * 3


BIG_LO, BIG_HI = np.array([-300.0, -300.0, 0.0]), np.array([300.0, 300.0, 40.0])


def test_turn_commands_keep_speed_turn_towards_the_goal_and_fall_back_to_the_goal():
    """Flying east at 18 m/s (turn radius 18^2 / 5.66 = 57 m) in a large box: a goal behind and
    to the north (left) gets a command 35 deg left of the velocity, at 18 m/s, set 0.05 s along
    it; one behind to the south the mirror image; a goal ahead, a goal inside the left turn
    circle (centre (0, 57)) and a searcher at 0.5 m/s get the goal itself; a goal dead astern
    and 20 m below turns in the horizontal plane, descending at 18 m/s times the vertical part
    of the direction to the goal."""
    a = 9.81 * np.tan(np.deg2rad(30.0))
    east = np.array([18.0, 0.0, 0.0])
    pos = np.tile([0.0, 0.0, 20.0], (6, 1))
    vel = np.array([east, east, east, [0.5, 0.0, 0.0], east, east])
    goal = np.array([[-100.0, 80.0, 20.0], [100.0, 5.0, 20.0], [0.0, 30.0, 20.0],
                     [-100.0, 80.0, 20.0], [-200.0, 0.0, 0.0], [-100.0, -80.0, 20.0]])  # fmt: skip
    sp, v = turn_commands(pos, vel, goal, np.full(6, 18.0), a, np.deg2rad(35.0), 0.05,
                          BIG_LO, BIG_HI)  # fmt: skip
    c, s_ = np.cos(np.deg2rad(35.0)), np.sin(np.deg2rad(35.0))
    assert v[0] == pytest.approx([18.0 * c, 18.0 * s_, 0.0])
    assert v[5] == pytest.approx([18.0 * c, -18.0 * s_, 0.0])
    assert sp[0] == pytest.approx(pos[0] + v[0] * 0.05)
    for k in (1, 2, 3):
        to = goal[k] - pos[k]
        assert sp[k] == pytest.approx(goal[k])
        assert v[k] == pytest.approx(18.0 * to / np.linalg.norm(to))
    down = -20.0 / np.hypot(200.0, 20.0)
    assert v[4] == pytest.approx([18.0 * c, 18.0 * s_, 18.0 * down])


def test_turn_commands_tighten_the_turn_to_stay_in_the_box():
    """Flying east at 18 m/s 75 m south of the box's north face, goal behind to the north: the
    57 m circle (114 m across) would leave the box, so the turn is tightened to the largest
    listed radius that fits (0.55 x 57 = 31.5 m, commanded at sqrt(a r) = 13.3 m/s); with the
    face 15 m away no circle fits (the smallest, 0.3 x 57, is 34 m across) and the searcher is
    commanded at its goal."""
    a = 9.81 * np.tan(np.deg2rad(30.0))
    lo, hi = np.array([-300.0, -300.0, 0.0]), np.array([300.0, 75.0, 40.0])
    pos = np.array([[0.0, 0.0, 20.0], [0.0, 60.0, 20.0]])
    vel = np.array([[18.0, 0.0, 0.0], [18.0, 0.0, 0.0]])
    goal = np.array([[-100.0, 70.0, 20.0], [-100.0, 70.0, 20.0]])
    sp, v = turn_commands(pos, vel, goal, np.full(2, 18.0), a, np.deg2rad(35.0), 0.05, lo, hi)
    r = 0.55 * 18.0**2 / a
    assert 2.0 * r <= 75.0 < 2.0 * 0.75 * 18.0**2 / a
    assert np.linalg.norm(v[0]) == pytest.approx(np.sqrt(a * r))
    assert v[0, 1] > 0.0 and v[0, 2] == pytest.approx(0.0)
    assert sp[1] == pytest.approx(goal[1])


def _fly_to(goal: np.ndarray, use_turns: bool) -> tuple[float, float, float]:
    """A point mass at 18 m/s east, velocity loop of gain 2 /s, acceleration limit 5.66 m/s^2,
    commanded towards ``goal`` until within 3 m: (time [s], lowest speed [m/s], path [m])."""
    a_max, dt = 9.81 * np.tan(np.deg2rad(30.0)), 0.01
    p, v = np.zeros((1, 3)), np.array([[18.0, 0.0, 0.0]])
    g = goal[None, :]
    t, v_min, path = 0.0, 18.0, 0.0
    while np.linalg.norm(g - p) > 3.0 and t < 60.0:
        if use_turns:
            _, vc = turn_commands(p, v, g, np.array([18.0]), a_max, np.deg2rad(35.0), 0.05,
                                  BIG_LO, BIG_HI)  # fmt: skip
        else:
            vc = (g - p) / np.linalg.norm(g - p) * 18.0
        acc = 2.0 * (vc - v)
        n = np.linalg.norm(acc)
        if n > a_max:
            acc *= a_max / n
        v = v + acc * dt
        p = p + v * dt
        t += dt
        v_min = min(v_min, float(np.linalg.norm(v)))
        path += float(np.linalg.norm(v)) * dt
    return t, v_min, path


def test_a_searcher_turning_at_speed_reaches_a_goal_behind_it_without_braking():
    """Goal 150 m behind and 120 m to the side: straight at the goal the point mass brakes to
    under 6 m/s to turn; with the turn commands it stays above 12 m/s and sweeps a longer path
    per second (what the search is for), arriving at most 10 % later (measured 17.3 against
    16.1 s: the arc is longer than braking and turning on the spot)."""
    goal = np.array([-150.0, 120.0, 0.0])
    t_direct, vmin_direct, path_direct = _fly_to(goal, use_turns=False)
    t_turn, vmin_turn, path_turn = _fly_to(goal, use_turns=True)
    assert vmin_direct < 6.0
    assert vmin_turn > 12.0
    assert path_turn / t_turn > 1.1 * path_direct / t_direct
    assert t_turn <= 1.1 * t_direct
