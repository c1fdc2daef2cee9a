"""The SITL's ArduPilot personality (``gvac sitl --autopilot ardupilot``): ArduCopter on the
wire, as its documentation and source describe it (ArduCopter 4.5; docs/ardupilot.md).

What differs from the PX4 personality, and lives here:
- HEARTBEAT autopilot MAV_AUTOPILOT_ARDUPILOTMEGA, custom_mode = ArduCopter's mode number;
  modes by MAV_CMD_DO_SET_MODE (param2) or the SET_MODE message (ACKed with command 11);
- the commander (``ArduCommander``): arming in the modes ArduCopter arms in, GUIDED take-off
  with MAV_CMD_NAV_TAKEOFF's param 7 as the altitude above home [m], auto-disarm after
  DISARM_DELAY on the ground, GUIDED / GUIDED_NOGPS attitude targets, LAND, RTL;
- SET_ATTITUDE_TARGET as ArduCopter reads it (``decode_target``): thrust is a climb rate
  (0.5 = hold, 1 = WPNAV_SPEED_UP, 0 = −WPNAV_SPEED_DN) unless GUID_OPTIONS bit 3
  (SetAttitudeTarget_ThrustAsThrust) is set; a quaternion not of unit length
  (|‖q‖² − 1| ≥ 1e-3, Quaternion::is_unit_length) or an ignored thrust drops the message;
  body rates count only with all three given (else only the yaw rate);
- parameters under ArduPilot's names, integers C-cast (the value as a float; AUTOPILOT_VERSION
  advertises PARAM_ENCODE_C_CAST, with MAVLINK2, COMMAND_INT, SET_ATTITUDE_TARGET,
  SET_POSITION_TARGET_LOCAL_NED and _GLOBAL_INT (GUIDED targets: ``ardu_guided``) and
  MISSION_INT (missions stored, the guided MISSION_ITEM_INT goto));
- GUIDED position/velocity/acceleration targets held by the commander (``guided_target``,
  ``set_guided_target``, ``guided_stop``), flown by ``ardu_loops.ArduOnboard.fly_target``.
The loops that fly those targets are in ``ardu_loops``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

from flight_common import frames
from mavlink_bridge.link import mavlink2 as mavlink
from mavlink_bridge.messages import InvalidMessage

from sitl_plant.autopilot.ardu_guided import hold_at
from sitl_plant.autopilot.commander import LAND, LOITER, OFFBOARD, TAKEOFF, Commander, InvalidCommand, rtl_step
from sitl_plant.autopilot.params import INT8, INT16, INT32, REAL32, ParamDef

STABILIZE, ACRO, ALT_HOLD, AUTO, GUIDED, LOITER_MODE, RTL, CIRCLE = 0, 1, 2, 3, 4, 5, 6, 7
LAND_MODE, DRIFT, SPORT, POSHOLD, BRAKE, SMART_RTL, GUIDED_NOGPS = 9, 11, 13, 16, 17, 21, 20
MODE_NAMES = {STABILIZE: "STABILIZE", ACRO: "ACRO", ALT_HOLD: "ALT_HOLD", AUTO: "AUTO", GUIDED: "GUIDED",
              LOITER_MODE: "LOITER", RTL: "RTL", CIRCLE: "CIRCLE", LAND_MODE: "LAND", DRIFT: "DRIFT",
              SPORT: "SPORT", POSHOLD: "POSHOLD", BRAKE: "BRAKE", SMART_RTL: "SMART_RTL",
              GUIDED_NOGPS: "GUIDED_NOGPS"}
GUIDED_MODES = (GUIDED, GUIDED_NOGPS)
ARMABLE = (STABILIZE, ACRO, ALT_HOLD, GUIDED, LOITER_MODE, DRIFT, SPORT, POSHOLD, GUIDED_NOGPS)
# FS_GCS_ENABLE → the mode it ends in here (no mission, no SmartRTL path: their fall-backs)
FS_GCS_ACTION = {1: RTL, 2: RTL, 3: RTL, 4: LAND_MODE, 5: LAND_MODE, 6: RTL, 7: LAND_MODE}
# what the vehicle does in each mode here (no RC: the pilot modes hold where they are)
BEHAVIOUR = {LAND_MODE: LAND, GUIDED: OFFBOARD, GUIDED_NOGPS: OFFBOARD}
THRUST_AS_THRUST = 1 << 3          # GUID_OPTIONS bit 3: SetAttitudeTarget_ThrustAsThrust
ARDUCOPTER_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | 255     # 4.5.7, FIRMWARE_VERSION_TYPE_OFFICIAL


@dataclass(frozen=True)
class ArduSettings:
    """ArduCopter's parameters that this personality flies with (SI inside; the wire
    units are ArduPilot's: cm/s, cdeg/s²)."""
    guid_options: int = 0               # GUID_OPTIONS
    guid_timeout_s: float = 3.0         # GUID_TIMEOUT
    angle_boost: int = 1                # ATC_ANGLE_BOOST
    speed_up_mps: float = 2.5           # WPNAV_SPEED_UP 250 cm/s
    speed_dn_mps: float = 1.5           # WPNAV_SPEED_DN 150 cm/s
    land_speed_mps: float = 0.5         # LAND_SPEED 50 cm/s
    disarm_delay_s: float = 10.0        # DISARM_DELAY
    rtl_alt_m: float = 15.0             # RTL_ALT 1500 cm
    ang_p: tuple = (4.5, 4.5, 4.5)      # ATC_ANG_RLL_P, _PIT_P, _YAW_P
    rat_p: tuple = (0.135, 0.135, 0.18)     # ATC_RAT_RLL_P, _PIT_P, _YAW_P
    rat_i: tuple = (0.135, 0.135, 0.018)    # ATC_RAT_*_I
    rat_d: tuple = (0.0036, 0.0036, 0.0)    # ATC_RAT_*_D
    rat_imax: tuple = (0.5, 0.5, 0.5)       # ATC_RAT_*_IMAX
    accel_max: tuple = (math.radians(1100.0), math.radians(1100.0), math.radians(270.0))  # ATC_ACCEL_*_MAX
    rate_ff: int = 1                    # ATC_RATE_FF_ENAB
    velz_p: float = 5.0                 # PSC_VELZ_P [1/s]
    velz_i: float = 1.0                 # the vertical velocity integrator here [1/s²]
    fs_gcs_enable: int = 0              # FS_GCS_ENABLE (0 off, 1 RTL, 5 LAND)
    fs_gcs_timeout_s: float = 5.0       # FS_GCS_TIMEOUT
    # AC_PosControl (GUIDED position, velocity and acceleration targets: ardu_guided_control)
    posxy_p: float = 1.0                # PSC_POSXY_P [1/s]
    velxy_p: float = 2.0                # PSC_VELXY_P [1/s]
    velxy_i: float = 1.0                # PSC_VELXY_I [1/s²]
    velxy_d: float = 0.5                # PSC_VELXY_D
    velxy_imax_mps2: float = 10.0       # PSC_VELXY_IMAX 1000 cm/s²
    posz_p: float = 1.0                 # PSC_POSZ_P [1/s]
    accz_p: float = 0.5                 # PSC_ACCZ_P [‰ throttle per cm/s²]
    accz_i: float = 1.0                 # PSC_ACCZ_I
    accz_imax: float = 0.8              # PSC_ACCZ_IMAX 800 ‰
    wpnav_speed_mps: float = 10.0       # WPNAV_SPEED 1000 cm/s
    wpnav_accel_mps2: float = 2.5       # WPNAV_ACCEL 250 cm/s²
    wpnav_accel_z_mps2: float = 1.0     # WPNAV_ACCEL_Z 100 cm/s²
    angle_max_rad: float = math.radians(30.0)   # ANGLE_MAX 3000 cdeg


