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


def make(n: int, cylinders: np.ndarray, mode: str = "safe", **kw: object) -> Avoidance:
    radius = np.full(n, 0.3)
    world = CollisionWorld(cylinders, radius)
    return Avoidance(world, AvoidanceParams(mode=mode), np.full(n, 18.0), radius, DT_MISSION, **kw)  # type: ignore[arg-type]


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
