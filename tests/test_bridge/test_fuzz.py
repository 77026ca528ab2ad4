"""MAVLink fuzzing in lockstep: junk sent at a flying vehicle changes nothing and is counted."""

from __future__ import annotations

import socket

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from bridge.simulator import Simulator, VehicleSpec
from mission.link import FleetLink

P = {"m": 1.0, "g": 9.81, "Jxx": 0.03, "Jyy": 0.03, "Jzz": 0.04, "l": 0.2, "d": 3.13e-5}
TICKS = 200
JUNK_PER_TICK = 500  # 100,000 datagrams in all


class _Sink:
    def __init__(self) -> None:
        self.buf = b""

    def write(self, b: bytes) -> None:
        self.buf += b


def _valid_packets() -> list[bytes]:
    """Well-formed packets a stranger might send: commands and setpoints for other systems."""
    sink = _Sink()
    enc = mavlink2.MAVLink(sink, srcSystem=77, srcComponent=1)
    out = []
    for msg in (
        enc.command_long_encode(99, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0),  # arm, other system
        enc.set_position_target_local_ned_encode(
            0, 99, 1, 1, 3576, 100.0, 100.0, -50.0, 0, 0, 0, 0, 0, 0, 0, 0
        ),
        enc.param_request_list_encode(99, 1),
    ):
        out.append(bytes(msg.pack(enc)))
    return out


def _junk(rng: np.random.Generator, valid: list[bytes]) -> list[bytes]:
    """Random bytes, truncated and CRC-corrupted packets, wrong-target packets, oversized ones."""
    out: list[bytes] = []
    for k in range(JUNK_PER_TICK):
        kind = k % 5
        base = valid[k % len(valid)]
        if kind == 0:
            out.append(rng.bytes(int(rng.integers(1, 300))))
        elif kind == 1:
            out.append(base[: int(rng.integers(1, len(base)))])
        elif kind == 2:
            b = bytearray(base)
            b[-1] ^= 0xFF
            out.append(bytes(b))
        elif kind == 3:
            out.append(base)  # valid, but for system 99
        else:
            out.append(b"\xfd" + rng.bytes(int(rng.integers(300, 9000))))
    return out


def _fly(junk: bool) -> tuple[np.ndarray, dict[str, int], int]:
    x0 = np.zeros(12)
    x0[2] = 5.0
    spec = VehicleSpec("uav0", 1, P, x0, 18.0, True, "fuzzy")
    sim = Simulator([spec], mode="lockstep", flavour="px4", physics="numpy")
    link = FleetLink(sim.addresses(), "px4", lockstep=True)
    rogue = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port = int(sim.addresses()[0].rsplit(":", 1)[1])
    rng = np.random.default_rng(5)
    valid = _valid_packets()
    sent = 0
    traj = []
    try:
        link.connect(5.0, step=sim.tick)
        link.start(5.0, step=sim.tick)
        goal = np.array([[10.0, -6.0, 8.0]])
        for _ in range(TICKS):
            link.send_setpoints(goal, None, np.zeros(1))
            if junk:
                for d in _junk(rng, valid):
                    try:
                        rogue.sendto(d, ("127.0.0.1", port))
                        sent += 1
                    except OSError:
                        pass
            _, states = sim.tick()
            traj.append(states)
            link.receive()
        stats = sim.stats
    finally:
        rogue.close()
        link.close()
        sim.close()
    return np.concatenate(traj), stats, sent


def test_junk_changes_nothing_and_is_counted() -> None:
    clean, clean_stats, _ = _fly(junk=False)
    dirty, stats, sent = _fly(junk=True)
    assert sent >= 100_000 * 0.99
    np.testing.assert_array_equal(dirty, clean)  # bit-identical trajectory
    # the vehicle flew: the junk did not hold it in place
    assert np.linalg.norm(clean[-1, 0, 0:3] - [10.0, -6.0, 8.0]) < 0.5
    assert 0 < stats["junk"] <= sent
    assert 0 < stats["other_target"] <= sent
    assert stats["junk"] + stats["other_target"] <= sent
    assert clean_stats["junk"] == 0 and clean_stats["other_target"] == 0


