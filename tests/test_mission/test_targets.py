"""The targets' behaviour: wander inside the arena, flee pursuers."""

import numpy as np

from mission.agents import MissionConfig
from mission.formation import formation_slots, tetrahedron_directions
from mission.search import leg_points, outside_cylinders
from mission.targets import (
    TargetParams,
    draw_waypoints,
    flee_velocity,
    flight_box,
    rate_limit,
    target_velocity,
)

LO, HI = np.array([-10.0, -10.0, 0.0]), np.array([210.0, 210.0, 90.0])


def wander(params, steps, seed=0, dt=0.05):
    pursuers = np.zeros((0, 3))
    rng = np.random.default_rng(seed)
    p = np.array([[100.0, 100.0, 20.0], [0.0, 0.0, 5.0], [205.0, 5.0, 38.0]])
    wp = draw_waypoints(3, LO, HI, params, rng)
    trace, speeds = [p.copy()], []
    for _ in range(steps):
        arrived = np.linalg.norm(wp - p, axis=1) <= params.arrive_m
        if arrived.any():
            wp[arrived] = draw_waypoints(int(arrived.sum()), LO, HI, params, rng)
        v, _ = target_velocity(p, wp, pursuers, LO, HI, params)
        speeds.append(np.linalg.norm(v, axis=1))
        p = p + v * dt
        trace.append(p.copy())
    return np.array(trace), np.array(speeds)


def test_unpursued_target_stays_in_arena_and_under_its_speed_limit():
    params = TargetParams(wander_speed_mps=6.0, max_speed_mps=16.0)
    trace, speeds = wander(params, 3000)
    assert speeds.max() <= 6.0 + 1e-9
    assert np.all(trace >= LO) and np.all(trace <= HI)
    assert trace[-1000:, :, 2].min() >= params.alt_min_m - 1e-6
    # It really wanders: each target covered a good part of the arena.
    assert np.all(np.ptp(trace[:, :, 0], axis=0) > 50.0)


def test_wander_speed_is_capped_by_max_speed():
    params = TargetParams(wander_speed_mps=30.0, max_speed_mps=16.0)
    _, speeds = wander(params, 200)
    assert speeds.max() <= 16.0 + 1e-9


def test_pursued_target_moves_away_from_its_pursuers():
    target = np.array([[50.0, 50.0, 20.0]])
    pursuers = np.array([[48.0, 50.0, 20.0], [50.0, 47.0, 20.0]])
    v, sensed = flee_velocity(target, pursuers, 5.0, 8.0)
    assert sensed[0]
    assert np.all((target - pursuers) @ v[0] > 0.0)
    assert np.linalg.norm(v) <= 8.0 + 1e-9
    # Closer pursuers push harder; pursuers beyond the sensing range are ignored.
    far = flee_velocity(target, np.array([[44.0, 50.0, 20.0]]), 5.0, 8.0)
    assert not far[1][0] and np.all(far[0] == 0.0)
    v_near, _ = flee_velocity(target, np.array([[47.0, 50.0, 20.0]]), 5.0, 8.0)
    v_mid, _ = flee_velocity(target, np.array([[46.0, 50.0, 20.0]]), 5.0, 8.0)
    assert np.linalg.norm(v_near) > np.linalg.norm(v_mid) > 0.0


def test_fleeing_target_keeps_out_of_walls_and_ground():
    params = TargetParams()
    pursuer = np.array([[5.0, 100.0, 8.0]])  # above and west of a target at the floor
    trace = []
    p = np.array([[3.0, 100.0, 5.0]])
    for _ in range(400):
        pursuer[0, 0] = p[0, 0] + 2.0
        pursuer[0, 2] = p[0, 2] + 2.0
        v, sensed = target_velocity(p, p.copy(), pursuer, LO, HI, params)
        assert sensed[0]
        p = p + v * 0.05
        trace.append(p[0].copy())
    trace = np.array(trace)
    step = params.flee_speed_mps * 0.05  # the bound is enforced on the velocity: one step over
    assert trace[:, 0].min() >= LO[0] + params.margin_m - step
    assert trace[:, 2].min() >= params.alt_min_m - step
    assert trace[-1, 0] < 0.0  # it did flee west, up to the wall


def test_wander_waypoints_and_legs_keep_clear_of_buildings():
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([100.0, 100.0, 60.0])
    towers = np.array([[50.0, 50.0, 30.0, 15.0], [20.0, 80.0, 25.0, 8.0]])  # up to 60 and 50 m
    rng = np.random.default_rng(4)
    start = np.array([10.0, 10.0, 20.0])
    wp = draw_waypoints(200, lo, hi, TargetParams(), rng, towers, 5.0)
    assert np.all(outside_cylinders(wp, towers, 5.0))
    legs = draw_waypoints(200, lo, hi, TargetParams(), rng, towers, 5.0, start)
    pts = leg_points(start, legs, 1.0).reshape(-1, 3)
    assert np.all(outside_cylinders(pts, towers, 5.0))
    # Without buildings the draw is the plain uniform one.
    np.testing.assert_array_equal(
        draw_waypoints(5, lo, hi, TargetParams(), np.random.default_rng(1)),
        draw_waypoints(5, lo, hi, TargetParams(), np.random.default_rng(1), None, 5.0, start),
    )


