"""ArduCopter's GUIDED on the wire beyond the target messages (``ardu_guided``): the commands
and mission items that set a GUIDED destination, and the telemetry that reports it, as
ArduCopter 4.5 has them. Hooked in by the personality (``arducopter``).

- MAV_CMD_DO_REPOSITION (GCS_MAVLINK_Copter::handle_command_int_do_reposition): outside
  GUIDED DENIED unless param2 has MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (then GUIDED is entered
  and the destination set); a latitude/longitude out of range or both 0, or an altitude of
  0 cm (int(z·100), location_from_command_t) in a relative or terrain frame, DENIED: they are
  what Location::sanitize (AP_Common/Location.cpp) replaces by the current point, and the
  handler refuses a location it had to change;
  COMMAND_INT in its frame (GLOBAL(_INT) AMSL, GLOBAL_RELATIVE_ALT(_INT) above home, a terrain
  frame FAILED: no terrain data here; another frame DENIED); COMMAND_LONG as ArduPilot
  converts it to COMMAND_INT, latitude/longitude in degrees (param 5, 6), altitude above home
  (MAV_FRAME_GLOBAL_RELATIVE_ALT). param1 (speed) and param4 (yaw) are not used (ArduCopter
  uses neither); the heading is held.
- MISSION_ITEM / MISSION_ITEM_INT with current = 2 or 3 (GCS_Common.cpp's
  handle_mission_item: "a guided mode waypoint and not for the mission"), answered with
  MISSION_ACK for MAV_MISSION_TYPE_MISSION: current = 2, MAV_CMD_NAV_WAYPOINT, in GUIDED →
  the destination (ModeAuto::do_guided → set_destination), ACCEPTED; not in GUIDED, or
  another command, MAV_MISSION_ERROR. current = 3: ACCEPTED and nothing changes — ArduCopter's
  handle_change_alt_request only adds home's altitude and leaves the rest a "To-Do" (read in
  ArduCopter/GCS_Mavlink.cpp of the stored ArduPilot copy at 0012da2). A frame other than the
  global ones: MAV_MISSION_UNSUPPORTED_FRAME; latitude / longitude out of range:
  MAV_MISSION_INVALID_PARAM5_X / _PARAM6_Y. Other items go to the mission protocol.
- POSITION_TARGET_GLOBAL_INT (send_position_target_global_int, in the EXTENDED_STATUS
  stream): the destination of a position target, MAV_FRAME_GLOBAL (altitude AMSL), every field
  but the position ignored (0xFFF8); not sent without one (ModeGuided::get_wp false).
- POSITION_TARGET_LOCAL_NED (send_position_target_local_ned; on request): in GUIDED, per
  sub-mode — position (TakeOff, WP/Pos: the take-off or hold point too), position + velocity
  + acceleration, velocity + acceleration, acceleration — the rest ignored; nothing in angle
  control or outside GUIDED.
- EKF_STATUS_REPORT (ardupilotmega.xml, id 193; in EXTRA3), what ArduPilot clients wait for
  before they arm: flags 831 = ATTITUDE | VELOCITY_HORIZ | VELOCITY_VERT | POS_HORIZ_REL |
  POS_HORIZ_ABS | POS_VERT_ABS | PRED_POS_HORIZ_REL | PRED_POS_HORIZ_ABS (512), as EKF3 reports
  a healthy GPS-aided estimate without a range finder (POS_VERT_AGL off); the variances are
  this SITL's choice (0.01 each: its estimate is the true state), far below FS_EKF_THRESH 0.8.
"""
from __future__ import annotations

import math
import struct

from flight_common import frames
from mavlink_bridge.link import mavlink2 as mavlink
from mavlink_bridge.messages import InvalidMessage

from sitl_plant.autopilot.ardu_guided import (
    AMSL_FRAMES, NAN3, RELATIVE_FRAMES, TERRAIN_FRAMES, GuidedStop, global_position, hold_at, kind_of)
from sitl_plant.autopilot.commander import InvalidCommand

M = mavlink
GUIDED = 4                                   # ArduCopter's mode number
EKF_STATUS_REPORT_ID = 193
EKF_HEALTHY = 1 | 2 | 4 | 8 | 16 | 32 | 256 | 512
EKF_VARIANCE = 0.01
ONLY_POSITION_GLOBAL = 0xFFF8                # send_position_target_global_int's TYPE_MASK
_PT = {b: getattr(M, f"POSITION_TARGET_TYPEMASK_{b}_IGNORE") for b in
       ("X", "Y", "Z", "VX", "VY", "VZ", "AX", "AY", "AZ", "YAW", "YAW_RATE")}
