"""PX4's position, velocity and acceleration setpoints (SET_POSITION_TARGET_LOCAL_NED /
_GLOBAL_INT) decoded into a ``FlatReference`` whose NaN components mean "not set" (PX4's
``trajectory_setpoint``), as PX4 v1.15's ``src/modules/mavlink/mavlink_receiver.cpp`` takes them
(``handle_message_set_position_target_local_ned`` / ``_global_int``). The one decoder: the
SITL's PX4 personality (``sitl_plant.autopilot.px4_setpoints``) and the offboard process's
upstream setpoints (``gvac.offboard.setpoints``) both call it. Standard library only: a
message is any object with the MAVLink fields (pymavlink's), the bits are MAVLink's numbers.

- type_mask bits say "ignore", per axis: an ignored position, velocity or acceleration
  component is NaN; an ignored yaw / yaw rate is NaN (the controller then holds the yaw /
  takes 0);
- MAV_FRAME_LOCAL_NED: as sent; MAV_FRAME_BODY_NED: the position is ignored (NaN), the
  velocity rotated from the body's heading frame by the current yaw (its ignored components
  0 before the rotation), the acceleration rotated by the full attitude;
- SET_POSITION_TARGET_GLOBAL_INT in MAV_FRAME_GLOBAL_INT (altitude AMSL) and
  MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (above home), lat/lon projected onto the local frame
  whose origin is home; velocity and acceleration are NED;
- other frames, and FORCE_SET with an acceleration, are refused as PX4 refuses them
  (``Refused``: PX4 says "SET_POSITION_TARGET_LOCAL_NED coordinate frame N unsupported",
  "… force not supported");
- a message with nothing set (only yaw, say) is no proof of life in PX4 (no
  offboard_control_mode published): refused the same way.
Where this is stricter than PX4: a component that is used but not finite, or beyond
``MAX_POSITION_M`` / ``MAX_SPEED_MPS`` / ``MAX_ACCEL_MPS2`` / ``MAX_YAW_RATE_RADPS``, is
``Invalid`` (the project's rule: a bad packet is counted and dropped); PX4 would pass a NaN
through as "not set".

``combination(msg)`` names which of the inputs PX4's offboard page (docs.px4.io v1.13–v1.15,
"Offboard Mode", Copter/VTOL) lists the message is, or why it is none of them.
"""
from __future__ import annotations

import math

from flight_common import frames
from flight_common.types import FlatReference

# POSITION_TARGET_TYPEMASK (MAVLink common.xml)
X, Y, Z, VX, VY, VZ, AX, AY, AZ = (1 << i for i in range(9))
FORCE, YAW, YAW_RATE = 512, 1024, 2048
# MAV_FRAME
LOCAL_NED, GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT, BODY_NED = 1, 5, 6, 8
MAX_POSITION_M = 1.0e5
MAX_SPEED_MPS = 100.0
MAX_ACCEL_MPS2 = 100.0
MAX_YAW_RATE_RADPS = 100.0
NAN = math.nan
LOCAL_NAME = "SET_POSITION_TARGET_LOCAL_NED"
GLOBAL_NAME = "SET_POSITION_TARGET_GLOBAL_INT"


class Invalid(ValueError):
    """A used field that is not finite or out of range: the message is dropped."""


class Refused(ValueError):
    """A setpoint the autopilot ignores without an ACK; the text is what PX4 says."""


def _pick(mask: int, bits, values, limit: float, name: str) -> tuple:
    """The components not ignored by ``mask`` (NaN for those ignored), each checked."""
    out = []
    for bit, v, axis in zip(bits, values, "xyz"):
        if mask & bit:
            out.append(NAN)
            continue
        if not math.isfinite(v) or abs(v) > limit:
            raise Invalid(f"{name}.{axis} = {v}: not finite or beyond ±{limit:g}")
        out.append(float(v))
    return tuple(out)


def _yaw(msg, name: str) -> tuple[float, float]:
    yaw = NAN if msg.type_mask & YAW else msg.yaw
    rate = NAN if msg.type_mask & YAW_RATE else msg.yaw_rate
    if not (msg.type_mask & YAW) and not math.isfinite(yaw):
        raise Invalid(f"{name}.yaw = {yaw}: not finite")
    if not (msg.type_mask & YAW_RATE) and not (math.isfinite(rate) and abs(rate) <= MAX_YAW_RATE_RADPS):
        raise Invalid(f"{name}.yaw_rate = {rate}: not finite or beyond ±{MAX_YAW_RATE_RADPS:g}")
    return yaw, rate


def _finish(name: str, msg, p, v, a) -> FlatReference:
    """FORCE and empty setpoints refused; the yaw fields; the reference."""
    used = [any(math.isfinite(c) for c in w) for w in (p, v, a)]
    if used[2] and msg.type_mask & FORCE:
        raise Refused(f"{name} force not supported")
    if not any(used):
        raise Refused(f"{name} sets no position, velocity or acceleration")
    yaw, rate = _yaw(msg, name)
    return FlatReference(p, v, a, yaw_rad=yaw, yaw_rate_radps=rate)


