"""Setpoint table: enabled fields, rejection of non-finite values, hold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bridge.setpoints import SetpointError, SetpointTable


def _table() -> SetpointTable:
    return SetpointTable(2, [[0.0, 0.0, 10.0], [5.0, 5.0, 5.0]], [0.0, 1.0])


def test_initial_setpoint_is_a_position_hold() -> None:
    sp = _table()
    assert sp.has_pos.all() and not sp.has_vel.any() and not sp.has_acc.any()
    assert sp.pos[1].tolist() == [5.0, 5.0, 5.0] and sp.yaw[1] == 1.0


def test_set_enables_the_given_fields_only() -> None:
    sp = _table()
    sp.set(0, vel=[1.0, 2.0, 3.0], yaw_rad=3 * math.pi / 2)
    assert not sp.has_pos[0] and sp.has_vel[0] and not sp.has_acc[0]
    assert sp.vel[0].tolist() == [1.0, 2.0, 3.0]
    assert sp.yaw[0] == pytest.approx(-math.pi / 2)
    sp.set(0, pos=[1, 1, 1], acc=[0, 0, 1])
    assert sp.has_pos[0] and not sp.has_vel[0] and sp.has_acc[0]
    assert sp.yaw[0] == pytest.approx(-math.pi / 2)  # kept
    assert sp.has_pos[1] and sp.pos[1].tolist() == [5.0, 5.0, 5.0]  # other vehicle untouched


@pytest.mark.parametrize(
    "kwargs",
    [
        {"pos": [0.0, math.nan, 1.0]},
        {"pos": [1.0, 2.0, 3.0], "vel": [math.inf, 0.0, 0.0]},
        {"acc": [0.0, 0.0, -math.nan]},
        {"pos": [1.0, 2.0, 3.0], "yaw_rad": math.nan},
        {"pos": [1.0, 2.0]},
        {},
    ],
)
def test_invalid_update_raises_and_keeps_the_last_valid_setpoint(kwargs: dict) -> None:
    sp = _table()
    sp.set(0, pos=[1.0, 2.0, 3.0], vel=[0.5, 0.0, 0.0], yaw_rad=0.25)
    before = [a.copy() for a in (sp.pos, sp.vel, sp.acc, sp.yaw, sp.has_pos, sp.has_vel)]
    with pytest.raises(SetpointError):
        sp.set(0, **kwargs)
    after = (sp.pos, sp.vel, sp.acc, sp.yaw, sp.has_pos, sp.has_vel)
    for b, a in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


def test_hold_replaces_a_velocity_setpoint() -> None:
    sp = _table()
    sp.set(1, vel=[3.0, 0.0, 0.0])
    sp.hold(1, [7.0, 8.0, 9.0], 0.5)
    assert sp.has_pos[1] and not sp.has_vel[1] and sp.vel[1].tolist() == [0.0, 0.0, 0.0]
    assert sp.pos[1].tolist() == [7.0, 8.0, 9.0] and sp.yaw[1] == 0.5
    with pytest.raises(IndexError):
        sp.hold(2, [0.0, 0.0, 0.0], 0.0)