_POS, _VEL, _ACC = (_PT["X"] | _PT["Y"] | _PT["Z"]), (_PT["VX"] | _PT["VY"] | _PT["VZ"]), \
    (_PT["AX"] | _PT["AY"] | _PT["AZ"])
_YAWS = _PT["YAW"] | _PT["YAW_RATE"]
LOCAL_MASKS = {"pos": _VEL | _ACC | _YAWS, "posvelaccel": _YAWS, "velaccel": _POS | _YAWS,
               "accel": _POS | _VEL | _YAWS}


class EkfStatusReport(mavlink.MAVLink_message):
    """EKF_STATUS_REPORT of ardupilotmega.xml (this SITL's codec is the common dialect):
    the layout and CRC extra of pymavlink's generated class."""
    id = EKF_STATUS_REPORT_ID
    msgname = "EKF_STATUS_REPORT"
    fieldnames = ["flags", "velocity_variance", "pos_horiz_variance", "pos_vert_variance", "compass_variance",
                  "terrain_alt_variance", "airspeed_variance"]
    crc_extra = 71
    unpacker = struct.Struct("<fffffHf")

    def __init__(self, flags: int, variance: float):
        super().__init__(EkfStatusReport.id, EkfStatusReport.msgname)
        self._fieldnames = EkfStatusReport.fieldnames
        self._instance_field, self._instance_offset = None, -1
        self.flags = flags
        self.velocity_variance = self.pos_horiz_variance = self.pos_vert_variance = variance
        self.compass_variance = self.terrain_alt_variance = variance
        self.airspeed_variance = 0.0

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self.crc_extra, self.unpacker.pack(
            self.velocity_variance, self.pos_horiz_variance, self.pos_vert_variance, self.compass_variance,
            self.terrain_alt_variance, self.flags, self.airspeed_variance), force_mavlink1=force_mavlink1)


def _yaw_now(commander) -> float:
    return frames.quat_to_euler(commander.where().q_ned_frd)[2]


def reposition(commander, msg, p: list, home_deg) -> int:
    """MAV_CMD_DO_REPOSITION (``p``: the seven params as the server reads them)."""
    if not all(math.isfinite(v) for v in (p[1], p[4], p[5], p[6])):
        raise InvalidCommand(f"DO_REPOSITION flags {p[1]}, position ({p[4]}, {p[5]}, {p[6]}): not finite")
    change = int(p[1]) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
    if commander.ardu_mode != GUIDED and not change:
        return M.MAV_RESULT_DENIED
    if msg.get_type() == "COMMAND_INT":
        lat, lon, frame = int(msg.x), int(msg.y), msg.frame
    else:
        lat, lon, frame = int(round(p[4] * 1e7)), int(round(p[5] * 1e7)), M.MAV_FRAME_GLOBAL_RELATIVE_ALT
    if abs(lat) > 900_000_000 or abs(lon) > 1_800_000_000 or (lat == 0 and lon == 0):
        return M.MAV_RESULT_DENIED
    if frame not in AMSL_FRAMES + RELATIVE_FRAMES + TERRAIN_FRAMES:
        return M.MAV_RESULT_DENIED
    if frame not in AMSL_FRAMES and int(p[6] * 100.0) == 0:
        return M.MAV_RESULT_DENIED          # Location::sanitize takes relative 0 cm as "here": not sane
    try:
        ned = global_position(lat, lon, p[6], frame, home_deg, "DO_REPOSITION")
    except GuidedStop:                       # a terrain altitude: set_destination fails
        return M.MAV_RESULT_FAILED
    except ValueError as e:                  # beyond MAX_POSITION_M
        raise InvalidCommand(str(e)) from None
    if commander.ardu_mode != GUIDED and commander.change_mode(GUIDED) != M.MAV_RESULT_ACCEPTED:
        return M.MAV_RESULT_FAILED
    commander.set_guided_target(hold_at(ned, _yaw_now(commander)))
    return M.MAV_RESULT_ACCEPTED


