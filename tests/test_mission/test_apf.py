"""The improved APF (eq. 28-34): forces are the gradients of the potentials."""

from __future__ import annotations

import numpy as np
import pytest

from mission import apf


def numeric_gradient(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of a row-wise scalar function f: (k, 3) -> (k,)."""
    g = np.zeros_like(x)
    for a in range(3):
        e = np.zeros(3)
        e[a] = h
        g[:, a] = (f(x + e) - f(x - e)) / (2 * h)
    return g


def test_attractive_force_is_negative_gradient_and_vanishes_at_goal() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(20, 3)) * 5
    goal = rng.normal(size=(20, 3))
    grad = numeric_gradient(lambda p: apf.attractive_potential(p, goal, 1.7), x)
    np.testing.assert_allclose(apf.attractive_force(x, goal, 1.7), -grad, atol=1e-6)
    assert np.all(apf.attractive_force(goal, goal, 1.7) == 0.0)


@pytest.mark.parametrize(
    ("n", "dims", "cap"), [(2.0, 3, None), (3.0, 3, None), (2.0, 2, None), (2.0, 3, 1.5)]
)
def test_repulsive_force_is_negative_gradient(n: float, dims: int, cap: float | None) -> None:
    rng = np.random.default_rng(1)
    k = 200
    obstacle = rng.normal(size=(k, 3))
    direction = rng.normal(size=(k, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    x = obstacle + direction * rng.uniform(0.35, 1.9, size=(k, 1))
    goal = x + rng.normal(size=(k, 3)) * 2
    args = (30.0, 1.2, n, 0.2, dims, cap)  # rho = centre distance - 0.2; rho0 = 1.2
    force = apf.repulsive_force(x, obstacle, goal, *args)
    grad = numeric_gradient(lambda p: apf.repulsive_potential(p, obstacle, goal, *args), x)
    rho = np.linalg.norm(x - obstacle, axis=1) - 0.2
    smooth = np.abs(rho - 1.2) > 1e-3  # the potential is C1 across rho0 but skip the seam
    if cap is not None:
        d = apf.distance_factor(x, goal, n, dims)
        smooth &= np.abs(d - cap**n) > 1e-3
    assert smooth.sum() > 150
    np.testing.assert_allclose(force[smooth], -grad[smooth], rtol=1e-5, atol=1e-5)
    assert np.any(np.abs(force) > 1.0)  # the test is not comparing zeros


def test_repulsive_force_is_zero_beyond_influence_radius() -> None:
    rng = np.random.default_rng(2)
    obstacle = np.zeros((50, 3))
    direction = rng.normal(size=(50, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    outside = direction * rng.uniform(1.2001, 50.0, size=(50, 1))
    goal = rng.normal(size=(50, 3)) * 20
    f = apf.repulsive_force(outside, obstacle, goal, 30.0, 1.2, 2.0)
    assert np.all(f == 0.0)
    assert np.all(apf.repulsive_potential(outside, obstacle, goal, 30.0, 1.2, 2.0) == 0.0)
    inside = direction * 1.0
    assert np.all(
        np.linalg.norm(apf.repulsive_force(inside, obstacle, goal, 30.0, 1.2, 2.0), axis=1) > 0
    )


def test_paper_2d_distance_factor_ignores_height() -> None:
    x = np.array([[1.0, 2.0, 30.0]])
    goal = np.array([[0.0, 0.0, 0.0]])
    assert apf.distance_factor(x, goal, 2.0, dims=2)[0] == pytest.approx(5.0)
    assert apf.distance_factor(x, goal, 2.0, dims=3)[0] == pytest.approx(905.0)


def test_uav_repulsion_is_negative_gradient_of_eq34() -> None:
    rng = np.random.default_rng(4)
    n = 6
    pos = rng.uniform(0, 2.0, size=(n, 3))
    goal = pos + rng.normal(size=(n, 3))
    i, j = np.triu_indices(n, k=1)
    kw = {"k_rep": 30.0, "rho0": 1.2, "n": 2.0}
    force = apf.uav_repulsion(pos, goal, i, j, **kw)
    for v in range(n):

        def u_v(p_v: np.ndarray, v: int = v) -> np.ndarray:
            out = np.empty(len(p_v))
            for r, row in enumerate(p_v):
                q = pos.copy()
                q[v] = row
                out[r] = apf.uav_repulsion_potential(q, goal, i, j, **kw)[v]
            return out

        grad = numeric_gradient(u_v, pos[v : v + 1])
        np.testing.assert_allclose(force[v], -grad[0], rtol=1e-5, atol=1e-5)
    assert np.abs(force).max() > 1.0


def descend(goal: np.ndarray, obstacle: np.ndarray, start: np.ndarray, n: float) -> np.ndarray:
    """Point mass moving along F_att + F_rep (speed-limited), as APF guidance does."""
    x = start[None].astype(float)
    g = goal[None]
    o = obstacle[None]
    dt = 0.01
    for _ in range(4000):
        f = apf.attractive_force(x, g, 1.0) + apf.repulsive_force(x, o, g, 30.0, 1.2, n)
        speed = np.linalg.norm(f)
        if speed > 5.0:
            f *= 5.0 / speed
        x = x + f * dt
    return x[0]


def test_goal_near_obstacle_is_reachable_with_distance_factor() -> None:
    obstacle = np.array([0.0, 0.0, 5.0])
    goal = np.array([0.8, 0.0, 5.0])  # inside the obstacle's influence radius (1.2 m)
    start = np.array([6.0, 1.0, 5.0])
    improved = descend(goal, obstacle, start, n=2.0)
    classic = descend(goal, obstacle, start, n=0.0)  # D^0 = 1: the classic repulsive field
    assert np.linalg.norm(improved - goal) < 1e-3
    assert np.linalg.norm(classic - goal) > 0.1  # the local minimum the factor removes
