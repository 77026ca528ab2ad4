"""Avoidance on a fast point mass: no collisions at 18 m/s, formations left alone."""

from __future__ import annotations

import numpy as np
import pytest

from mission.collision import CollisionWorld, cylinder_clearance
from mission.guidance import Avoidance, AvoidanceParams, allowed_closing_speed, stopping_distance

A_MAX = 9.81 * np.tan(np.deg2rad(30.0))
DT_MISSION = 0.05
DT_PHYS = 0.01


def fly(
    avoid: Avoidance,
    pos: np.ndarray,
    vel: np.ndarray,
    desired_pos: np.ndarray,
    seconds: float,
    cylinders: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Point masses behind a saturated PD autopilot (a <= g tan 30 deg), guided at 20 Hz.

    Returns the trajectory (steps, n, 3), the minimum pair centre distance and the minimum
    centre-to-building distance per vehicle.
    """
    p, v = pos.astype(float).copy(), vel.astype(float).copy()
    sub = round(DT_MISSION / DT_PHYS)
    traj = []
    min_pair = np.inf
    min_bld = np.full(len(p), np.inf)
    for _ in range(round(seconds / DT_MISSION)):
        pos_sp, vel_sp = avoid(p, v, desired_pos, np.zeros_like(p))
        for _ in range(sub):
            a = 2.0 * (pos_sp - p) + 3.0 * (vel_sp - v)
            norm = np.linalg.norm(a, axis=1, keepdims=True)
            a *= np.minimum(1.0, A_MAX / np.maximum(norm, 1e-12))
            v = v + a * DT_PHYS
            p = p + v * DT_PHYS
            traj.append(p.copy())
            if len(p) > 1:
                d = np.linalg.norm(p[:, None] - p[None], axis=2)
                min_pair = min(min_pair, d[np.triu_indices(len(p), 1)].min())
            if len(cylinders):
                min_bld = np.minimum(min_bld, cylinder_clearance(p, cylinders).min(axis=1))
    return np.array(traj), np.asarray(min_pair), min_bld


def make(
    n: int,
    cylinders: np.ndarray,
    mode: str = "safe",
    params: AvoidanceParams | None = None,
    **kw: object,
) -> Avoidance:
    """Avoidance for n UAVs (0.3 m, 18 m/s) at the mission period; ``params`` overrides
    ``mode``."""
    radius = np.full(n, 0.3)
    world = CollisionWorld(cylinders, radius)
    prm = AvoidanceParams(mode=mode) if params is None else params  # type: ignore[arg-type]
    return Avoidance(world, prm, np.full(n, 18.0), radius, DT_MISSION, **kw)  # type: ignore[arg-type]


BUILDING = np.array([[60.0, 0.0, 10.0, 3.0]])  # 20 m tall, 3 m radius


@pytest.mark.parametrize("lateral", [0.0, 1.5])
def test_fast_uav_does_not_hit_building(lateral: float) -> None:
    avoid = make(1, BUILDING)
    start = np.array([[0.0, lateral, 5.0]])
    goal = np.array([[120.0, lateral, 5.0]])  # straight through the building
    _, _, min_bld = fly(avoid, start, np.array([[18.0, 0, 0]]), goal, 20.0, BUILDING)
    assert min_bld[0] > 0.3  # centre-to-surface above the body radius: no collision


def test_paper_mode_cannot_stop_at_18_mps() -> None:
    """The reason for "safe": with rho0 = 1.2 m the paper's field acts too late."""
    avoid = make(1, BUILDING, mode="paper")
    start = np.array([[0.0, 0.0, 5.0]])
    goal = np.array([[120.0, 0.0, 5.0]])
    _, _, min_bld = fly(avoid, start, np.array([[18.0, 0, 0]]), goal, 8.0, BUILDING)
    assert min_bld[0] < 0.3


def test_uav_flies_around_building_to_goal() -> None:
    avoid = make(1, BUILDING)
    start = np.array([[0.0, 1.5, 5.0]])
    goal = np.array([[120.0, 1.5, 5.0]])
    traj, _, min_bld = fly(avoid, start, np.array([[18.0, 0, 0]]), goal, 40.0, BUILDING)
    assert min_bld[0] > 0.3
    assert np.linalg.norm(traj[-1, 0] - goal[0]) < 0.5


def test_head_on_uavs_do_not_collide() -> None:
    avoid = make(2, np.zeros((0, 4)))
    pos = np.array([[0.0, 0.0, 10.0], [150.0, 0.0, 10.0]])
    vel = np.array([[18.0, 0, 0], [-18.0, 0, 0]])
    _, min_pair, _ = fly(avoid, pos, vel, pos[::-1].copy(), 20.0, np.zeros((0, 4)))
    assert min_pair > 0.6  # above the sum of body radii


def test_head_on_with_offset_pass_each_other() -> None:
    avoid = make(2, np.zeros((0, 4)))
    pos = np.array([[0.0, 0.0, 10.0], [150.0, 0.5, 10.0]])
    vel = np.array([[18.0, 0, 0], [-18.0, 0, 0]])
    goal = np.array([[150.0, 0.0, 10.0], [0.0, 0.5, 10.0]])
    traj, min_pair, _ = fly(avoid, pos, vel, goal, 40.0, np.zeros((0, 4)))
    assert min_pair > 0.6
    assert np.linalg.norm(traj[-1] - goal, axis=1).max() < 0.5


def test_uav_does_not_ram_non_cooperative_target() -> None:
    coop = np.array([True, False])
    avoid = make(2, np.zeros((0, 4)), cooperative=coop)
    pos = np.array([[0.0, 0.0, 10.0], [80.0, 0.0, 10.0]])
    vel = np.array([[18.0, 0, 0], [0.0, 0, 0]])
    goal = np.array([[80.0, 0.0, 10.0], [80.0, 0.0, 10.0]])  # UAV aims at the target's centre
    _, min_pair, _ = fly(avoid, pos, vel, goal, 15.0, np.zeros((0, 4)))
    assert min_pair > 0.6


@pytest.mark.parametrize("miss", [2.5, 1.0, 0.0])
def test_fast_searcher_passes_a_target_within_detection_range(miss: float) -> None:
    # A searcher at 18 m/s on a course that misses a hovering target by 2.5 m must come within
    # the 3 m detection radius (the braking constraint is for collision courses only); one
    # aimed closer is braked (and slides around it, or stops in front of a dead-centre aim),
    # never closer than the collision distance, and within detection range all the same.
    coop = np.array([True, False])
    target = np.array([80.0, 0.0, 10.0])
    pos = np.array([[0.0, miss, 10.0], target])
    vel = np.array([[18.0, 0, 0], [0.0, 0, 0]])
    goal = np.array([[200.0, miss, 10.0], target])
    traj, min_pair, _ = fly(make(2, np.zeros((0, 4)), cooperative=coop), pos, vel, goal, 12.0,
                            np.zeros((0, 4)))  # fmt: skip
    assert 0.6 < min_pair < 3.0
    if miss > 0.0:
        assert traj[-1, 0, 0] > target[0] + 10.0  # past it, not stopped in front of it


def pass_at_2_5_m(avoid: Avoidance) -> float:
    """A searcher (0) at 18 m/s on a course missing a hovering target (1) by 2.5 m: their
    closest centre distance [m] over 12 s. A third vehicle, if ``avoid`` has one, hovers far
    off the course."""
    pos = np.array([[0.0, 2.5, 10.0], [80.0, 0.0, 10.0], [80.0, 150.0, 10.0]])[: avoid.n]
    vel = np.zeros_like(pos)
    vel[0] = [18.0, 0.0, 0.0]
    goal = pos.copy()
    goal[0] = [200.0, 2.5, 10.0]
    traj, _, _ = fly(avoid, pos, vel, goal, 12.0, np.zeros((0, 4)))
    return float(np.linalg.norm(traj[:, 0] - traj[:, 1], axis=1).min())


def test_pass_gate_off_keeps_the_searcher_outside() -> None:
    # The same 2.5 m pass with the gate off: the head-on braking rule holds it off beyond 3 m
    # (what hid targets from searchers), so the gate is what brings it within range.
    coop = np.array([True, False])
    radius = np.full(2, 0.3)
    avoid = Avoidance(CollisionWorld(np.zeros((0, 4)), radius),
                      AvoidanceParams(target_pass_miss_m=None), np.full(2, 18.0), radius,
                      DT_MISSION, cooperative=coop)  # fmt: skip
    assert pass_at_2_5_m(avoid) > 3.0


def test_a_vehicle_not_allowed_to_pass_is_braked_on_a_miss_course() -> None:
    # The same 2.5 m pass by a team UAV (set_passing False: it need not cross the detection
    # radius): braked as on a collision course, held off beyond 3 m like the gate off.
    coop = np.array([True, False])
    avoid = make(2, np.zeros((0, 4)), cooperative=coop)
    avoid.set_passing(np.array([False, True]))
    assert pass_at_2_5_m(avoid) > 3.0
    with pytest.raises(ValueError, match="may_pass"):
        avoid.set_passing(np.ones(3, dtype=bool))


@pytest.mark.parametrize("served", [False, True])
def test_passing_is_set_per_pair(served: bool) -> None:
    # Per pair: the searcher may pass one of the two targets but not the other (one another
    # team serves). Passing the served one on the 2.5 m miss course it is held off beyond 3 m;
    # passing the other, the same course brings it within the detection radius.
    coop = np.array([True, False, False])
    avoid = make(3, np.zeros((0, 4)), cooperative=coop)
    may = np.ones((3, 3), dtype=bool)
    may[0, 1 if served else 2] = False  # target 1 is on the course, target 2 far off it
    avoid.set_passing(may)
    closest = pass_at_2_5_m(avoid)
    assert (closest > 3.0) if served else (0.6 < closest < 3.0)


def test_raw_goal_behind_a_building_is_not_passed_through_at_rest() -> None:
    # At rest 12 m in front of a building, the goal 40 m behind it. The slew-limited command
    # (close to the measured velocity) breaks no braking bound yet, but the raw goal would make
    # the autopilot accelerate at full tilt toward the wall: an FMU vehicle, whose tilt takes
    # time to reverse, then started braking past W and hit a building (paper scenario, 20 %
    # loss). The vehicle must get the braked velocity command from the first tick on.
    bld = np.array([[20.0, 0.0, 10.0, 3.0]])
    avoid = make(1, bld)
    start = np.array([[5.0, 0.4, 5.0]])
    goal = np.array([[60.0, 0.4, 5.0]])
    pos_sp, _ = avoid(start, np.zeros((1, 3)), goal, np.zeros((1, 3)))
    assert avoid.last_active[0]
    assert np.linalg.norm(pos_sp[0] - start[0]) < 1.0  # a lead setpoint, not the goal
    # and far from anything the raw goal still passes through unchanged
    free = make(1, np.zeros((0, 4)))
    pos_sp, _ = free(start, np.zeros((1, 3)), goal, np.zeros((1, 3)))
    np.testing.assert_array_equal(pos_sp, goal)


def tetrahedron(rho: float) -> np.ndarray:
    k = np.deg2rad(109.47)
    m = np.deg2rad([0.0, 120.0, 240.0])
    others = rho * np.stack(
        [np.sin(k) * np.cos(m), np.sin(k) * np.sin(m), np.full(3, np.cos(k))], axis=1
    )
    return np.vstack([[0.0, 0.0, rho], others])


@pytest.mark.parametrize("mode", ["safe", "paper"])
def test_formation_in_place_passes_through(mode: str) -> None:
    target = np.array([20.0, 20.0, 10.0])
    slots = target + tetrahedron(3.0)
    pos = np.vstack([slots, target])
    vel = np.tile([16.0, 0.0, 0.0], (5, 1))  # the whole formation moves with the target
    coop = np.array([True] * 4 + [False])
    avoid = make(5, np.zeros((0, 4)), mode=mode, cooperative=coop)
    pos_sp, vel_sp = avoid(pos, vel, pos, vel)
    assert not avoid.last_active.any()
    np.testing.assert_array_equal(pos_sp, pos)
    np.testing.assert_array_equal(vel_sp, vel)


def test_braking_formulas_are_inverse() -> None:
    c = np.array([0.0, 0.5, 3.0, 40.0])
    w = allowed_closing_speed(c, 4.0, 0.35)
    np.testing.assert_allclose(stopping_distance(w, 4.0, 0.35), c, atol=1e-12)
    assert allowed_closing_speed(np.array([-0.1]), 4.0, 0.35)[0] < 0.0


def fly_lagged(
    avoid: Avoidance,
    pos: np.ndarray,
    goal: np.ndarray,
    seconds: float,
    lag_s: float = 0.35,
) -> tuple[np.ndarray, float]:
    """Point masses tracking velocity with a first-order lag and a <= g tan 30 deg.

    The autopilot model: v_ref = vel_sp + (pos_sp - p) (speed-limited to 18 m/s),
    a = (v_ref - v) / lag_s, saturated. Returns the trajectory (steps, n, 3) and the minimum
    pair centre distance.
    """
    p, v = pos.astype(float).copy(), np.zeros_like(pos, dtype=float)
    sub = round(DT_MISSION / DT_PHYS)
    traj = []
    min_pair = np.inf
    iu = np.triu_indices(len(p), 1)
    for _ in range(round(seconds / DT_MISSION)):
        pos_sp, vel_sp = avoid(p, v, goal, np.zeros_like(p))
        for _ in range(sub):
            v_ref = vel_sp + (pos_sp - p)
            speed = np.linalg.norm(v_ref, axis=1, keepdims=True)
            v_ref *= np.minimum(1.0, 18.0 / np.maximum(speed, 1e-12))
            a = (v_ref - v) / lag_s
            norm = np.linalg.norm(a, axis=1, keepdims=True)
            a *= np.minimum(1.0, A_MAX / np.maximum(norm, 1e-12))
            v = v + a * DT_PHYS
            p = p + v * DT_PHYS
            traj.append(p.copy())
            if iu[0].size:
                d = np.linalg.norm(p[:, None] - p[None], axis=2)
                min_pair = min(min_pair, float(d[iu].min()))
    return np.array(traj), min_pair


TEAM_START = np.array(
    [[-14.0, -2.0, 10.0], [-14.0, 2.0, 10.0], [-16.0, -2.0, 12.0], [-16.0, 2.0, 12.0]]
)
TEAM_GOALS = {
    # Diagonal swap through the common centre (symmetric: the jam a projection alone keeps).
    "swap": TEAM_START[[3, 2, 1, 0]],
    # A rotation: everyone to a neighbour's place.
    "rotate": TEAM_START[[1, 3, 0, 2]],
    # The small end-to-end scenario's first search goals: spread out along y.
    "spread": np.array(
        [
            [-15.25, -8.25, 11.19],
            [-15.25, 2.75, 11.19],
            [-15.25, -2.75, 11.19],
            [-15.25, 8.25, 11.19],
        ]
    ),
}
SMALL_BUILDING = np.array([[0.0, -4.0, 10.0, 2.0]])


@pytest.mark.parametrize("case", sorted(TEAM_GOALS))
def test_shuffling_team_stays_local_collision_free_and_arrives(case: str) -> None:
    """Four UAVs 4 m apart trade places: the avoidance bends paths locally, nobody runs away.

    Before the repulsion was bounded and the braking constraints projected one at a time, the
    swap drove vehicles tens of metres out at top speed (parallel constraints of three team
    mates over-corrected, and the reciprocal bound fed the measured velocity back).
    """
    goal = TEAM_GOALS[case]
    avoid = make(4, SMALL_BUILDING)
    traj, min_pair = fly_lagged(avoid, TEAM_START, goal, 15.0)
    lo = np.minimum(TEAM_START, goal).min(axis=0)
    hi = np.maximum(TEAM_START, goal).max(axis=0)
    excursion = np.maximum(np.maximum(lo - traj, traj - hi), 0.0).max()
    assert excursion < 2.0, f"left the start/goal box by {excursion:.2f} m"
    assert min_pair > 0.6 + 0.3  # body radii plus part of the margin
    err = np.linalg.norm(traj[-round(2.0 / DT_PHYS) :] - goal, axis=2).max()
    assert err < 0.3, f"not settled on the goals in the last 2 s: {err:.2f} m"
    assert np.linalg.norm(traj[round(8.0 / DT_PHYS) :] - goal, axis=2).max() < 0.5  # by 8 s


def test_repulsion_is_saturated_in_safe_mode_not_in_paper_mode() -> None:
    """Two UAVs almost touching, goals 3 m sideways: the push apart is at most |F_att|."""
    pos = np.array([[0.0, 0.0, 10.0], [0.0, 1.0, 10.0]])
    goal = pos + np.array([3.0, 0.0, 0.0])
    f_att = 3.0  # k_att 1, goal 3 m away; sideways, so no braking constraint binds
    radius = np.full(2, 0.3)
    safe = Avoidance(
        CollisionWorld(np.zeros((0, 4)), radius),
        AvoidanceParams(command_accel_mps2=None),  # the slew limit would hide the force
        np.full(2, 18.0),
        radius,
        DT_MISSION,
    )
    _, vel_sp = safe(pos, np.zeros((2, 3)), goal, np.zeros((2, 3)))
    assert safe.last_active.all()
    push = vel_sp - (goal - pos)
    assert np.all(np.linalg.norm(push, axis=1) <= f_att + 1e-9)
    assert np.all(np.abs(push[:, 1]) > 1.0)  # it does push them apart
    assert push[0, 1] < 0.0 < push[1, 1]
    paper = make(2, np.zeros((0, 4)), mode="paper")
    _, vel_paper = paper(pos, np.zeros((2, 3)), goal, np.zeros((2, 3)))
    # Unbounded eq. 31 (rho = 1 m, D = 9 m^2: 30 (1 - 1/1.2) 9 = 45 m/s) clipped to 18 m/s:
    # only its direction survives and the attraction is lost.
    np.testing.assert_allclose(np.linalg.norm(vel_paper, axis=1), 18.0)
    assert np.all(np.abs(vel_paper[:, 1]) > 0.9 * 18.0)


def test_ground_and_arena_walls_are_never_crossed() -> None:
    """Goals below the ground and beyond the walls: the vehicles stop at the boundary."""
    lo, hi = np.array([-20.0, -20.0, 0.0]), np.array([20.0, 20.0, 25.0])
    radius = np.full(3, 0.3)
    avoid = Avoidance(
        CollisionWorld(np.zeros((0, 4)), radius),
        AvoidanceParams(),
        np.full(3, 18.0),
        radius,
        DT_MISSION,
        bounds_enu_m=(lo, hi),
    )
    start = np.array([[0.0, 0.0, 10.0], [10.0, 0.0, 10.0], [0.0, -10.0, 20.0]])
    goal = np.array([[0.0, 0.0, -30.0], [80.0, 0.0, 10.0], [0.0, -60.0, 60.0]])
    traj, _ = fly_lagged(avoid, start, goal, 12.0)
    assert traj[:, 0, 2].min() > 0.3  # never touches the ground
    assert traj[:, 1, 0].max() < hi[0] + 0.3
    assert traj[:, 2, 1].min() > lo[1] - 0.3 and traj[:, 2, 2].max() < hi[2] + 0.3
    # ... and waits there, as close as the braking allows.
    assert traj[-1, 0, 2] < 0.3 + 0.3 + 1.0
    assert traj[-1, 1, 0] > hi[0] - 1.0


def tilt_limited_step(
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    pos_sp: np.ndarray,
    vel_sp: np.ndarray,
    lag_s: float,
    attitude_lag_s: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One DT_PHYS step of point masses behind the per-axis saturated autopilot of
    :func:`fly_tilt_limited`: position, velocity and acceleration (n, 3) after the step."""
    a_cmd = np.clip((vel_sp + (pos_sp - p) - v) / lag_s, -A_MAX, A_MAX)
    norm = np.linalg.norm(a_cmd, axis=1, keepdims=True)
    a_cmd *= np.minimum(1.0, A_MAX / np.maximum(norm, 1e-12))
    a = a + (a_cmd - a) * DT_PHYS / attitude_lag_s
    v = v + a * DT_PHYS
    return p + v * DT_PHYS, v, a


def fly_tilt_limited(
    avoid: Avoidance,
    pos: np.ndarray,
    vel: np.ndarray,
    goal: np.ndarray,
    seconds: float,
    cylinders: np.ndarray,
    lag_s: float = 0.35,
    attitude_lag_s: float = 0.15,
) -> np.ndarray:
    """One point mass behind a tilt-limited autopilot; returns its building clearance per step.

    Like the fuzzy autopilot, each world axis saturates on its own before the total is scaled
    to a <= g tan 30 deg: a = clip((v_ref - v) / lag_s, +-A_MAX) per axis, then |a| <= A_MAX,
    reached through a first-order attitude lag. v_ref = vel_sp + (pos_sp - p). The decision
    logic's command: desired_vel = sat(1.5 /s (goal - p), 18 m/s).
    """
    p, v = pos.astype(float).copy(), vel.astype(float).copy()
    a = np.zeros_like(p)
    clearance = []
    for _ in range(round(seconds / DT_MISSION)):
        v_des = 1.5 * (goal - p)
        v_des *= np.minimum(1.0, 18.0 / np.linalg.norm(v_des, axis=1, keepdims=True))
        pos_sp, vel_sp = avoid(p, v, goal, v_des)
        for _ in range(round(DT_MISSION / DT_PHYS)):
            p, v, a = tilt_limited_step(p, v, a, pos_sp, vel_sp, lag_s, attitude_lag_s)
            clearance.append(cylinder_clearance(p, cylinders).min(axis=1))
    return np.array(clearance)


@pytest.mark.parametrize("sidestep", [0.5, 0.0])
@pytest.mark.parametrize(
    ("start", "vel", "goal"),
    [
        # The small end-to-end scenario at 26.5 s: a searcher at 8 m/s westward passes south of
        # the building while its goal lies ahead to the right; turning toward it, the command's
        # sideways part took the tilt from the braking and the UAV slid into the building.
        ([12.66, -7.04, 14.8], [-7.78, -2.08, 0.0], [7.8, -1.4, 14.8]),
        # The goal on the far side of the building.
        ([12.0, -7.0, 14.8], [-8.0, 0.0, 0.0], [-8.0, -4.0, 14.8]),
        ([12.0, -6.5, 14.8], [-8.0, 0.0, 0.0], [-6.0, -1.0, 14.8]),
    ],
)
def test_passing_building_at_8_mps_keeps_clear(
    start: list[float], vel: list[float], goal: list[float], sidestep: float
) -> None:
    radius = np.full(1, 0.3)
    avoid = Avoidance(
        CollisionWorld(SMALL_BUILDING, radius),
        AvoidanceParams(sidestep_gain=sidestep),
        np.full(1, 18.0),
        radius,
        DT_MISSION,
    )
    clearance = fly_tilt_limited(
        avoid, np.array([start]), np.array([vel]), np.array([goal]), 6.0, SMALL_BUILDING
    )
    assert clearance.min() > radius[0], f"centre-to-surface {clearance.min():.2f} m"


def test_projection_pass_matches_a_sequential_scan_per_vehicle() -> None:
    from mission.guidance import _project_pass

    rng = np.random.default_rng(8)
    n, k = 12, 90
    veh = rng.integers(0, n, size=k)
    toward = rng.normal(size=(k, 3))
    toward /= np.linalg.norm(toward, axis=1, keepdims=True)
    bound = rng.uniform(-2.0, 6.0, size=k)
    step = -toward + 0.3 * rng.normal(size=(k, 3))
    v0 = rng.normal(0.0, 8.0, size=(n, 3))
    rows = np.flatnonzero(rng.random(k) < 0.8)
    rows = rows[np.argsort(veh[rows], kind="stable")]
    v_fast, b_fast = v0.copy(), np.zeros(k, dtype=bool)
    moved = _project_pass(v_fast, rows, veh, toward, bound, step, b_fast)
    v_ref, b_ref = v0.copy(), np.zeros(k, dtype=bool)
    for r in rows:  # the plain cyclic projection, one row after the other
        excess = toward[r] @ v_ref[veh[r]] - bound[r]
        if excess > 1e-9:
            v_ref[veh[r]] += step[r] * excess
            b_ref[r] = True
    np.testing.assert_allclose(v_fast, v_ref, rtol=0, atol=1e-12)
    assert (b_fast == b_ref).all() and moved == bool(b_ref.any()) and b_ref.sum() >= 5


def test_searcher_reaches_a_slot_at_detection_range_of_a_target() -> None:
    """The stand-off: a UAV comes to 3 m of a target (detection radius, rho*) and stops there,
    and one aimed at the target's centre stops near the stand-off, never in contact."""
    coop = np.array([True, False])
    target = np.array([60.0, 0.0, 10.0])
    for goal_off, lo, hi in (([-3.0, 0.0, 0.0], 2.7, 3.3), ([0.0, 0.0, 0.0], 1.2, 2.0)):
        avoid = make(2, np.zeros((0, 4)), cooperative=coop)
        pos = np.array([[0.0, 0.0, 10.0], target])
        goal = np.array([target + goal_off, target])
        traj, min_pair, _ = fly(avoid, pos, np.zeros((2, 3)), goal, 25.0, np.zeros((0, 4)))
        final = float(np.linalg.norm(traj[-1, 0] - traj[-1, 1]))
        assert lo <= final <= hi, (goal_off, final)
        assert min_pair > 1.0


@pytest.mark.parametrize("lag", [0.3, 0.6, 1.0])
def test_member_on_its_slot_keeps_the_slot_setpoint_beside_a_jinking_target(lag: float) -> None:
    """A member on its slot 3 m from its target (1.5 m of clearance), the target coming at it
    at 1 m/s and the member's measured velocity lagging the target's by ``lag``: the closing
    speed is small and the slot setpoint (with the target's velocity as feed-forward) does not
    close on the target, so the member gets its slot, not the APF's lead-time command. With
    the influence radius grown by the closing speed it was under avoidance (the formation
    oscillated about fleeing targets and missed the capture tolerance for hundreds of s)."""
    coop = np.array([True, False])
    target, v_t = np.array([50.0, 50.0, 20.0]), np.array([1.0, 0.0, 0.0])
    slot = target + np.array([3.0, 0.0, 0.0])
    pos = np.array([slot, target])
    vel = np.array([v_t - [lag, 0.0, 0.0], v_t])
    avoid = make(2, np.zeros((0, 4)), cooperative=coop)
    desired_vel = np.array([v_t, v_t])
    pos_sp, vel_sp = avoid(pos, vel, pos, desired_vel)
    assert not avoid.last_active[0]
    np.testing.assert_array_equal(pos_sp[0], slot)
    np.testing.assert_array_equal(vel_sp[0], v_t)
    # ... while a member whose slot command would close on the target faster than it can
    # brake within its clearance is still braked (the constraint guards the approach).
    fast = np.array([pos[0], target])
    rush = np.array([[-6.0, 0.0, 0.0], v_t])
    avoid = make(2, np.zeros((0, 4)), cooperative=coop)
    pos_sp, vel_sp = avoid(fast, rush, np.array([target + np.array([1.6, 0.0, 0.0]), target]), rush)
    assert avoid.last_active[0]
    assert -vel_sp[0, 0] < -rush[0, 0]  # slower toward the target than it was


def test_building_margin_sets_the_stop_distance_from_a_wall() -> None:
    """A UAV at 8 m/s with its goal behind a building stops in front of it; the building margin
    (0.6 m by default, apart from the 0.3 m between vehicles) moves the stop out one for one."""
    stops = []
    for margin in (0.6, 0.3):
        radius = np.full(1, 0.3)
        avoid = Avoidance(CollisionWorld(BUILDING, radius),
                          AvoidanceParams(building_margin_m=margin), np.full(1, 18.0), radius,
                          DT_MISSION)  # fmt: skip
        pos, vel = np.array([[20.0, 0.0, 10.0]]), np.array([[8.0, 0.0, 0.0]])
        _, _, min_bld = fly(avoid, pos, vel, np.array([[60.0, 0.0, 10.0]]), 15.0, BUILDING)
        stops.append(float(min_bld[0]))
    assert stops[0] > 0.3 + 0.6
    assert stops[0] - stops[1] == pytest.approx(0.3, abs=0.05)


def test_a_building_constraint_holds_against_a_team_mate_pushing_towards_it() -> None:
    """The state of seed 108 of the paper scenario at 72 s (uav8 and uav4, building 4): uav8
    climbs 1.4 m from the wall (centre to surface) with its goal beyond the building, uav4 is
    13.6 m away on the other side flying at it, so the pair constraint pushes uav8 towards the
    building (normals 150 deg apart). The command must not close on the building faster than
    its braking bound allows; one last projection pass left it at 0.96 m/s against 0.53 m/s,
    and uav8 touched the building."""
    cyl = np.array([[50.0, 100.0, 30.0, 6.0]])
    avoid = make(
        2, cyl, bounds_enu_m=(np.array([-19.0, -19.0, 0.0]), np.array([219.0] * 2 + [99.0]))
    )
    pos = np.array([[45.2007, 105.6175, 31.9899], [37.5154, 114.7748, 38.5513]])
    vel = np.array([[0.5938, -0.5536, 5.3960], [4.3346, -5.2926, -1.3516]])
    goal = np.array([[151.0, 37.0, 31.25], [55.0, 109.0, 37.0833]])
    v_des = np.array([[15.1016, -9.7944, -0.1056], [17.0378, -5.6272, -1.4305]])
    avoid.last_active = np.array([True, True])
    avoid._last_cmd = np.array([[0.6462, -0.6202, 5.1899], [5.7557, -4.6242, -1.3000]])
    _, vel_sp = avoid(pos, vel, goal, v_des)
    r = pos[0, :2] - cyl[0, :2]
    toward = np.append(-r / np.linalg.norm(r), 0.0)
    clearance = float(np.linalg.norm(r)) - 6.0 - 0.3 - avoid.params.building_margin_m
    allowed = float(allowed_closing_speed(clearance, avoid.decel_mps2, avoid.tau_s))
    assert 0.4 < allowed < 0.7  # the case: close to the wall, little closing speed allowed
    assert float(vel_sp[0] @ toward) <= allowed + 1e-3  # FCL distances: ~1e-5 relative


def test_four_team_mates_converging_on_their_slots_can_turn() -> None:
    """Four UAVs come at their slots (the tetrahedron of radius 3 m) from 20-40 m, each at
    8-16 m/s from its own side, as a team does after its allocation. The braking-before-turning
    cap acted on every pair row with a slight braking deviation and held the commands within
    tenths of a m/s of the measured velocities: 19.1 s until all four were within 1 m of their
    slots (the full-stack case: seed 35 of the paper scenario lost its target). Deviations below
    the autopilot's saturation are left alone: 13.8 s (closest pair 2.8 m, was 1.5 m)."""
    slots = np.array([0.0, 0.0, 25.0]) + 3.0 * np.array(
        [[0.0, 0.0, 1.0], [0.943, 0.0, -1 / 3], [-0.471, 0.816, -1 / 3], [-0.471, -0.816, -1 / 3]]
    )
    p = np.array(
        [[-0.1, -24.7, 37.4], [14.3, 30.1, 13.4], [14.3, -18.3, 34.8], [-13.9, 19.1, 53.5]]
    )
    v = np.array([[6.4, 3.9, -6.1], [-0.7, -13.9, 0.2], [-6.1, 12.8, -7.2], [6.2, -6.0, -4.9]])
    avoid = make(4, np.zeros((0, 4)))
    assert avoid.params.brake_free_deviation_mps == 1.5
    a = np.zeros_like(p)
    lag_s, attitude_lag_s = 0.35, 0.15  # the per-axis saturated autopilot of fly_tilt_limited
    settled_s, min_pair, t_s = None, np.inf, 0.0
    for _ in range(round(30.0 / DT_MISSION)):
        err = slots - p
        d = np.linalg.norm(err, axis=1, keepdims=True)
        # The mission's approach law: linear (0.7 /s) near the slot, a 2.5 m/s^2 braking curve out.
        v_des = err / np.maximum(d, 1e-9) * np.minimum(0.7 * d, np.sqrt(2.0 * 2.5 * d))
        pos_sp, vel_sp = avoid(p, v, slots, v_des)
        for _ in range(round(DT_MISSION / DT_PHYS)):
            p, v, a = tilt_limited_step(p, v, a, pos_sp, vel_sp, lag_s, attitude_lag_s)
            t_s += DT_PHYS
            pair = np.linalg.norm(p[:, None] - p[None], axis=2)[np.triu_indices(4, 1)]
            min_pair = min(min_pair, float(pair.min()))
            if settled_s is None and np.linalg.norm(slots - p, axis=1).max() < 1.0:
                settled_s = t_s
    assert settled_s is not None and settled_s < 16.0, f"settled at {settled_s} s"
    assert min_pair > 2.0, f"closest pair {min_pair:.2f} m"


def test_braking_hard_for_a_building_holds_altitude() -> None:
    """A searcher at 15 m/s, 25 m from a building and sinking at 2 m/s, wants to go down to a
    goal behind it. It must brake at most of its tilt, and the tilt limit gives (g + a_z) tan
    30 deg of horizontal acceleration: braking, its command does not descend (seed 71 of the
    paper scenario sank from 19.6 m to 5 m while braking and hit the building). Off, the
    command keeps the measured sink (braking before turning leaves no room for more)."""
    building = np.array([[50.0, 100.0, 30.0, 6.0]])
    pos = np.array([[80.0, 92.0, 18.0]])
    vel = np.array([[-15.0, 1.0, -2.0]])
    goal = np.array([[40.0, 100.0, 3.0]])
    v_des = 18.0 * (goal - pos) / np.linalg.norm(goal - pos)
    r = pos[0, :2] - building[0, :2]
    toward = np.append(-r / np.linalg.norm(r), 0.0)
    on = make(1, building)
    clearance = float(np.linalg.norm(r)) - 6.0 - 0.3 - on.params.building_margin_m
    allowed = float(allowed_closing_speed(clearance, on.decel_mps2, on.tau_s))
    assert float(vel[0] @ toward) > allowed + 2.0  # the case: it must brake hard
    _, vel_on = on(pos, vel, goal, v_des)
    assert vel_on[0, 2] == pytest.approx(0.0, abs=1e-12)
    assert float(vel_on[0] @ toward) <= allowed + 1e-3  # and it still brakes to its curve
    off = make(1, building, params=AvoidanceParams(brake_hold_share=None))
    _, vel_off = off(pos, vel, goal, v_des)
    assert vel_off[0, 2] == pytest.approx(vel[0, 2], abs=1e-3)


def test_a_descent_far_from_any_building_is_not_held() -> None:
    """The same descent with the building 120 m away: nothing to brake for, the command
    descends."""
    building = np.array([[-40.0, 100.0, 30.0, 6.0]])
    avoid = make(1, building)
    pos = np.array([[80.0, 92.0, 18.0]])
    vel = np.array([[-15.0, 1.0, -2.0]])
    goal = np.array([[40.0, 100.0, 3.0]])
    v_des = 18.0 * (goal - pos) / np.linalg.norm(goal - pos)
    _, vel_sp = avoid(pos, vel, goal, v_des)
    assert vel_sp[0, 2] < -2.0


def fly_quadrotor(
    params: AvoidanceParams,
    pos: tuple[float, float, float],
    vel: tuple[float, float, float],
    goal: tuple[float, float, float],
    cylinders: np.ndarray,
    seconds: float,
) -> float:
    """One searcher sent at 18 m/s toward ``goal``, behind the project's fuzzy autopilot and the
    quadrotor model (numpy reference, 100 Hz), guided at 20 Hz; its minimum centre-to-surface
    distance to the buildings [m]."""
    from bridge.autopilot import Autopilot
    from bridge.dynamics import TABLE_I, NumpyFleet
    from bridge.setpoints import SetpointTable

    x0 = np.zeros((1, 12))
    x0[0, 0:3], x0[0, 3:6] = pos, vel
    fleet = NumpyFleet(1, TABLE_I, x0, DT_PHYS)
    autopilot = Autopilot(fleet.params, 18.0)
    table = SetpointTable(1, x0[:, 0:3], [0.0])
    avoid = make(1, cylinders, params=params)
    target = np.array(goal, dtype=float)
    x, closest = fleet.states, np.inf
    for _ in range(round(seconds / DT_MISSION)):
        to_goal = target - x[0, 0:3]
        v_des = 18.0 * to_goal / max(float(np.linalg.norm(to_goal)), 1e-9)
        pos_sp, vel_sp = avoid(x[:, 0:3], x[:, 3:6], target[None], v_des[None])
        table.set(0, pos=pos_sp[0], vel=vel_sp[0])
        for _ in range(round(DT_MISSION / DT_PHYS)):
            x = fleet.step(autopilot.compute(x, table))
            closest = min(closest, float(cylinder_clearance(x[:, 0:3], cylinders).min()))
    return closest


def test_holding_altitude_keeps_the_thrust_for_braking() -> None:
    """Through the fuzzy autopilot and the quadrotor model: a searcher at 18 m/s heading
    straight for a building 44 m ahead (past its planned braking curve: it must brake at
    nearly the full tilt), sinking at 2 m/s, with its goal behind the building and 17 m lower.
    Descending as its goal asks, its thrust drops and with it the horizontal braking: it hits
    the building. Braking holds altitude: it stops clear."""
    building = np.array([[50.0, 100.0, 30.0, 6.0]])
    start, vel, goal = (90.0, 100.0, 19.6), (-18.0, 0.0, -2.0), (30.0, 100.0, 3.0)
    off = fly_quadrotor(AvoidanceParams(brake_hold_share=None), start, vel, goal, building, 10.0)
    on = fly_quadrotor(AvoidanceParams(), start, vel, goal, building, 10.0)
    assert off < 0.0
    assert on > 1.0