def _vectors(msg, name: str):
    m = msg.type_mask
    v = _pick(m, (VX, VY, VZ), (msg.vx, msg.vy, msg.vz), MAX_SPEED_MPS, name)
    a = _pick(m, (AX, AY, AZ), (msg.afx, msg.afy, msg.afz), MAX_ACCEL_MPS2, name)
    return v, a


def _rotated(v, a, q_ned_frd):
    """BODY_NED: the velocity from the heading frame, the acceleration from the body."""
    if any(math.isfinite(c) for c in v):
        yaw = frames.quat_to_euler(q_ned_frd)[2]
        b = [c if math.isfinite(c) else 0.0 for c in v]
        v = (math.cos(yaw) * b[0] - math.sin(yaw) * b[1], math.sin(yaw) * b[0] + math.cos(yaw) * b[1], b[2])
    if any(math.isfinite(c) for c in a):
        R = frames.quat_to_rotmat(q_ned_frd)
        b = [c if math.isfinite(c) else 0.0 for c in a]
        a = tuple(sum(R[i][j] * b[j] for j in range(3)) for i in range(3))
    return v, a


def decode_local_ned(msg, q_ned_frd) -> FlatReference:
    """SET_POSITION_TARGET_LOCAL_NED with the vehicle's attitude now (for MAV_FRAME_BODY_NED)."""
    frame = msg.coordinate_frame
    if frame not in (LOCAL_NED, BODY_NED):
        raise Refused(f"{LOCAL_NAME} coordinate frame {frame} unsupported")
    v, a = _vectors(msg, LOCAL_NAME)
    if frame == LOCAL_NED:
        p = _pick(msg.type_mask, (X, Y, Z), (msg.x, msg.y, msg.z), MAX_POSITION_M, LOCAL_NAME)
        return _finish(LOCAL_NAME, msg, p, v, a)
    v, a = _rotated(v, a, q_ned_frd)
    return _finish(LOCAL_NAME, msg, (NAN, NAN, NAN), v, a)


def decode_global_int(msg, home: tuple[float, float, float]) -> FlatReference:
    """SET_POSITION_TARGET_GLOBAL_INT; ``home``: latitude, longitude [deg], altitude AMSL [m]
    of the local frame's origin."""
    frame = msg.coordinate_frame
    if frame not in (GLOBAL_INT, GLOBAL_RELATIVE_ALT_INT):
        raise Refused(f"{GLOBAL_NAME} coordinate frame {frame} unsupported")
    alt0 = home[2]
    north, east, _ = frames.global_to_ned(msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt0, home)   # PX4's MapProjection
    down = -msg.alt if frame == GLOBAL_RELATIVE_ALT_INT else alt0 - msg.alt
    p = _pick(msg.type_mask, (X, Y, Z), (north, east, down), MAX_POSITION_M, GLOBAL_NAME)
    v, a = _vectors(msg, GLOBAL_NAME)
    return _finish(GLOBAL_NAME, msg, p, v, a)


# PX4's offboard page, Copter/VTOL, SET_POSITION_TARGET_LOCAL_NED: each with yaw and/or yaw rate
COMBINATIONS = {(True, False, False): "position", (False, True, False): "velocity",
                (False, False, True): "acceleration", (True, True, False): "position+velocity",
                (True, True, True): "position+velocity+acceleration"}


def combination(msg) -> str:
    """Which input of PX4's list a SET_POSITION_TARGET_LOCAL_NED is ("position", …); ``Refused``
    naming the type_mask if none (an axis set alone, velocity with acceleration, a position
    in MAV_FRAME_BODY_NED, which PX4 v1.15 ignores)."""
    m = msg.type_mask
    used = []
    for group, what in (((X, Y, Z), "position"), ((VX, VY, VZ), "velocity"), ((AX, AY, AZ), "acceleration")):
        given = [not m & b for b in group]
        if any(given) and not all(given):
            raise Refused(f"{LOCAL_NAME} type_mask 0x{m:04x}: {what} on some axes only (PX4's offboard "
                          "inputs set all three or none)")
        used.append(all(given))
    name = COMBINATIONS.get(tuple(used))
    if name is None:
        raise Refused(f"{LOCAL_NAME} type_mask 0x{m:04x}: {'+'.join(w for w, u in zip(('position', 'velocity', 'acceleration'), used) if u) or 'nothing'} "
                      "is not one of PX4's offboard inputs (position, velocity, acceleration, "
                      "position+velocity, position+velocity+acceleration)")
    if msg.coordinate_frame == BODY_NED and used[0]:
        raise Refused(f"{LOCAL_NAME} a position in MAV_FRAME_BODY_NED (PX4 v1.15 ignores it): send it "
                      "in MAV_FRAME_LOCAL_NED")
    return name
