"""PX4's position, velocity and acceleration setpoints over MAVLink, for the PX4 personality:
the one decoder is ``flight_common.position_targets`` (PX4 v1.15's ``mavlink_receiver.cpp``
read there; the offboard process's upstream setpoints use it too). Here its two refusals
become the intake's: ``Invalid`` → ``InvalidMessage`` (counted ``invalid_field``), ``Refused``
→ ``RefusedSetpoint`` (no ACK, no effect, a STATUSTEXT, counted ``setpoints_refused``).
The SITL flies every type_mask PX4's code takes, not only the combinations PX4's offboard
page lists (``position_targets.combination``): PX4's receiver does not check them either.
"""
from __future__ import annotations

from flight_common import position_targets as targets
from flight_common.types import FlatReference
from mavlink_bridge.messages import InvalidMessage

from sitl_plant.autopilot.intake import RefusedSetpoint

MAX_POSITION_M, MAX_SPEED_MPS = targets.MAX_POSITION_M, targets.MAX_SPEED_MPS
MAX_ACCEL_MPS2, MAX_YAW_RATE_RADPS = targets.MAX_ACCEL_MPS2, targets.MAX_YAW_RATE_RADPS


def _decoded(decode, msg, arg) -> FlatReference:
    try:
        return decode(msg, arg)
    except targets.Invalid as e:
        raise InvalidMessage(str(e)) from None
    except targets.Refused as e:
        raise RefusedSetpoint(str(e)) from None


def decode_local_ned(msg, q_ned_frd) -> FlatReference:
    """SET_POSITION_TARGET_LOCAL_NED with the vehicle's attitude now (for MAV_FRAME_BODY_NED)."""
    return _decoded(targets.decode_local_ned, msg, q_ned_frd)


def decode_global_int(msg, home: tuple[float, float, float]) -> FlatReference:
    """SET_POSITION_TARGET_GLOBAL_INT; ``home``: latitude, longitude [deg], altitude AMSL [m]
    of the local frame's origin."""
    return _decoded(targets.decode_global_int, msg, home)
