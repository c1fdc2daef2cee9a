"""ArduCopter's GUIDED position, velocity and acceleration targets, decoded as ArduCopter 4.5's
``ArduCopter/GCS_Mavlink.cpp`` decodes them (``GCS_MAVLINK_Copter::
handle_message_set_position_target_local_ned`` / ``_global_int``; the combinations and frames
as the ArduPilot wiki's "Copter Commands in Guided Mode" lists them) into a ``FlatReference``
whose NaN components mean "not set", positions NED [m] from home (the EKF origin here).

- type_mask: a group (position, velocity, acceleration) is ignored if ANY of its three bits
  is set (ArduCopter tests ``type_mask & POS_IGNORE`` etc.: all three axes or none). The
  combinations taken: position; velocity; position + velocity (acceleration optional);
  acceleration. Anything else — position + acceleration without velocity, yaw alone,
  nothing — is "input is not valid so stop" (``mode_guided.init(true)``): ``GuidedStop`` here,
  the vehicle holds where it is, the message counted ``setpoints_refused``;
- FORCE_SET with an acceleration: ignored as ArduCopter ignores it (``RefusedSetpoint``: no
  stop, counted ``setpoints_refused``);
- SET_POSITION_TARGET_LOCAL_NED frames: LOCAL_NED (from the origin), LOCAL_OFFSET_NED (from
  the vehicle), BODY_NED and BODY_OFFSET_NED (position, velocity and acceleration rotated by
  the vehicle's heading, ``rotate_body_frame_to_NE``; the position from the vehicle, as
  ArduCopter 4.x adds the current position for both BODY frames — the wiki's table still says
  BODY_NED positions are from the origin; the code is followed); yaw is relative to the
  heading in the BODY frames. Another frame: ``GuidedStop``;
- SET_POSITION_TARGET_GLOBAL_INT, with the position: GLOBAL and GLOBAL_INT (altitude AMSL),
  GLOBAL_RELATIVE_ALT and _INT (above home); GLOBAL_TERRAIN_ALT(_INT) needs a terrain
  database, which this SITL has not: refused with a stop (ArduCopter without terrain data
  raises its terrain failsafe instead); another frame or a latitude/longitude out of range
  (check_latlng): ``GuidedStop``. Latitude/longitude become NED by ``frames.global_to_ned``
  (PX4's azimuthal equidistant projection, the one the telemetry's GLOBAL_POSITION_INT uses
  the other way, so a target at a reported position is that position). ArduPilot's Location
  offsets (LOCATION_SCALING_FACTOR, a flat earth of radius 6378100 m, east scaled by
  cos(latitude)) put the same point 0.11 % further, in every direction: 1.1 cm at 10 m, 1.1 m
  at 1 km (measured in tests/test_ardu_guided.py) — centimetres at the ranges SITL flights fly.
  Velocity and acceleration are NED, as sent.
Where this SITL is stricter than ArduCopter (the project's rule: a bad packet is counted and
dropped, never applied): a field used but not finite, or beyond ``MAX_POSITION_M`` /
``MAX_SPEED_MPS`` / ``MAX_ACCEL_MPS2`` / ``MAX_YAW_RATE_RADPS``, drops the message as invalid
(ArduCopter's ``sane_vel_or_acc_vector`` would stop the vehicle on a bad velocity).
Whether the vehicle is in GUIDED (else the target is ignored, as ArduCopter ignores it) is
the personality's (``arducopter``).
"""
from __future__ import annotations

import math

from flight_common import frames
from flight_common.types import FlatReference
from mavlink_bridge.link import mavlink2 as mavlink
from mavlink_bridge.messages import InvalidMessage

from sitl_plant.autopilot.intake import RefusedSetpoint

M = mavlink
POS_BITS = M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE | \
    M.POSITION_TARGET_TYPEMASK_Z_IGNORE
VEL_BITS = M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE | \
    M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
ACC_BITS = M.POSITION_TARGET_TYPEMASK_AX_IGNORE | M.POSITION_TARGET_TYPEMASK_AY_IGNORE | \
    M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
