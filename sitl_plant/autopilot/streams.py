"""The SITL's telemetry: which messages stream at which rate on each link, and how each is
encoded from the plant, the commander and the onboard loops (PX4's streams, SPEC §6)."""
from __future__ import annotations

import math
import time

from flight_common import frames
from mavlink_bridge.link import mavlink2 as mavlink
from mavlink_bridge.messages import Limits, encode_actuator_outputs, encode_state, thrust_to_pwm

from sitl_plant.autopilot.commander import Commander
from sitl_plant.physics.dynamics import derivative, rotor_wrench
from sitl_plant.physics.plant import Plant

SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
           | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
           | mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
           | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
           | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY)
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
BATTERY_MV = 16200         # 4S, as the SYS_STATUS of PX4's SITL

# PX4's onboard-link defaults [Hz] (SPEC §6; mavlink_main.cpp, MAVLINK_MODE_ONBOARD: checked
# against PX4-Autopilot main, commit 002d0ab, streams_mode_onboard, whose rates for these
# messages are v1.14's: ATTITUDE 100, ATTITUDE_QUATERNION 50, LOCAL_POSITION_NED 30,
# HIGHRES_IMU 50, GLOBAL_POSITION_INT 50, SYS_STATUS 5, EXTENDED_SYS_STATE 5, ATTITUDE_TARGET
# 10, SERVO_OUTPUT_RAW_0 10, VFR_HUD 10, HOME_POSITION 0.5, BATTERY_STATUS 0.5, SYSTEM_TIME 1;
# ACTUATOR_OUTPUT_STATUS is not in PX4's onboard set, sent here at 10 Hz) and a lighter
# ground-station set. PX4's onboard mode streams GPS_RAW_INT at its unlimited rate,
# i.e. each GPS fix; PX4's SITL GPS (the Gazebo plugin's default) gives 5 fixes/s: 5 Hz here,
# so the offboard .tlog holds it as a PX4 log would
OFFBOARD_STREAMS = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 100.0, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0, mavlink.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 5.0, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0, mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0, mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
    mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 10.0, mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0, mavlink.MAVLINK_MSG_ID_VFR_HUD: 10.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
}
GCS_STREAMS = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 20.0, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0, mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5, mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET: 5.0,
    mavlink.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mavlink.MAVLINK_MSG_ID_VFR_HUD: 4.0, mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
}
# POSITION_TARGET_LOCAL_NED: streamed by the PX4 personality (px4.py), requestable on both
STREAMABLE = set(OFFBOARD_STREAMS) | {mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED}
STATE_MSGS = {mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 0, mavlink.MAVLINK_MSG_ID_ATTITUDE: 1,
              mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 2}     # index in encode_state's list
REQUESTABLE = STREAMABLE | {mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, mavlink.MAVLINK_MSG_ID_HEARTBEAT,
                            mavlink.MAVLINK_MSG_ID_STATUSTEXT}
SAMPLE_ID = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION   # the lockstep sample
MAX_SAMPLE_HZ = 1000.0     # samples are stamped in ms (time_boot_ms): faster ones would collide
NEVER = 1 << 62


def set_interval(schedule: "StreamSchedule", mid: int, interval_us: float, phys_hz: float,
                 now_step: int) -> tuple[int, str | None]:
    """MAV_CMD_SET_MESSAGE_INTERVAL on one link: (MAV_RESULT, a warning to say or None). 0 µs is
    the link's default rate, < 0 stops the stream; faster than physics, or samples above 1 kHz
    (ms stamps would collide), are denied."""
    if mid not in STREAMABLE:
        return mavlink.MAV_RESULT_DENIED, None
    if interval_us == 0:
        hz = schedule.defaults.get(mid, 0.0)
    elif interval_us < 0:
        hz = 0.0
    else:
        hz = 1e6 / interval_us
        if hz > phys_hz:
            return mavlink.MAV_RESULT_DENIED, None
        if mid == SAMPLE_ID and hz > MAX_SAMPLE_HZ:
            return mavlink.MAV_RESULT_DENIED, f"Samples above {MAX_SAMPLE_HZ:g} Hz: ms stamps would collide"
    schedule.set_rate(mid, hz, now_step)
    return mavlink.MAV_RESULT_ACCEPTED, None


def _sample_last(item) -> bool:
    return item[0] == SAMPLE_ID