class ArduTarget(NamedTuple):
    """A SET_ATTITUDE_TARGET as ArduCopter keeps it: q (None: attitude ignored, fly the body
    rates), body rates FRD [rad/s], and either a thrust (0..1) or a climb rate [m/s, up]."""
    time_s: float
    q_ned_frd: tuple | None
    rates_frd_radps: tuple
    value: float
    use_thrust: bool


def decode_target(msg, settings: ArduSettings) -> ArduTarget:
    """SET_ATTITUDE_TARGET → ArduTarget, as GCS_MAVLINK_Copter handles it (InvalidMessage for
    what ArduCopter drops: non-finite fields, thrust ignored, a non-unit quaternion)."""
    vals = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate, msg.thrust, *msg.q)
    if not all(math.isfinite(v) for v in vals):
        raise InvalidMessage("SET_ATTITUDE_TARGET: a field is not finite")
    m = msg.type_mask
    if m & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
        raise InvalidMessage("SET_ATTITUDE_TARGET: thrust ignored (ArduCopter drops it)")
    q = None
    if not m & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
        n2 = sum(v * v for v in msg.q)
        if abs(n2 - 1.0) >= 1e-3:
            raise InvalidMessage(f"SET_ATTITUDE_TARGET.q not of unit length (|q|² = {n2:.4f})")
        q = tuple(msg.q)
    rate_bits = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                 | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE)
    yaw_ignored = m & mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
    if not m & rate_bits and not yaw_ignored:
        rates = (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
    else:
        rates = (0.0, 0.0, 0.0 if yaw_ignored else msg.body_yaw_rate)
    use_thrust = bool(settings.guid_options & THRUST_AS_THRUST)
    if use_thrust:
        value = min(max(msg.thrust, -1.0), 1.0)
    else:
        t = min(max(msg.thrust, 0.0), 1.0)
        value = (t - 0.5) * 2.0 * (settings.speed_up_mps if t > 0.5 else settings.speed_dn_mps)
    return ArduTarget(msg.time_boot_ms / 1000.0, q, rates, value, use_thrust)


class ArduCommander(Commander):
    """ArduCopter's modes over the PX4 commander's machinery: ``ardu_mode`` is the mode
    reported; ``mode`` (the base class's) is what the vehicle does (BEHAVIOUR; hold otherwise).
    In GUIDED an attitude target puts the vehicle in angle control (``angle_mode``) until the
    mode changes; GUID_TIMEOUT is the loops' business (level, climb rate 0), not a failsafe."""

    def __init__(self, settings, ardu: ArduSettings, now, where, text, announce):
        super().__init__(settings, now, where, text, announce)
        self.ardu = ardu
        self.ardu_mode = STABILIZE          # ArduCopter boots in STABILIZE
        self.angle_mode = False
        self.armed_at: float | None = None
        self.took_off = False               # MAV_CMD_NAV_TAKEOFF accepted since arming
        self.peer_heartbeat_t: float | None = None
        # GUIDED's position/velocity/acceleration target (ardu_guided: NaN = not set), when it
        # came, the one decoded for the setpoint_received that follows (the intake's), and the
        # sessions of targets (the loops start their controller afresh at each)
        self.guided_target = None
        self.guided_target_t: float | None = None
        self.pending_target = None
        self.guided_sessions = 0

    @property
    def offboard(self) -> bool:
        return self.ardu_mode in GUIDED_MODES and self.angle_mode

    @property
    def awaiting_target(self) -> bool:
        """Armed in GUIDED, not in angle control, never in the air nor a take-off asked since
        arming: the rotors at ground idle (``ardu_loops``), nothing of ArduCopter's own flying;
        what comes next is the partner's (a target, or MAV_CMD_NAV_TAKEOFF)."""
        return (self.armed and self.ardu_mode in GUIDED_MODES and self.mode == OFFBOARD
                and not self.angle_mode and not self.airborne_since_arm and not self.took_off)

    def mode_name(self) -> str:
        return MODE_NAMES.get(self.ardu_mode, str(self.ardu_mode))

    @property
    def flies_target(self) -> bool:
        """GUIDED flies a position/velocity/acceleration target now (armed, not on the ground
        before a take-off: there ArduCopter keeps the motors at ground idle)."""
        return (self.armed and self.ardu_mode == GUIDED and self.guided_target is not None
                and self.mode == OFFBOARD and not self.angle_mode and not self.awaiting_target)

    def setpoint_received(self) -> None:
        super().setpoint_received()
        target, self.pending_target = self.pending_target, None
        if target is not None:                  # a position target (the intake decoded it)
            self.set_guided_target(target)
            return
        if self.ardu_mode in GUIDED_MODES and self.armed and not self.angle_mode:
            self.angle_mode = True
            self.guided_target = None
            self.mode = OFFBOARD
            self.mode_count += 1

    def set_guided_target(self, ref) -> bool:
        """A GUIDED target (a FlatReference, NaN = not set; ModeGuided's set_destination,
        set_velaccel, …): flown from now on, a take-off under way ends (False: not in GUIDED)."""
        if self.ardu_mode != GUIDED:
            return False
        if self.guided_target is None or self.angle_mode:
            self.guided_sessions += 1
        self.guided_target, self.guided_target_t = ref, self.now()
        self.angle_mode = False
        if self.mode != OFFBOARD:
            self.mode, self.mode_count = OFFBOARD, self.mode_count + 1
        return True

    def guided_stop(self) -> None:
        """ModeGuided::init(true), "input is not valid so stop": hold where the vehicle is."""
        if self.ardu_mode == GUIDED:
            s = self.where()
            self.set_guided_target(hold_at(s.p_ned_m, frames.quat_to_euler(s.q_ned_frd)[2]))

    def change_mode(self, mode: int) -> int:
        """Enter ArduCopter mode ``mode`` (MAV_RESULT)."""
        if mode not in MODE_NAMES:
            return mavlink.MAV_RESULT_FAILED
        if mode == self.ardu_mode:
            return mavlink.MAV_RESULT_ACCEPTED
        self.ardu_mode = mode
        self.angle_mode = False
        self.guided_target = self.pending_target = None
        self._hold_here()                        # every mode starts where the vehicle is
        if mode == RTL:                          # climb to RTL_ALT if below, go home, land
            self.hold_sp = (self.hold_sp[0], self.hold_sp[1], min(self.hold_sp[2], -self.ardu.rtl_alt_m))
        self.mode, self.mode_count = BEHAVIOUR.get(mode, LOITER), self.mode_count + 1
        self.text(mavlink.MAV_SEVERITY_INFO, f"Mode {MODE_NAMES[mode]}")
        self.announce()
        return mavlink.MAV_RESULT_ACCEPTED

    def request_mode(self, base_mode: float, custom: float, _sub: float) -> int:
        """MAV_CMD_DO_SET_MODE: param1 MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, param2 the mode."""
        if not all(math.isfinite(v) for v in (base_mode, custom)):
            raise InvalidCommand(f"mode ({base_mode}, {custom}) is not finite")
        if not int(base_mode) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_UNSUPPORTED
        return self.change_mode(int(custom))

    def arm(self, value: float, force_magic: float, landed: bool) -> int:
        if value == 1.0 and not self.armed and self.ardu_mode not in ARMABLE:
            self.text(mavlink.MAV_SEVERITY_CRITICAL, "Arm: Mode not armable")
            return mavlink.MAV_RESULT_FAILED
        was = self.armed
        result = super().arm(value, force_magic, landed)
        if self.armed and not was:
            self.armed_at = self.now()
            self.angle_mode = self.took_off = False
            self.guided_target = None
            if self.ardu_mode in GUIDED_MODES:
                self._hold_here()
                self.mode = OFFBOARD
        return result

    def takeoff(self, alt_rel_m: float) -> int:
        """MAV_CMD_NAV_TAKEOFF in GUIDED: param 7 is the altitude above home [m]."""
        if self.ardu_mode not in GUIDED_MODES or not self.armed:
            return mavlink.MAV_RESULT_FAILED
        if not (math.isfinite(alt_rel_m) and alt_rel_m > 0.0) or self.airborne_since_arm:
            return mavlink.MAV_RESULT_FAILED
        self.takeoff_alt_m = alt_rel_m
        self._hold_here(z_ned_m=-alt_rel_m)
        self.angle_mode, self.took_off = False, True
        self.guided_target = None
        self.mode, self.mode_count = TAKEOFF, self.mode_count + 1
        return mavlink.MAV_RESULT_ACCEPTED

    def rtl(self) -> int:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH: the RTL mode."""
        return self.change_mode(RTL)

    def takeoff_done(self) -> None:
        """The take-off altitude reached: GUIDED holds there."""
        self.mode, self.mode_count = OFFBOARD, self.mode_count + 1

    def update(self, landed: bool) -> None:
        if not self.armed:
            return
        t = self.now()
        if landed and not self.airborne_since_arm and self.mode != TAKEOFF and not self.angle_mode \
                and self.ardu.disarm_delay_s > 0.0 and self.armed_at is not None \
                and t - self.armed_at >= self.ardu.disarm_delay_s:           # 0: never
            self.disarm("Disarming motors")
            return
        if self.ardu_mode == RTL and self.mode == LOITER:
            rtl_step(self)
        a = self.ardu
        if a.fs_gcs_enable in FS_GCS_ACTION and self.peer_heartbeat_t is not None and not self.failsafe \
                and t - self.peer_heartbeat_t > a.fs_gcs_timeout_s and not landed:
            self.failsafe = True
            self.failsafe_since = t
            self.text(mavlink.MAV_SEVERITY_CRITICAL, "GCS Failsafe")
            self.change_mode(FS_GCS_ACTION[a.fs_gcs_enable])
        self.land_detector(landed, t, "Land complete", "Disarming motors")   # no offboard loss:
        # ArduCopter has GUID_TIMEOUT instead

    def heartbeat_from_peer(self) -> None:
        """The link's peer is heard: the GCS failsafe clears (the mode it chose stays)."""
        self.peer_heartbeat_t = self.now()
        if self.failsafe:
            self.failsafe = False
            self.text(mavlink.MAV_SEVERITY_INFO, "GCS Failsafe Cleared")

    def target_refused(self) -> None:
        """A SET_ATTITUDE_TARGET ArduCopter drops (thrust ignored, q not unit) in GUIDED: it
        leaves angle control and holds position (mode_guided.init)."""
        if self.ardu_mode in GUIDED_MODES and self.angle_mode:
            self.angle_mode = False
            self._hold_here()
            self.mode, self.mode_count = OFFBOARD, self.mode_count + 1


def heartbeat(mav, c: ArduCommander):
    base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if c.ardu_mode in GUIDED_MODES or c.ardu_mode in (AUTO, RTL, LOITER_MODE):
        base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    if c.armed:
        base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    status = mavlink.MAV_STATE_CRITICAL if c.failsafe else (
        mavlink.MAV_STATE_ACTIVE if c.armed else mavlink.MAV_STATE_STANDBY)
    return mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                c.ardu_mode, status)


