"""The simulated radio: latency, range, seeded loss."""

import numpy as np
import pytest

from mission.radio import Radio


def positions(n, spacing=10.0):
    p = np.zeros((n, 3))
    p[:, 0] = np.arange(n) * spacing
    return p


def test_latency_delays_delivery():
    r = Radio(3, np.inf, 0.2, 0.0, np.random.default_rng(0))
    r.send(1.0, 0, [1], {"x": 1})
    assert r.deliver(1.1, positions(3)) == []
    assert r.deliver(1.2, positions(3)) == [(1, {"x": 1})]
    assert r.deliver(5.0, positions(3)) == []


def test_broadcast_reaches_everyone_in_range_but_the_sender():
    r = Radio(4, 25.0, 0.0, 0.0, np.random.default_rng(0))
    r.send(0.0, 1, None, "hi")
    got = sorted(rec for rec, _ in r.deliver(0.0, positions(4)))
    assert got == [0, 2, 3]  # node 3 is 20 m from node 1
    r.send(0.0, 0, None, "far")
    assert sorted(rec for rec, _ in r.deliver(0.0, positions(4))) == [1, 2]  # 30 m > 25 m


def test_range_is_checked_at_delivery_time():
    r = Radio(2, 15.0, 1.0, 0.0, np.random.default_rng(0))
    r.send(0.0, 0, [1], "m")
    assert r.deliver(1.0, positions(2, 20.0)) == []
    assert r.dropped == 1


def test_silent_nodes_neither_send_nor_receive():
    r = Radio(3, np.inf, 0.0, 0.0, np.random.default_rng(0))
    r.send(0.0, 0, None, "a")
    r.send(0.0, 2, [1], "b")
    got = r.deliver(0.0, positions(3), active=np.array([True, True, False]))
    assert got == [(1, "a")]


def test_loss_is_seeded_and_near_its_probability():
    def run(seed):
        r = Radio(2, np.inf, 0.0, 0.3, np.random.default_rng(seed))
        for k in range(4000):
            r.send(0.0, 0, [1], k)
        return [p for _, p in r.deliver(0.0, positions(2))]

    a, b = run(3), run(3)
    assert a == b
    assert len(a) / 4000 == pytest.approx(0.7, abs=0.03)
    assert a != run(4)


def test_bad_loss_rejected():
    with pytest.raises(ValueError, match="loss"):
        Radio(2, 1.0, 0.0, 1.5, np.random.default_rng(0))
