"""The numpy reference dynamics: closed forms, an independent rotation-matrix check, ground."""

from __future__ import annotations

import numpy as np
import pytest

from bridge.dynamics import TABLE_I, NumpyFleet, VehicleParams, derivatives


def _rot_zyx(phi: float, theta: float, psi: float) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = (np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta),
                              np.cos(psi), np.sin(psi))  # fmt: skip
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return rz @ ry @ rx


def test_translational_acceleration_is_thrust_along_body_z() -> None:
    rng = np.random.default_rng(3)
    n = 20
    p = VehicleParams.from_mapping(n, {"m": rng.uniform(0.5, 2.0, n)})
    x = rng.normal(size=(n, 12))
    u = rng.normal(size=(n, 4)) + np.array([10.0, 0, 0, 0])
    dx = derivatives(x, u, p)
    for i in range(n):
        b3 = _rot_zyx(*x[i, 6:9])[:, 2]
        want = b3 * u[i, 0] / p.m[i] - [0, 0, TABLE_I["g"]] - [0, 0, TABLE_I["d"] * x[i, 5]]
        np.testing.assert_allclose(dx[i, 3:6], want, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(dx[:, 0:3], x[:, 3:6])
    np.testing.assert_array_equal(dx[:, 6:9], x[:, 9:12])


def test_hover_is_an_exact_equilibrium() -> None:
    x0 = np.zeros((1, 12))
    x0[0, 0:3] = [1.0, -2.0, 10.0]
    with NumpyFleet(1, {}, x0, 0.01) as fleet:
        for _ in range(200):
            x = fleet.step([[TABLE_I["m"] * TABLE_I["g"], 0, 0, 0]])
    np.testing.assert_array_equal(x, x0)
    assert fleet.time_s == pytest.approx(2.0)


def test_free_fall_matches_closed_form_with_drag() -> None:
    g, d, z0, t = TABLE_I["g"], TABLE_I["d"], 1000.0, 5.0
    x0 = np.zeros((1, 12))
    x0[0, 2] = z0
    with NumpyFleet(1, {}, x0, 0.01) as fleet:
        for _ in range(500):
            x = fleet.step(np.zeros((1, 4)))
    vz = g / d * np.expm1(-d * t)
    # z0 - g/d (t + expm1(-d t)/d), by its series to avoid the cancellation
    z = z0 - g * (t**2 / 2 - d * t**3 / 6 + d**2 * t**4 / 24)
    assert x[0, 5] == pytest.approx(vz, rel=1e-12)
    assert x[0, 2] == pytest.approx(z, abs=1e-9)


def test_constant_torque_spins_up_linearly() -> None:
    x0 = np.zeros((1, 12))
    x0[0, 2] = 10.0
    u = np.array([[TABLE_I["m"] * TABLE_I["g"], 0.01, 0.0, 0.0]])
    with NumpyFleet(1, {}, x0, 0.1) as fleet:
        x = fleet.step(u)
    p_dot = 0.01 * TABLE_I["l"] / TABLE_I["Jxx"]
    assert x[0, 9] == pytest.approx(p_dot * 0.1, rel=1e-12)
    assert x[0, 6] == pytest.approx(p_dot * 0.1**2 / 2, rel=1e-9)


def test_ground_stops_a_falling_vehicle_and_keeps_it_resting() -> None:
    x0 = np.zeros((2, 12))
    x0[:, 2] = 1.0
    x0[:, 3] = 2.0
    u = np.zeros((2, 4))
    u[1, 0] = 2.0 * TABLE_I["g"]  # vehicle 1 climbs away
    with NumpyFleet(2, {}, x0, 0.05) as fleet:
        for _ in range(40):
            x = fleet.step(u)
    assert x[0, 2] == 0.0 and np.all(x[0, 3:6] == 0.0)
    assert x[1, 2] > 1.0


def test_fleet_step_equals_single_vehicle_steps_and_substeps_are_consistent() -> None:
    rng = np.random.default_rng(5)
    n = 6
    x0 = rng.normal(size=(n, 12))
    x0[:, 2] += 20.0
    u = rng.normal(size=(n, 4)) + np.array([10.0, 0, 0, 0])
    params = {"m": rng.uniform(0.8, 1.5, n)}
    with NumpyFleet(n, params, x0, 0.01) as fleet:
        together = fleet.step(u)
    for i in range(n):
        with NumpyFleet(1, {"m": params["m"][i : i + 1]}, x0[i : i + 1], 0.01) as one:
            np.testing.assert_array_equal(one.step(u[i : i + 1]), together[i : i + 1])
    with NumpyFleet(n, params, x0, 0.005) as fleet:
        fleet.step(u)
        halves = fleet.step(u)
    np.testing.assert_allclose(halves, together, rtol=0, atol=1e-12)


def test_params_and_shapes_are_checked() -> None:
    p = VehicleParams.from_mapping(3, {"m": [1.0, 1.2, 1.0]})
    assert p.m.tolist() == [1.0, 1.2, 1.0] and p.Jzz.tolist() == [0.04] * 3
    with pytest.raises(ValueError, match="unknown"):
        VehicleParams.from_mapping(2, {"mass": 1.0})
    with pytest.raises(ValueError, match=r"expected shape \(2\)"):
        VehicleParams.from_mapping(2, {"m": [1.0, 1.0, 1.0]})
    with pytest.raises(ValueError, match=r"\(n, 4\)|\(2, 4\)"):
        NumpyFleet(2, {}, np.zeros((2, 12)), 0.01).step(np.zeros((2, 3)))