def test_target_fleeing_down_stops_at_the_floor_and_is_led_back_up():
    params = TargetParams()
    lo_z = params.alt_min_m
    p = np.array([[100.0, 100.0, 12.0]])
    zs = []
    for _ in range(200):  # a pursuer 2 m straight above all the way down
        v, _ = target_velocity(p, p.copy(), p + np.array([0.0, 0.0, 2.0]), LO, HI, params)
        p = p + v * 0.05
        zs.append(p[0, 2])
    assert min(zs) >= lo_z - 1e-9 and zs[-1] < lo_z + 0.05
    below = np.array([[100.0, 100.0, 1.0]])
    v, _ = target_velocity(below, below.copy(), np.zeros((0, 3)), LO, HI, params)
    assert v[0, 2] > 0.0


def test_rate_limit_caps_the_change_of_the_command_and_reaches_the_goal():
    prev = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    want = np.array([[3.0, 4.0, 0.0], [1.0, 0.02, 0.0]])
    out = rate_limit(prev, want, 1.0, 0.05)
    # Large change: 0.05 m/s along the change; small change: reached at once.
    np.testing.assert_allclose(out[0], [0.03, 0.04, 0.0])
    np.testing.assert_allclose(out[1], want[1])
    v = prev.copy()
    for _ in range(100):  # 5 s at 1 m/s^2 covers the 5 m/s change
        v = rate_limit(v, want, 1.0, 0.05)
    np.testing.assert_allclose(v, want, atol=1e-12)


def test_default_margin_keeps_every_slot_of_a_target_at_a_wall_inside_the_arena():
    # The mission's target box: walls and ceiling rho* + 2 m in, floor at the minimum altitude.
    cfg = MissionConfig(roles=(), names=(), max_speed_mps=np.zeros(0),
                        body_radius_m=np.zeros(0), arena_min_enu_m=np.array([-29.0, -29.0, 1.0]),
                        arena_max_enu_m=np.array([29.0, 29.0, 29.0]))  # fmt: skip
    params = TargetParams(margin_m=cfg.target_margin(), alt_min_m=cfg.target_alt_min_m)
    lo, hi = flight_box(cfg.arena_min_enu_m, cfg.arena_max_enu_m, params)
    assert lo[2] == cfg.target_alt_min_m and hi[2] == 29.0 - cfg.target_margin()
    corners = np.array(np.meshgrid(*zip(lo, hi, strict=True))).reshape(3, -1).T
    slots = formation_slots(corners, tetrahedron_directions(), cfg.rho_star_m)
    assert np.all(slots[..., :2] >= -29.0 + 2.0 - 1e-9) and np.all(slots[..., :2] <= 29.0 - 2.0)
    assert np.all(slots[..., 2] <= 29.0 - 2.0) and np.all(slots[..., 2] >= 1.0 + 2.0)
    # The old 2 m margin put a slot of a target at the wall outside the arena.
    old_lo, _ = flight_box(cfg.arena_min_enu_m, cfg.arena_max_enu_m, TargetParams(margin_m=2.0))
    old = formation_slots(old_lo, tetrahedron_directions(), cfg.rho_star_m)
    assert old[:, :2].min() < -29.0


def test_target_fleeing_toward_a_building_stops_outside_its_clearance():
    # A pursuer 2 m behind drives the target straight at a building (radius 5 m, 40 m tall):
    # it slows and stops at the clearance (5.3 m from the wall), so every formation slot
    # (rho* = 3 m) stays outside; one started inside the margin is led out. Without the
    # buildings it would fly into the wall.
    params = TargetParams()
    bld = np.array([[100.0, 100.0, 20.0, 5.0]])
    clear = 5.3

    def fly(buildings):
        p = np.array([[80.0, 100.0, 15.0]])
        gaps = []
        for _ in range(600):
            behind = p + np.array([-2.0, 0.0, 0.0])
            v, _ = target_velocity(p, p.copy(), behind, LO, HI, params, buildings, clear)
            p = p + v * 0.05
            gaps.append(np.hypot(*(p[0, :2] - bld[0, :2])) - bld[0, 3])
        return np.array(gaps)

    gaps = fly(bld)
    assert gaps.min() >= clear - 1e-6 and gaps[-1] < clear + 0.05
    assert fly(None).min() < 0.0  # inside the building
    inside = np.array([[97.0, 100.0 - 7.0, 15.0]])  # 2.6 m from the wall
    v, _ = target_velocity(inside, inside.copy(), np.zeros((0, 3)), LO, HI, params, bld, clear)
    out = (inside[0, :2] - bld[0, :2]) / np.linalg.norm(inside[0, :2] - bld[0, :2])
    assert v[0, :2] @ out > 0.0
    above = np.array([[100.0, 100.0 - 6.0, 50.0]])  # above the roof plus clearance: free
    behind = above - [0.0, 2.0, 0.0]  # drives it toward the axis, over the roof
    v, _ = target_velocity(above, above.copy(), behind, LO, HI, params, bld, clear)
    assert v[0, 1] > 1.0