def _item_location(msg) -> tuple[int, int]:
    if msg.get_type() == "MISSION_ITEM_INT":
        return int(msg.x), int(msg.y)
    return int(round(msg.x * 1e7)), int(round(msg.y * 1e7))


def guided_item(commander, msg, home_deg) -> int:
    """A MISSION_ITEM(_INT) with current 2 (goto) or 3 (altitude change): the MAV_MISSION_RESULT
    (InvalidMessage for a location that is not a number)."""
    if not all(math.isfinite(v) for v in (msg.x, msg.y, msg.z)):
        raise InvalidMessage(f"{msg.get_type()} location ({msg.x}, {msg.y}, {msg.z}): not finite")
    if msg.frame not in AMSL_FRAMES + RELATIVE_FRAMES + TERRAIN_FRAMES:
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    lat, lon = _item_location(msg)
    if abs(lat) > 900_000_000:
        return M.MAV_MISSION_INVALID_PARAM5_X
    if abs(lon) > 1_800_000_000:
        return M.MAV_MISSION_INVALID_PARAM6_Y
    if msg.current == 3:
        return M.MAV_MISSION_ACCEPTED        # Copter: home's altitude added, nothing else (a To-Do)
    if commander.ardu_mode != GUIDED or msg.command != M.MAV_CMD_NAV_WAYPOINT:
        return M.MAV_MISSION_ERROR
    try:
        ned = global_position(lat, lon, msg.z, msg.frame, home_deg, msg.get_type())
    except ValueError:                       # terrain frame (GuidedStop), not finite, too far
        return M.MAV_MISSION_ERROR
    commander.set_guided_target(hold_at(ned, _yaw_now(commander)))
    return M.MAV_MISSION_ACCEPTED


def mission_item_handler(commander, fallback):
    """The ground-station handler of MISSION_ITEM / _INT: guided items answered here, the rest
    by ``fallback`` (the mission protocol's handler); ``commander``: () → the commander."""
    def handle(gp, link, msg) -> bool:
        if msg.mission_type != M.MAV_MISSION_TYPE_MISSION or msg.current not in (2, 3):
            return fallback(gp, link, msg)
        lat, lon, alt_mm = gp.home()
        try:
            result, valid = guided_item(commander(), msg, (lat * 1e-7, lon * 1e-7, alt_mm * 1e-3)), True
        except InvalidMessage as e:              # counted, answered, never applied
            gp.count.invalid_field += 1
            gp.log(f"[sitl] {e}")
            result, valid = M.MAV_MISSION_ERROR, False
        link.send(link.mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                              M.MAV_MISSION_TYPE_MISSION))
        return valid
    return handle


def position_target_global_int(mav, t_ms: int, commander, telemetry):
    """POSITION_TARGET_GLOBAL_INT of a position target, or None (ModeGuided::get_wp false)."""
    ref = commander.guided_target
    if commander.ardu_mode != GUIDED or ref is None or kind_of(ref) != "pos":
        return None
    lat, lon, alt_mm = telemetry.global_position(ref.p_ned_m)
    return mav.position_target_global_int_encode(t_ms, M.MAV_FRAME_GLOBAL, ONLY_POSITION_GLOBAL, lat, lon,
                                                 alt_mm / 1000.0, 0, 0, 0, 0, 0, 0, 0, 0)


def position_target_local_ned(mav, t_ms: int, commander, onboard):
    """POSITION_TARGET_LOCAL_NED in GUIDED as ArduCopter reports its sub-mode's target, or None."""
    if commander.ardu_mode != GUIDED or commander.angle_mode:
        return None
    ref = onboard.guided_ref if onboard.guided_ref is not None else commander.guided_target
    if ref is None:                          # take-off or hold: the position it flies to
        p, v, a, kind = commander.hold_sp, NAN3, NAN3, "pos"
    else:
        p, v, a, kind = ref.p_ned_m, ref.v_ned_mps, ref.a_ned_mps2, kind_of(ref)
    vals = [c if math.isfinite(c) else 0.0 for c in (*p, *v, *a)]
    return mav.position_target_local_ned_encode(t_ms, M.MAV_FRAME_LOCAL_NED, LOCAL_MASKS[kind], *vals, 0.0, 0.0)


def ekf_status_report(mav):
    return EkfStatusReport(EKF_HEALTHY, EKF_VARIANCE)