class StreamSchedule:
    """Message id → interval in physics steps and the step it is next due at."""

    def __init__(self, streams: dict, phys_hz: float):
        self.phys_hz = phys_hz
        self.intervals: dict[int, int] = {}
        self.next_due: dict[int, int] = {}
        self.earliest = NEVER                  # the smallest next_due: nothing before it
        self.defaults = dict(streams)
        for mid, hz in streams.items():
            self.set_rate(mid, hz, 0)

    def set_rate(self, msg_id: int, hz: float, now_step: int) -> None:
        if hz <= 0.0:
            self.intervals.pop(msg_id, None)
            self.next_due.pop(msg_id, None)
            self.earliest = min(self.next_due.values(), default=NEVER)
            return
        n = max(1, int(round(self.phys_hz / hz)))
        self.intervals[msg_id] = n
        # on the grid of multiples of the interval, not from whenever the request came: two
        # streams of one rate then sample the same instants (a position and an attitude of the
        # same instant, whatever order their SET_MESSAGE_INTERVALs arrived in), as gvac sim does
        self.next_due[msg_id] = -(-now_step // n) * n
        self.earliest = min(self.next_due.values())

    def take_due(self, step: int) -> list[int]:
        """The ids due at ``step``, the lockstep sample (ATTITUDE_QUATERNION) last, after the
        position of the same instant, so a client that triggers on it has both; each is
        rescheduled."""
        if step < self.earliest:
            return []
        due_now = []
        for mid, due in sorted(self.next_due.items(), key=_sample_last):
            if due > step:
                continue
            due_now.append(mid)
            self.next_due[mid] = max(due + self.intervals[mid], step + 1)
        self.earliest = min(self.next_due.values(), default=NEVER)
        return due_now


def specific_force_frd(plant: Plant, q_ned_frd) -> tuple[float, float, float]:
    """What an accelerometer reads [m/s², FRD]: the acceleration minus gravity, rotated into
    the body. On the ground its reaction holds the vehicle (no sinking, no sliding: the
    plant's ground model), so there the NED acceleration is 0 but for a lift-off upwards,
    and at rest the reading is −g on the body z axis, not the free fall of the rigid body
    alone."""
    p = plant
    w = rotor_wrench(p.c, p.motors)
    f_ext, tau_ext = p.last_wrench_ext
    d = derivative(p.x, w, f_ext, tau_ext, p.c)
    a_n, a_e, a_d = d[3], d[4], d[5]
    if p.x[2] >= 0.0:                        # on the ground plane (NED down positive)
        a_n = a_e = 0.0
        a_d = min(a_d, 0.0)
    R = frames.quat_to_rotmat(q_ned_frd)
    a = (a_n, a_e, a_d - p.c.g)              # specific force in NED
    return tuple(R[0][i] * a[0] + R[1][i] * a[1] + R[2][i] * a[2] for i in range(3))


class Telemetry:
    """Encodes each telemetry message from the vehicle as it is now; the personality gives
    HEARTBEAT and AUTOPILOT_VERSION."""

    def __init__(self, plant: Plant, commander: Commander, onboard, home: tuple[float, float, float],
                 limits: Limits, personality=None):
        self.plant, self.commander, self.onboard, self.home = plant, commander, onboard, home
        self.limits, self.personality = limits, personality
        self._meas = None
        self._state_key = None
        self._state_msgs: list = []
        M = mavlink
        self.encoders = {
            M.MAVLINK_MSG_ID_HIGHRES_IMU: self._highres_imu, M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery, M.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw,
            M.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._ext_sys_state,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position, M.MAVLINK_MSG_ID_HOME_POSITION: self._home,
            M.MAVLINK_MSG_ID_ATTITUDE_TARGET: self._attitude_target, M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self._servo,
            M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: self._actuators, M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda mav: self.personality.autopilot_version(mav),
            M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: lambda mav: position_target_local_encode(
                mav, self._t_ms(), *self.onboard.flown_position()),
        }
        if personality is not None:              # its own messages, or its own form of these
            self.encoders.update(personality.telemetry_encoders(self))

    def measurement(self):
        """The sensors' sample of this instant (one noise draw per instant)."""
        if self._meas is None or self._meas.time_s != self.plant.t:
            self._meas = self.plant.measure()
        return self._meas

    def state_msgs(self, mav) -> list:
        """ATTITUDE_QUATERNION, ATTITUDE, LOCAL_POSITION_NED of the current measurement,
        encoded once per step and codec."""
        key = (self.plant.steps, id(mav))
        if self._state_key != key:
            self._state_msgs = encode_state(mav, self.measurement())
            self._state_key = key
        return self._state_msgs

    def heartbeat(self, mav):
        return self.personality.heartbeat(mav, self.commander)

    def global_position(self, p_ned) -> tuple[int, int, int]:
        """NED [m] from home → lat, lon [1e-7 deg] and altitude AMSL [mm] (PX4's MapProjection:
        ``frames.ned_to_global``, the inverse of what a controller reading it uses)."""
        lat, lon, alt = frames.ned_to_global(p_ned, self.home)
        return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000))

    def messages(self, mav, mid: int) -> list:
        """The message(s) of id ``mid`` as of now, encoded with ``mav``; [] if not one we send."""
        if mid in STATE_MSGS:
            return [self.state_msgs(mav)[STATE_MSGS[mid]]]
        encode = self.encoders.get(mid)
        msg = None if encode is None else encode(mav)     # None: nothing to report now
        return [] if msg is None else [msg]

    # ------------------------------------------------------------------ one message each
    def _t_ms(self) -> int:
        return int(round(self.plant.t * 1000.0))

    def _t_us(self) -> int:
        return int(round(self.plant.t * 1e6))      # rounded: int() of 7.9999999 s gave 7 999 999 µs

    def _highres_imu(self, mav):
        s = self.measurement()
        acc = specific_force_frd(self.plant, s.q_ned_frd)
        return mav.highres_imu_encode(self._t_us(), *acc, *s.omega_frd_radps, 0.21, 0.0, 0.42,
                                      1013.25 - 0.12 * (-s.p_ned_m[2]), 0.0, -s.p_ned_m[2], 25.0, 0x1FFF, 0)

    def _pack(self) -> tuple:
        """(voltage [V], current [A], charge [0–1], drawn [A·h], cells) of the battery fault's
        pack (a scenario's, or one the wire put in: ``sim_faults``); without one, PX4 SITL's
        fixed 16.2 V 4S pack at 10 A, full, its draw unknown (None: −1 on the wire)."""
        b = getattr(self.plant.faults, "battery", None)
        if b is None:
            return BATTERY_MV / 1000, 10.0, 1.0, None, 4
        drawn = (b.f.state_of_charge - b.soc) * b.f.capacity_ah
        return b.voltage, b.current, b.soc, max(drawn, 0.0), b.f.cells

    def _sys_status(self, mav):
        # present, enabled and healthy: the SITL's sensors are simulated and never fail; the
        # pre-arm bit as PX4's commander sets it (healthy when arming would pass, and when
        # armed), which MAVSDK reads as Health.is_armable
        ok = PREARM if self.commander.armed or not self.commander.failsafe else 0
        v, i, soc, _, _ = self._pack()
        return mav.sys_status_encode(SENSORS | PREARM, SENSORS | PREARM, SENSORS | ok, 100,
                                     int(round(v * 1000)), int(round(i * 100)), int(round(soc * 100)),
                                     0, 0, 0, 0, 0, 0)

    def _battery(self, mav):
        v, i, soc, drawn, cells = self._pack()
        cell = int(round(v * 1000 / cells))
        cells_mv = [cell] * cells + [65535] * max(10 - cells, 0)     # cells 11–14: voltages_ext
        return mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO,
                                         2500, cells_mv[:10], int(round(i * 100)),
                                         -1 if drawn is None else int(round(drawn * 1000)), -1,
                                         int(round(soc * 100)), voltages_ext=(cells_mv[10:] + [0] * 4)[:4])

    def _gps_raw(self, mav):
        s = self.measurement()
        lat, lon, alt = self.global_position(s.p_ned_m)
        v = s.v_ned_mps
        speed = math.hypot(v[0], v[1])
        cog = int(round(math.degrees(math.atan2(v[1], v[0])) % 360 * 100)) if speed > 0.1 else 65535
        return mav.gps_raw_int_encode(self._t_us(), mavlink.GPS_FIX_TYPE_3D_FIX, lat, lon, alt, 70, 100,
                                      int(round(speed * 100)), cog, 12)

    def _vfr_hud(self, mav):
        s = self.measurement()
        v = s.v_ned_mps
        yaw = frames.quat_to_euler(s.q_ned_frd)[2]
        throttle = int(round(100 * frames.normalize_thrust(self.onboard.applied_thrust, self.limits.thrust_max_n)))
        return mav.vfr_hud_encode(0.0, math.hypot(v[0], v[1]), int(round(math.degrees(yaw))) % 360,
                                  throttle, -s.p_ned_m[2] + self.home[2], -v[2])

    def _ext_sys_state(self, mav):
        landed = mavlink.MAV_LANDED_STATE_ON_GROUND if self.plant.landed else mavlink.MAV_LANDED_STATE_IN_AIR
        return mav.extended_sys_state_encode(0, landed)

    def _global_position(self, mav):
        s = self.measurement()
        lat, lon, alt = self.global_position(s.p_ned_m)
        yaw = frames.quat_to_euler(s.q_ned_frd)[2]
        return mav.global_position_int_encode(self._t_ms(), lat, lon, alt, int(-s.p_ned_m[2] * 1000),
                                              *(int(round(v * 100)) for v in s.v_ned_mps),
                                              int(round(math.degrees(yaw) % 360 * 100)))

    def _home(self, mav):
        lat, lon, alt = self.global_position((0.0, 0.0, 0.0))
        return mav.home_position_encode(lat, lon, alt, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                        0.0, 0.0, 0.0, self._t_us())

    def _attitude_target(self, mav):
        ob = self.onboard
        q = ob.applied_q if ob.applied_q is not None else self.measurement().q_ned_frd
        return mav.attitude_target_encode(self._t_ms(), 0, list(q), *ob.applied_rates,
                                          frames.normalize_thrust(ob.applied_thrust, self.limits.thrust_max_n))

    def _servo(self, mav):
        # the motor commands, as PX4 reports its outputs (not the rotors' lagged thrust)
        p = self.plant
        pwm = [int(round(thrust_to_pwm(t, p.vehicle.motor_thrust_max_n))) if self.commander.armed else 900
               for t in p.motor_cmd]
        return mav.servo_output_raw_encode(self._t_us() & 0xFFFFFFFF, 0, *pwm, *([0] * 4), *([0] * 8))

    def _actuators(self, mav):
        p = self.plant
        return encode_actuator_outputs(mav, p.t, p.motor_cmd, p.vehicle.motor_thrust_max_n, self.commander.armed)

    def _system_time(self, mav):
        return mav.system_time_encode(int(time.time() * 1e6), self._t_ms())   # host UTC, vehicle boot time


