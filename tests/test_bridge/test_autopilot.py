"""Closed-loop behaviour of the tracking autopilot on the numpy reference (and the FMU)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bridge.autopilot import Autopilot, AutopilotGains, total_tilt_rad
from bridge.dynamics import TABLE_I, NumpyFleet, VehicleParams
from bridge.setpoints import SetpointTable

TILT_LIMIT_DEG = 30.0


def _fmu_available() -> bool:
    try:
        import fmus

        fmus.fmu_path()
    except (ImportError, FileNotFoundError):
        return False
    return True


def _fly(
    x0: np.ndarray,
    target: np.ndarray,
    seconds: float,
    yaw: float = 0.0,
    controller: str = "fuzzy",
    physics: str = "numpy",
    max_speed: float = 18.0,
) -> np.ndarray:
    """Trajectory (steps + 1, 12) of one vehicle flown to a position setpoint."""
    if physics == "fmu":
        from bridge.cosim import CosimMaster

        fleet = CosimMaster(1, TABLE_I, x0, 0.01)
    else:
        fleet = NumpyFleet(1, TABLE_I, x0, 0.01)
    ap = Autopilot(VehicleParams.from_mapping(1, TABLE_I), max_speed, controller=controller)  # type: ignore[arg-type]
    sp = SetpointTable(1, x0[:, 0:3], [yaw])
    sp.set(0, pos=target, yaw_rad=yaw)
    out = [x0[0].copy()]
    with fleet:
        x = fleet.states
        for _ in range(round(seconds / 0.01)):
            x = fleet.step(ap.compute(x, sp))
            out.append(x[0].copy())
    return np.array(out)


def _start(yaw: float = 0.0) -> np.ndarray:
    x0 = np.zeros((1, 12))
    x0[0, 0:3] = [0.0, 0.0, 10.0]
    x0[0, 8] = yaw
    return x0


TARGET = np.array([20.0, 20.0, 15.0])


@pytest.fixture(scope="module")
def diagonal() -> np.ndarray:
    return _fly(_start(), TARGET, 20.0)


@pytest.mark.parametrize("controller", ["fuzzy", "pd"])
def test_diagonal_step_settles_without_overshoot_or_excess_tilt(controller: str) -> None:
    traj = _fly(_start(), TARGET, 20.0, controller=controller)
    t = np.arange(len(traj)) * 0.01
    err = np.linalg.norm(traj[:, 0:3] - TARGET, axis=1)
    assert np.all(err[t >= 15.0] < 0.1)
    start = np.array([0.0, 0.0, 10.0])
    overshoot = (traj[:, 0:3] - TARGET) * np.sign(TARGET - start)
    assert np.all(overshoot.max(axis=0) < 0.1 * np.abs(TARGET - start))
    assert np.degrees(total_tilt_rad(traj).max()) <= TILT_LIMIT_DEG + 1e-6


def test_yawed_vehicle_flies_the_same_world_trajectory(diagonal: np.ndarray) -> None:
    yawed = _fly(_start(math.pi / 2), TARGET, 20.0, yaw=math.pi / 2)
    np.testing.assert_allclose(yawed[:, 0:6], diagonal[:, 0:6], atol=1e-3)
    np.testing.assert_allclose(yawed[:, 8], math.pi / 2, atol=1e-9)
    assert np.degrees(total_tilt_rad(yawed).max()) <= TILT_LIMIT_DEG + 1e-6


def test_frames_positive_x_error_pitches_up_positive_y_error_rolls_negative() -> None:
    x_traj = _fly(_start(), np.array([5.0, 0.0, 10.0]), 0.3)
    assert x_traj[-1, 7] > 0.05 and abs(x_traj[-1, 6]) < 1e-9
    y_traj = _fly(_start(), np.array([0.0, 5.0, 10.0]), 0.3)
    assert y_traj[-1, 6] < -0.05 and abs(y_traj[-1, 7]) < 1e-9
    # the same error for a vehicle facing North is a roll (body left = -East)
    yawed = _fly(_start(math.pi / 2), np.array([5.0, 0.0, 10.0]), 0.3, yaw=math.pi / 2)
    assert yawed[-1, 6] > 0.05 and abs(yawed[-1, 7]) < 1e-9


@pytest.mark.parametrize(
    "physics",
    [
        "numpy",
        pytest.param(
            "fmu",
            marks=pytest.mark.skipif(not _fmu_available(), reason="Quadcopter.fmu not built"),
        ),
    ],
)
def test_hover_holds_zero_error(physics: str) -> None:
    x0 = _start()
    traj = _fly(x0, x0[0, 0:3], 10.0, physics=physics)
    assert np.abs(traj[:, 0:3] - x0[0, 0:3]).max() < 1e-6


def test_fleet_call_equals_single_vehicle_calls_exactly() -> None:
    rng = np.random.default_rng(7)
    n = 9
    params = VehicleParams.from_mapping(n, {"m": rng.uniform(0.8, 1.4, n)})
    ap = Autopilot(params, rng.uniform(10, 18, n))
    x = np.zeros((n, 12))
    x[:, 0:3] = rng.normal(0, 20, (n, 3))
    x[:, 3:6] = rng.normal(0, 5, (n, 3))
    x[:, 6:9] = rng.normal(0, 0.2, (n, 3))
    x[:, 9:12] = rng.normal(0, 0.5, (n, 3))
    sp = SetpointTable(n, rng.normal(0, 20, (n, 3)), rng.uniform(-3, 3, n))
    for i in range(n):
        kind = i % 4
        if kind == 1:
            sp.set(i, vel=rng.normal(0, 4, 3))
        elif kind == 2:
            sp.set(i, pos=rng.normal(0, 20, 3), vel=rng.normal(0, 4, 3), acc=rng.normal(0, 1, 3))
        elif kind == 3:
            sp.set(i, acc=rng.normal(0, 1, 3))
    u = ap.compute(x, sp)
    for i in range(n):
        one = SetpointTable(1, sp.pos[i : i + 1], sp.yaw[i : i + 1])
        one.pos[:], one.vel[:], one.acc[:] = sp.pos[i], sp.vel[i], sp.acc[i]
        one.has_pos[:], one.has_vel[:], one.has_acc[:] = sp.has_pos[i], sp.has_vel[i], sp.has_acc[i]
        np.testing.assert_array_equal(
            ap.take(slice(i, i + 1)).compute(x[i : i + 1], one), u[i : i + 1]
        )


def test_velocity_only_setpoint_is_tracked() -> None:
    x0 = _start()
    fleet = NumpyFleet(1, TABLE_I, x0, 0.01)
    ap = Autopilot(fleet.params, 18.0)
    sp = SetpointTable(1, x0[:, 0:3], [0.0])
    sp.set(0, vel=[3.0, -2.0, 1.0])
    x = fleet.states
    for _ in range(800):
        x = fleet.step(ap.compute(x, sp))
    np.testing.assert_allclose(x[0, 3:6], [3.0, -2.0, 1.0], atol=1e-3)


def test_max_speed_and_thrust_bounds_are_enforced() -> None:
    x0 = _start()
    fleet = NumpyFleet(1, TABLE_I, x0, 0.01)
    ap = Autopilot(fleet.params, 16.0, thrust_max_n=20.0)
    sp = SetpointTable(1, x0[:, 0:3], [0.0])
    sp.set(0, pos=[400.0, 300.0, 200.0])
    x = fleet.states
    speeds, thrusts = [], []
    for _ in range(3000):
        u = ap.compute(x, sp)
        thrusts.append(u[0, 0])
        x = fleet.step(u)
        speeds.append(np.linalg.norm(x[0, 3:6]))
    assert max(speeds) < 16.0 * 1.02
    assert max(speeds[-500:]) > 15.0  # it does fly at the limit
    assert 0.0 <= min(thrusts) and max(thrusts) <= 20.0


def test_total_tilt_limit_scales_both_axes() -> None:
    ap = Autopilot(VehicleParams.from_mapping(1, {}), 18.0, AutopilotGains(max_tilt_rad=0.2))
    x0 = _start()
    sp = SetpointTable(1, x0[:, 0:3], [0.0])
    sp.set(0, pos=[100.0, 100.0, 10.0])
    fleet = NumpyFleet(1, TABLE_I, x0, 0.01)
    x = fleet.states
    tilt = []
    for _ in range(300):
        x = fleet.step(ap.compute(x, sp))
        tilt.append(total_tilt_rad(x)[0])
    assert max(tilt) <= 0.2 + 1e-6 and max(tilt) > 0.19
    assert x[0, 6] == pytest.approx(-math.asin(math.sin(x[0, 7]) * math.cos(x[0, 6])), rel=1e-3)


def test_braking_a_fast_climb_keeps_thrust_above_the_floor() -> None:
    """A vehicle climbing at 15 m/s told to hold its altitude brakes without cutting the thrust
    to zero (zero thrust would leave it no horizontal authority)."""
    params = VehicleParams.from_mapping(1, {})
    ap = Autopilot(params, np.array([18.0]))
    state = np.zeros((1, 12))
    state[0, 2] = 20.0
    state[0, 5] = 15.0
    sp = SetpointTable(1, np.array([[3.0, 0.0, 20.0]]), np.zeros(1))
    u = ap.compute(state, sp)
    floor = AutopilotGains().min_thrust_g * 9.81 * 1.0
    assert u[0, 0] == pytest.approx(floor, rel=1e-9)
    assert u[0, 0] > 0.0