def _field(holder, name: str, index: int | None = None, scale: float = 1.0):
    """(get, set) of ``holder.ardu.<name>`` [SI] in wire units (value / scale)."""
    def get():
        v = getattr(holder.ardu, name)
        return (v[index] if index is not None else v) / scale

    def set_(value):
        cur = getattr(holder.ardu, name)
        if index is not None:
            t = list(cur)
            t[index] = value * scale
            new = tuple(t)
        else:
            new = type(cur)(value * scale) if isinstance(cur, int) else value * scale
        holder.ardu = replace(holder.ardu, **{name: new})
    return get, set_


def param_defs(holder, system_id: int) -> list[ParamDef]:
    """ArduCopter's parameters bound to ``holder.ardu`` (the commander's ArduSettings, which
    the loops read at every step: a PARAM_SET is flown from the next physics step)."""
    cm, cdeg = 0.01, math.radians(0.01)
    defs = [
        ParamDef("SYSID_THISMAV", INT16, 1, 255, lambda: system_id, None),
        ParamDef("FRAME_CLASS", INT8, 0, 20, lambda: 1, None),         # quad
        ParamDef("FRAME_TYPE", INT8, 0, 20, lambda: 1, None),          # X
        ParamDef("GUID_OPTIONS", INT32, 0, 1023, *_field(holder, "guid_options")),
        ParamDef("GUID_TIMEOUT", REAL32, 0.1, 5.0, *_field(holder, "guid_timeout_s")),
        ParamDef("ATC_ANGLE_BOOST", INT8, 0, 1, *_field(holder, "angle_boost")),
        ParamDef("ATC_RATE_FF_ENAB", INT8, 0, 1, *_field(holder, "rate_ff")),
        ParamDef("WPNAV_SPEED_UP", REAL32, 10.0, 1000.0, *_field(holder, "speed_up_mps", None, cm)),
        ParamDef("WPNAV_SPEED_DN", REAL32, 10.0, 500.0, *_field(holder, "speed_dn_mps", None, cm)),
        ParamDef("LAND_SPEED", INT16, 30, 200, *_field(holder, "land_speed_mps", None, cm)),
        ParamDef("DISARM_DELAY", INT8, 0, 127, *_field(holder, "disarm_delay_s")),
        ParamDef("RTL_ALT", INT32, 30, 300000, *_field(holder, "rtl_alt_m", None, cm)),
        ParamDef("PSC_VELZ_P", REAL32, 1.0, 8.0, *_field(holder, "velz_p")),
        ParamDef("PSC_POSXY_P", REAL32, 0.5, 2.0, *_field(holder, "posxy_p")),
        ParamDef("PSC_VELXY_P", REAL32, 0.1, 6.0, *_field(holder, "velxy_p")),
        ParamDef("PSC_VELXY_I", REAL32, 0.02, 1.0, *_field(holder, "velxy_i")),
        ParamDef("PSC_VELXY_D", REAL32, 0.0, 1.0, *_field(holder, "velxy_d")),
        ParamDef("PSC_VELXY_IMAX", REAL32, 0.0, 4500.0, *_field(holder, "velxy_imax_mps2", None, cm)),
        ParamDef("PSC_POSZ_P", REAL32, 1.0, 3.0, *_field(holder, "posz_p")),
        ParamDef("PSC_ACCZ_P", REAL32, 0.2, 1.5, *_field(holder, "accz_p")),
        ParamDef("PSC_ACCZ_I", REAL32, 0.0, 3.0, *_field(holder, "accz_i")),
        ParamDef("PSC_ACCZ_IMAX", REAL32, 0.0, 1000.0, *_field(holder, "accz_imax", None, 0.001)),
        ParamDef("WPNAV_SPEED", REAL32, 20.0, 2000.0, *_field(holder, "wpnav_speed_mps", None, cm)),
        ParamDef("WPNAV_ACCEL", REAL32, 50.0, 500.0, *_field(holder, "wpnav_accel_mps2", None, cm)),
        ParamDef("WPNAV_ACCEL_Z", REAL32, 50.0, 500.0, *_field(holder, "wpnav_accel_z_mps2", None, cm)),
        ParamDef("ANGLE_MAX", INT16, 1000, 8000, *_field(holder, "angle_max_rad", None, cdeg)),
        ParamDef("FS_GCS_ENABLE", INT8, 0, 7, *_field(holder, "fs_gcs_enable")),
        ParamDef("FS_GCS_TIMEOUT", REAL32, 2.0, 120.0, *_field(holder, "fs_gcs_timeout_s")),
    ]
    for i, ax in enumerate(("RLL", "PIT", "YAW")):
        defs.append(ParamDef(f"ATC_ANG_{ax}_P", REAL32, 0.0, 12.0, *_field(holder, "ang_p", i)))
        for key, name, hi in (("P", "rat_p", 2.0), ("I", "rat_i", 2.0), ("D", "rat_d", 0.05),
                              ("IMAX", "rat_imax", 1.0)):
            defs.append(ParamDef(f"ATC_RAT_{ax}_{key}", REAL32, 0.0, hi, *_field(holder, name, i)))
    for i, ax in enumerate(("R", "P", "Y")):
        defs.append(ParamDef(f"ATC_ACCEL_{ax}_MAX", REAL32, 0.0, 180000.0, *_field(holder, "accel_max", i, cdeg)))
    return defs


def autopilot_version(mav):
    caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    return mav.autopilot_version_encode(caps, ARDUCOPTER_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                        0, 0, 0x4756414300000002, [0] * 18)