_PT = mavlink
TARGET_BITS = ((_PT.POSITION_TARGET_TYPEMASK_X_IGNORE, _PT.POSITION_TARGET_TYPEMASK_Y_IGNORE,
                _PT.POSITION_TARGET_TYPEMASK_Z_IGNORE),
               (_PT.POSITION_TARGET_TYPEMASK_VX_IGNORE, _PT.POSITION_TARGET_TYPEMASK_VY_IGNORE,
                _PT.POSITION_TARGET_TYPEMASK_VZ_IGNORE),
               (_PT.POSITION_TARGET_TYPEMASK_AX_IGNORE, _PT.POSITION_TARGET_TYPEMASK_AY_IGNORE,
                _PT.POSITION_TARGET_TYPEMASK_AZ_IGNORE))
NOTHING_TARGETED = (sum(sum(b) for b in TARGET_BITS) | _PT.POSITION_TARGET_TYPEMASK_YAW_IGNORE
                    | _PT.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


def position_target_local_encode(mav, t_ms: int, sp, out):
    """POSITION_TARGET_LOCAL_NED as PX4 streams it (MavlinkStreamPositionTargetLocalNed, from
    vehicle_local_position_setpoint): the setpoint flown now — position as asked, velocity and
    acceleration as the cascade executed them (``out``: a PositionOutput) — with the ignore
    bits of what is not set; all ignored when no position setpoint is flown (``sp``: the
    FlatReference flown, None: none)."""
    if sp is None or out is None:
        return mav.position_target_local_ned_encode(t_ms, mavlink.MAV_FRAME_LOCAL_NED, NOTHING_TARGETED,
                                                    0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    mask = 0
    vals = []
    for bits, w in zip(TARGET_BITS, (sp.p_ned_m, out.vel_sp, out.acc_sp)):
        for bit, c in zip(bits, w):
            if not math.isfinite(c):
                mask |= bit
            vals.append(c if math.isfinite(c) else 0.0)
    return mav.position_target_local_ned_encode(t_ms, mavlink.MAV_FRAME_LOCAL_NED, mask, *vals,
                                                out.yaw_sp, out.yawspeed_sp)
