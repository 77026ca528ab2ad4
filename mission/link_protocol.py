"""MAVLink vocabulary shared by the client link and the simulated vehicle endpoint.

Everything here is plain protocol knowledge (numbers from the MAVLink, PX4 and ArduPilot
specifications) so that no other module writes a magic number:

- :class:`TypeMask`: ``SET_POSITION_TARGET_LOCAL_NED.type_mask`` bits (a set bit means *ignore*).
- :class:`Px4MainMode`, :class:`Px4AutoSubMode`, :func:`px4_custom_mode`: PX4's custom mode
  encoding in ``HEARTBEAT.custom_mode`` (``main_mode << 16 | sub_mode << 24``).
- :class:`CopterMode`: ArduPilot copter mode numbers.
- The lockstep barrier (:data:`BARRIER_NAME`): MAVLink has no lockstep message, so the project uses
  ``NAMED_VALUE_INT`` with the name ``"LOCKSTEP"``. The client sends it after all of its payload for
  a tick (``value`` = the tick index it closes); the vehicle answers after the tick's telemetry with
  the same name (``value`` = the tick just simulated, ``time_boot_ms`` = simulated time). Barrier
  packets are never dropped or delayed by injected loss and latency.

The dialect is ``pymavlink.dialects.v20.common`` throughout (MAVLink 2).
"""

from __future__ import annotations

from enum import IntEnum, IntFlag

from pymavlink.dialects.v20 import common as mavlink2

BARRIER_NAME = "LOCKSTEP"
BARRIER_MSG_ID = mavlink2.MAVLINK_MSG_ID_NAMED_VALUE_INT
# Signing timestamps count 10 us units from 2015-01-01 (MAVLink spec); the project's fixed epoch
# for tlogs and signing is 2020-01-01T00:00:00Z plus simulated time, so runs reproduce.
FIXED_EPOCH_UNIX_S = 1_577_836_800
SIGNING_EPOCH_UNIX_S = 1_420_070_400
GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = mavlink2.MAV_COMP_ID_MISSIONPLANNER
VEHICLE_COMPONENT_ID = mavlink2.MAV_COMP_ID_AUTOPILOT1
MAX_SYSTEM_ID = 254


def signing_timestamp(time_s: float) -> int:
    """MAVLink signing timestamp [10 us since 2015-01-01] at ``time_s`` after the fixed epoch."""
    return int((FIXED_EPOCH_UNIX_S - SIGNING_EPOCH_UNIX_S) * 100_000 + round(time_s * 100_000))


class TypeMask(IntFlag):
    """``POSITION_TARGET_TYPEMASK``: a set bit means the field is ignored."""

    X_IGNORE = 1
    Y_IGNORE = 2
    Z_IGNORE = 4
    VX_IGNORE = 8
    VY_IGNORE = 16
    VZ_IGNORE = 32
    AX_IGNORE = 64
    AY_IGNORE = 128
    AZ_IGNORE = 256
    FORCE_SET = 512
    YAW_IGNORE = 1024
    YAW_RATE_IGNORE = 2048

    POS_IGNORE = X_IGNORE | Y_IGNORE | Z_IGNORE
    VEL_IGNORE = VX_IGNORE | VY_IGNORE | VZ_IGNORE
    ACC_IGNORE = AX_IGNORE | AY_IGNORE | AZ_IGNORE

    # The combinations PX4 documents for offboard, yaw and yaw rate ignored; clear YAW_IGNORE
    # (``mask & ~TypeMask.YAW_IGNORE``) to command a yaw as well.
    POSITION_ONLY = VEL_IGNORE | ACC_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE  # 3576
    VELOCITY_ONLY = POS_IGNORE | ACC_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE  # 3527
    POSITION_VELOCITY = ACC_IGNORE | YAW_IGNORE | YAW_RATE_IGNORE  # 3520


class Px4MainMode(IntEnum):
    """PX4 custom main modes (``px4_custom_mode.h``)."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class Px4AutoSubMode(IntEnum):
    """PX4 sub modes of ``AUTO``."""

    NONE = 0
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


class CopterMode(IntEnum):
    """ArduPilot copter flight modes (``HEARTBEAT.custom_mode``)."""

    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17


def px4_custom_mode(main: Px4MainMode, sub: Px4AutoSubMode = Px4AutoSubMode.NONE) -> int:
    """PX4 ``HEARTBEAT.custom_mode``: ``main << 16 | sub << 24``."""
    return (int(main) << 16) | (int(sub) << 24)


def px4_decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    """Inverse of :func:`px4_custom_mode`: ``(main_mode, sub_mode)``."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