FORCE = M.POSITION_TARGET_TYPEMASK_FORCE_SET
YAW, YAW_RATE = M.POSITION_TARGET_TYPEMASK_YAW_IGNORE, M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                M.MAV_FRAME_BODY_OFFSET_NED)
BODY_FRAMES = (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
OFFSET_FRAMES = (M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
AMSL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
TERRAIN_FRAMES = (M.MAV_FRAME_GLOBAL_TERRAIN_ALT, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
MAX_POSITION_M = 1.0e5
MAX_SPEED_MPS = 100.0
MAX_ACCEL_MPS2 = 100.0
MAX_YAW_RATE_RADPS = 100.0
NAN = math.nan
NAN3 = (NAN, NAN, NAN)


class GuidedStop(RefusedSetpoint):
    """ArduCopter's "input is not valid so stop": the target is not taken and GUIDED holds
    where the vehicle is (``ArduCommander.guided_stop``)."""


def kind_of(ref: FlatReference) -> str:
    """ModeGuided's sub-mode for a target: "pos", "posvelaccel", "velaccel" or "accel"."""
    pos, vel = math.isfinite(ref.p_ned_m[0]), math.isfinite(ref.v_ned_mps[0])
    if pos:
        return "posvelaccel" if vel else "pos"
    return "velaccel" if vel else "accel"


def _uses(msg, name: str) -> tuple[bool, bool, bool]:
    """(position, velocity, acceleration) used; FORCE with an acceleration refused."""
    m = msg.type_mask
    pos, vel, acc = not m & POS_BITS, not m & VEL_BITS, not m & ACC_BITS
    if m & FORCE and acc:
        raise RefusedSetpoint("Guided: force not supported")
    return pos, vel, acc


def _combination(name: str, pos: bool, vel: bool, acc: bool) -> None:
    """The combinations ModeGuided takes; anything else stops the vehicle."""
    if vel or acc != pos:
        return
    what = "pos+acc without vel" if pos else "no pos, vel or acc"
    raise GuidedStop(f"Guided: {what}, stopping")          # a STATUSTEXT: ≤ 50 characters


def _vec(values, limit: float, what: str) -> tuple[float, float, float]:
    for v, axis in zip(values, "xyz"):
        if not math.isfinite(v) or abs(v) > limit:
            raise InvalidMessage(f"{what}.{axis} = {v}: not finite or beyond ±{limit:g}")
    return (float(values[0]), float(values[1]), float(values[2]))


def _heading(v, yaw: float) -> tuple[float, float, float]:
    """Forward/right/down by the heading ``yaw`` → north/east/down."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def _vel_acc(msg, name: str, vel: bool, acc: bool, yaw_body: float | None):
    """Velocity and acceleration (NaN if not used), rotated by ``yaw_body`` if given."""
    v = _vec((msg.vx, msg.vy, msg.vz), MAX_SPEED_MPS, f"{name}.v") if vel else NAN3
    a = _vec((msg.afx, msg.afy, msg.afz), MAX_ACCEL_MPS2, f"{name}.a") if acc else NAN3
    if yaw_body is not None:
        v = _heading(v, yaw_body) if vel else v
        a = _heading(a, yaw_body) if acc else a
    return v, a


def _yaw(msg, name: str, relative_to: float | None) -> tuple[float, float]:
    """yaw [rad] (relative to the heading in the BODY frames) and yaw rate, NaN if ignored."""
    yaw = rate = NAN
    if not msg.type_mask & YAW:
        if not math.isfinite(msg.yaw):
            raise InvalidMessage(f"{name}.yaw = {msg.yaw}: not finite")
        yaw = frames.wrap_pi(msg.yaw + (relative_to or 0.0))
    if not msg.type_mask & YAW_RATE:
        if not (math.isfinite(msg.yaw_rate) and abs(msg.yaw_rate) <= MAX_YAW_RATE_RADPS):
            raise InvalidMessage(f"{name}.yaw_rate = {msg.yaw_rate}: not finite or beyond ±{MAX_YAW_RATE_RADPS:g}")
        rate = float(msg.yaw_rate)
    return yaw, rate


def decode_local_ned(msg, p_ned_now, yaw_now: float) -> FlatReference:
    """SET_POSITION_TARGET_LOCAL_NED with the vehicle's position [NED, m] and heading [rad]
    when it arrives (for the OFFSET and BODY frames)."""
    name = "SET_POSITION_TARGET_LOCAL_NED"
    pos, vel, acc = _uses(msg, name)
    frame = msg.coordinate_frame
    if frame not in LOCAL_FRAMES:
        raise GuidedStop(f"Guided: frame {frame} unsupported, stopping")
    body = yaw_now if frame in BODY_FRAMES else None
    p = NAN3
    if pos:
        p = _vec((msg.x, msg.y, msg.z), MAX_POSITION_M, f"{name}.p")
        p = _heading(p, body) if body is not None else p
        if frame in OFFSET_FRAMES:
            p = (p[0] + p_ned_now[0], p[1] + p_ned_now[1], p[2] + p_ned_now[2])
    v, a = _vel_acc(msg, name, vel, acc, body)
    yaw, rate = _yaw(msg, name, body)
    _combination(name, pos, vel, acc)
    return FlatReference(p, v, a, yaw_rad=yaw, yaw_rate_radps=rate)


def global_position(lat_int: int, lon_int: int, alt_m: float, frame: int, home, name: str):
    """A Location (1e-7 deg, altitude in ``frame``'s sense [m]) → NED [m] from ``home`` (lat,
    lon [deg], alt AMSL [m]); ``GuidedStop`` for what ArduCopter cannot take here."""
    if abs(lat_int) > 900_000_000 or abs(lon_int) > 1_800_000_000:
        raise GuidedStop("Guided: lat/lon out of range, stopping")
    if frame in TERRAIN_FRAMES:
        raise GuidedStop("Guided: no terrain data, stopping")
    if frame not in AMSL_FRAMES + RELATIVE_FRAMES:
        raise GuidedStop(f"Guided: frame {frame} unsupported, stopping")
    if not math.isfinite(alt_m):
        raise InvalidMessage(f"{name}.alt = {alt_m}: not finite")
    north, east, _ = frames.global_to_ned(lat_int * 1e-7, lon_int * 1e-7, home[2], home)
    down = -alt_m if frame in RELATIVE_FRAMES else home[2] - alt_m
    return _vec((north, east, down), MAX_POSITION_M, f"{name}.p")


def decode_global_int(msg, home) -> FlatReference:
    """SET_POSITION_TARGET_GLOBAL_INT; ``home``: the local frame's origin (lat, lon [deg],
    altitude AMSL [m])."""
    name = "SET_POSITION_TARGET_GLOBAL_INT"
    pos, vel, acc = _uses(msg, name)
    p = global_position(msg.lat_int, msg.lon_int, msg.alt, msg.coordinate_frame, home, name) if pos else NAN3
    v, a = _vel_acc(msg, name, vel, acc, None)
    yaw, rate = _yaw(msg, name, None)
    _combination(name, pos, vel, acc)
    return FlatReference(p, v, a, yaw_rad=yaw, yaw_rate_radps=rate)


def hold_at(p_ned, yaw: float) -> FlatReference:
    """A position target at ``p_ned``, facing ``yaw``: what a stop, a goto and a reposition fly."""
    return FlatReference(tuple(p_ned), NAN3, NAN3, yaw_rad=yaw, yaw_rate_radps=NAN)


def timed_out(ref: FlatReference) -> FlatReference:
    """GUID_TIMEOUT passed: the velocity and acceleration targets zeroed (the position kept;
    a velocity or acceleration target becomes a zero velocity: brake and hold), the yaw rate
    stopped (ModeGuided: AUTO_YAW RATE → HOLD)."""
    used = math.isfinite(ref.v_ned_mps[0]) or math.isfinite(ref.a_ned_mps2[0])
    if not used:
        return ref
    z = (0.0, 0.0, 0.0)
    return FlatReference(ref.p_ned_m, z, z, yaw_rad=ref.yaw_rad, yaw_rate_radps=NAN)