def test_rogue_sender_cannot_arm_move_or_disarm_a_signed_vehicle() -> None:
    """With signing on, a stranger on the vehicle's port (unsigned, or signed with another key)
    neither arms a grounded vehicle, nor disarms or moves a flying one, nor steals its
    telemetry."""
    from pymavlink import mavutil

    from mission.link_protocol import signing_timestamp

    key = bytes(range(1, 33))
    x_air = np.zeros(12)
    x_air[2] = 5.0
    x_ground = np.zeros(12)
    x_ground[0] = 6.0
    specs = [
        VehicleSpec("flying", 1, P, x_air, 18.0, True, "fuzzy"),
        VehicleSpec("grounded", 2, P, x_ground, 18.0, False, "fuzzy"),
    ]
    sim = Simulator(specs, mode="lockstep", flavour="px4", physics="numpy", signing_key=key)
    link = FleetLink(sim.addresses(), "px4", lockstep=True, signing_key=key)
    try:
        link.connect(5.0, step=sim.tick)
        hold = sim.true_states[:, 0:3].copy()
        assert list(sim.armed) == [True, False]
        for bad_key in (None, bytes(32)):
            rogues = []
            for addr in sim.addresses():
                _, host, port = addr.split(":")
                r = mavutil.mavlink_connection(f"udpout:{host}:{port}", source_system=255)
                if bad_key is not None:
                    stamp = signing_timestamp(sim.time_s) + 10
                    r.setup_signing(bad_key, sign_outgoing=True, initial_timestamp=stamp)
                rogues.append(r)
            for _ in range(40):
                for sysid, r in ((1, rogues[0]), (2, rogues[1])):
                    r.mav.heartbeat_send(6, 8, 0, 0, 0)
                    r.mav.command_long_send(sysid, 1, 400, 0, 1 if sysid == 2 else 0,
                                            21196, 0, 0, 0, 0, 0)  # fmt: skip
                    r.mav.command_long_send(sysid, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
                    r.mav.set_position_target_local_ned_send(
                        0, sysid, 1, 1, 3576, 30.0, 30.0, -20.0, 0, 0, 0, 0, 0, 0, 0, 0
                    )
                link.end_tick()
                sim.tick()
                link.receive()  # would time out if the rogue had taken the telemetry
            for r in rogues:
                r.close()
        assert list(sim.armed) == [True, False]
        assert sim.modes[0] != "OFFBOARD"
        np.testing.assert_allclose(sim.true_states[:, 0:3], hold, atol=0.05)
        # each of the 480 commanding packets is rejected when handled (a few of the last round may
        # still be in flight when the test ends)
        assert 2 * 40 * 2 * 3 * 0.75 <= sim.stats["rejected_unsigned"] <= 2 * 40 * 2 * 3
    finally:
        link.close()
        sim.close()


def test_vehicles_listen_on_loopback_unless_told_otherwise() -> None:
    """By default no vehicle socket is reachable from another machine."""
    from scenarios.loader import builtin, load

    x0 = np.zeros(12)
    x0[2] = 5.0
    sim = Simulator([VehicleSpec("uav0", 1, P, x0, 18.0, True, "fuzzy")], physics="numpy")
    try:
        for s in sim._sockets:
            assert s.sock.getsockname()[0] == "127.0.0.1"
        assert all(a.split(":")[1] == "127.0.0.1" for a in sim.addresses())
    finally:
        sim.close()
    assert load(builtin("paper-table4")).mavlink.host == "127.0.0.1"
    from scenarios.cli import build_parser

    assert build_parser().parse_args(["sim", "paper-table4"]).host is None  # -> mavlink.host
