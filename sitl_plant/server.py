"""The SITL's MAVLink server: the plant behaves like a PX4 SITL vehicle on the wire (SPEC §6).

One thread, one loop. Each physics step: the autopilot logic picks what drives the mixer
(idle when disarmed; the offboard setpoint in OFFBOARD; its own position/attitude/rate loops
in AUTO modes), the plant steps, the supervisor runs (offboard loss → hold → land, landing
detection, auto-disarm), then the streams due at the new time are sent. Between steps the
sockets are polled and every datagram is parsed on its own; a datagram that does not parse,
carries an unknown message, targets another vehicle, is unsigned on a signed link, or holds
NaN/Inf or out-of-range fields is counted and dropped, never applied.

Clocks:
- real time: physics follows the wall clock; the latest setpoint is held.
- lockstep: time stands still after each ATTITUDE_QUATERNION sample on the offboard link
  until the setpoint stamped with that sample's time arrives (so a run is deterministic and
  as fast as both processes allow). Until the first setpoint ever arrives the sample is
  re-sent every 50 ms (wall); if a partner that was there stops answering for
  ``lockstep_wait_s``, the plant falls back to real-time pacing until setpoints resume, so
  that the offboard-loss failsafe can act.
"""
from __future__ import annotations

import gc
import json
import math
import select
import socket
import time
from dataclasses import dataclass
from pathlib import Path

from mavlink_bridge import frames
from mavlink_bridge.link import codec, mavlink2 as m, setup_signing
from mavlink_bridge.messages import (
    MAIN_AUTO, MAIN_OFFBOARD, MODE_NAMES, SUB_AUTO_LAND, SUB_AUTO_LOITER, SUB_AUTO_TAKEOFF,
    InvalidMessage, Limits, decode_attitude_target, decode_torque_setpoint, encode_state,
    px4_custom_mode)
from mavlink_bridge.types import RateSetpoint, TorqueSetpoint

from .dynamics import derivative, rotor_wrench
from .plant import Plant
from .px4_control import PositionController, Px4Gains, RateLoop, attitude_rate_setpoint

FORCE_ARM_MAGIC = 21196.0
PX4_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255      # v1.14.0, FIRMWARE_VERSION_TYPE_OFFICIAL

# PX4's onboard-link defaults [Hz] (SPEC §6) and a lighter ground-station set
OFFBOARD_STREAMS = {
    m.MAVLINK_MSG_ID_ATTITUDE: 100.0, m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    m.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0, m.MAVLINK_MSG_ID_HIGHRES_IMU: 50.0,
    m.MAVLINK_MSG_ID_SYS_STATUS: 5.0, m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0, m.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    m.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0, m.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
}
GCS_STREAMS = {
    m.MAVLINK_MSG_ID_ATTITUDE: 20.0, m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    m.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0, m.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0, m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    m.MAVLINK_MSG_ID_HOME_POSITION: 0.5, m.MAVLINK_MSG_ID_ATTITUDE_TARGET: 5.0,
}
MAX_DATAGRAM = 1200       # bytes; more queued messages go out in the next datagram
STREAMABLE = set(OFFBOARD_STREAMS)
STATE_MSGS = {m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 0, m.MAVLINK_MSG_ID_ATTITUDE: 1,
              m.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 2}     # index in encode_state's list
REQUESTABLE = STREAMABLE | {m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, m.MAVLINK_MSG_ID_HEARTBEAT,
                            m.MAVLINK_MSG_ID_STATUSTEXT}


@dataclass
class SitlOptions:
    """How the SITL process meets the world (ports, ids, clocks, failsafe timings)."""
    offboard_remote: tuple[str, int] = ("127.0.0.1", 14540)
    offboard_local_port: int = 14580
    gcs_remote: tuple[str, int] | None = ("127.0.0.1", 14550)
    gcs_local_port: int = 18570
    system_id: int = 1
    component_id: int = 1
    lockstep: bool = False
    lockstep_wait_s: float = 0.5
    lockstep_spin_s: float = 0.0        # busy-wait this long for a setpoint before sleeping
    loss_timeout_s: float = 1.0          # PX4 COM_OF_LOSS_T
    failsafe_hold_s: float = 2.0         # hold this long before landing
    disarm_after_land_s: float = 2.0     # PX4 COM_DISARM_LAND
    stream_live_s: float = 0.5           # a setpoint this recent makes the stream "live"
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)   # PX4 SITL's default
    signing_key: bytes | None = None
    stats_out: Path | None = None
    max_sim_time_s: float | None = None
    verbose: bool = False


@dataclass
class Counters:
    rx_datagrams: int = 0
    rx_messages: int = 0
    malformed: int = 0                   # did not parse (bad CRC, truncated, garbage)
    bad_signature: int = 0               # unsigned or wrongly signed on a signed link
    unknown_message: int = 0             # parsed, but not a message this vehicle takes
    wrong_target: int = 0
    invalid_field: int = 0               # NaN/Inf or out of range
    commands: int = 0
    setpoints_applied: int = 0
    setpoints_not_offboard: int = 0      # accepted for the stream check, not applied
    lockstep_missed: int = 0
    realtime_overruns: int = 0

    @property
    def rejected(self) -> int:
        return self.malformed + self.bad_signature + self.unknown_message + self.wrong_target + self.invalid_field


class Link:
    """One UDP endpoint with its own MAVLink codec, stream table and remote address."""

    def __init__(self, name: str, local_port: int, remote, streams: dict, sysid: int, compid: int,
                 phys_hz: float, signing_key: bytes | None):
        self.name = name
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)   # bursts are not lost
        self.sock.bind(("127.0.0.1" if remote and remote[0].startswith("127.") else "0.0.0.0", local_port))
        self.sock.setblocking(False)
        self.remote = remote
        self.out = bytearray()
        self.mav = codec(sysid, compid)
        if signing_key is not None:
            setup_signing(self.mav, signing_key)
        self.phys_hz = phys_hz
        self.intervals: dict[int, int] = {}        # msg id → interval in physics steps
        self.next_due: dict[int, int] = {}
        self.earliest = 1 << 62                    # the smallest next_due: nothing before it
        self.defaults = dict(streams)
        for mid, hz in streams.items():
            self.set_rate(mid, hz, 0)

    def set_rate(self, msg_id: int, hz: float, now_step: int) -> None:
        if hz <= 0.0:
            self.intervals.pop(msg_id, None)
            self.next_due.pop(msg_id, None)
            self.earliest = min(self.next_due.values(), default=1 << 62)
            return
        self.intervals[msg_id] = max(1, int(round(self.phys_hz / hz)))
        self.next_due[msg_id] = now_step
        self.earliest = min(self.next_due.values())

    def send(self, msg) -> None:
        """Queue a message; ``flush`` sends the queue as one datagram (as PX4 packs a mavlink
        iteration's messages), so a sample's position and attitude arrive together."""
        data = msg.pack(self.mav)
        if len(self.out) + len(data) > MAX_DATAGRAM:
            self.flush()
        self.out += data

    def flush(self) -> None:
        if not self.out:
            return
        data, self.out = bytes(self.out), bytearray()
        if self.remote is None:
            return
        try:
            self.sock.sendto(data, self.remote)
        except OSError:
            pass      # nobody listening (ICMP refused): UDP, so nothing to do

    def reset_parser(self) -> None:
        mav = self.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = m.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False


def _sample_last(item) -> bool:
    return item[0] == m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION


class SitlServer:
    def __init__(self, plant: Plant, options: SitlOptions, gains: Px4Gains = Px4Gains(),
                 log=print):
        self.plant = plant
        self.opt = options
        self.log = log if options.verbose else (lambda *a, **k: None)
        self.say = log
        v = plant.vehicle
        self.limits = Limits(v.thrust_max_n, v.torque_max_nm)
        self.gains = gains
        self.rate_loop = RateLoop(gains, v)
        self.pos_ctrl = PositionController(gains, v)
        self.phys_hz = 1.0 / plant.dt
        self.links = [Link("offboard", options.offboard_local_port, options.offboard_remote,
                           OFFBOARD_STREAMS, options.system_id, options.component_id,
                           self.phys_hz, options.signing_key)]
        if options.gcs_remote is not None:
            self.links.append(Link("gcs", options.gcs_local_port, options.gcs_remote, GCS_STREAMS,
                                   options.system_id, options.component_id, self.phys_hz,
                                   options.signing_key))
        self.count = Counters()
        # vehicle state machine
        self.armed = False
        self.mode = (MAIN_AUTO, SUB_AUTO_LOITER)
        self.failsafe = False
        self.failsafe_since: float | None = None
        self.hold_sp = (0.0, 0.0, 0.0)
        self.hold_yaw = 0.0
        self.takeoff_alt_m = 2.5
        self.airborne_since_arm = False
        self.air_since: float | None = None
        self.landed_since: float | None = None
        self.setpoint = None
        self.setpoint_rx_t: float | None = None      # sim time of the latest setpoint
        self.applied_rates = (0.0, 0.0, 0.0)
        self.applied_q: tuple | None = None
        self._mixed = None
        self.applied_thrust = 0.0
        # lockstep and latency bookkeeping
        self.partner_seen = False
        self.waiting_ms: int | None = None
        self.wait_started = 0.0
        self.degraded = False
        self.sample_wall: dict[int, float] = {}       # sample stamp [ms] → wall time sent
        self.answered: set[int] = set()
        self.last_sample_ms: int | None = None
        self.latencies_ms: list[float] = []
        self.cycles = 0
        self.late_or_missing = 0
        self.late_stamps_ms: list[int] = []          # the first 100, for diagnosis
        self._meas_cache = None
        self._hb_wall = 0.0
        self._hb_step = -10**9
        self._last_reject_report = (0.0, 0)
        self._after_ack: list = []
        self._state_msgs_key = None
        self._state_msgs: list = []
        self.stop = False

    # ------------------------------------------------------------------ helpers
    @property
    def t(self) -> float:
        return self.plant.t

    def time_ms(self) -> int:
        return int(round(self.plant.t * 1000.0))

    def broadcast(self, msg) -> None:
        for link in self.links:
            link.send(msg)

    def statustext(self, severity: int, text: str) -> None:
        self.say(f"[sitl t={self.t:7.3f}] {text}")
        self.broadcast(self.links[0].mav.statustext_encode(severity, text.encode()[:50], 0, 0))

    def mode_name(self) -> str:
        return MODE_NAMES.get(self.mode, f"{self.mode}")

    def set_mode(self, main: int, sub: int = 0) -> None:
        if (main, sub) == self.mode:
            return
        if (main, sub) == (MAIN_AUTO, SUB_AUTO_LOITER):
            s = self.plant.true_state()
            self.hold_sp = s.p_ned_m
            self.hold_yaw = frames.quat_to_euler(s.q_ned_frd)[2]
        self.mode = (main, sub)
        self.pos_ctrl.reset()
        self.log(f"[sitl t={self.t:7.3f}] mode {self.mode_name()}")
        self.send_heartbeats()

    def stream_live(self) -> bool:
        return self.setpoint_rx_t is not None and self.t - self.setpoint_rx_t <= self.opt.stream_live_s

    def state_msgs(self, mav) -> list:
        """ATTITUDE_QUATERNION, ATTITUDE, LOCAL_POSITION_NED of the current measurement,
        encoded once per step and codec."""
        key = (self.plant.steps, id(mav))
        if self._state_msgs_key != key:
            self._state_msgs = encode_state(mav, self.measurement())
            self._state_msgs_key = key
        return self._state_msgs

    def measurement(self):
        if self._meas_cache is None or self._meas_cache.time_s != self.t:
            self._meas_cache = self.plant.measure()
        return self._meas_cache

    # ------------------------------------------------------------------ outgoing
    def heartbeat_msg(self, mav):
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= m.MAV_MODE_FLAG_SAFETY_ARMED
        if self.failsafe:
            status = m.MAV_STATE_CRITICAL
        else:
            status = m.MAV_STATE_ACTIVE if self.armed else m.MAV_STATE_STANDBY
        return mav.heartbeat_encode(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, base,
                                    px4_custom_mode(*self.mode), status)

    def send_heartbeats(self) -> None:
        for link in self.links:
            link.send(self.heartbeat_msg(link.mav))
        self._hb_wall = time.monotonic()
        self._hb_step = self.plant.steps

    def stream_msgs(self, link: Link, mid: int) -> list:
        mav, p = link.mav, self.plant
        t_ms = self.time_ms()
        if mid in STATE_MSGS:
            return [self.state_msgs(mav)[STATE_MSGS[mid]]]
        if mid == m.MAVLINK_MSG_ID_HIGHRES_IMU:
            s = self.measurement()
            w = rotor_wrench(p.c, p.motors)
            f_ext, tau_ext = p.last_wrench_ext
            d = derivative(p.x, w, f_ext, tau_ext, p.c)
            R = frames.quat_to_rotmat(s.q_ned_frd)
            a = (d[3], d[4], d[5] - p.c.g)           # specific force in NED
            acc = tuple(R[0][i] * a[0] + R[1][i] * a[1] + R[2][i] * a[2] for i in range(3))
            return [mav.highres_imu_encode(int(p.t * 1e6), *acc, *s.omega_frd_radps, 0.21, 0.0, 0.42,
                                           1013.25 - 0.12 * (-s.p_ned_m[2]), 0.0, -s.p_ned_m[2],
                                           25.0, 0x1FFF, 0)]
        if mid == m.MAVLINK_MSG_ID_SYS_STATUS:
            return [mav.sys_status_encode(0, 0, 0, 100, 16200, 1000, 100, 0, 0, 0, 0, 0, 0)]
        if mid == m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            landed = m.MAV_LANDED_STATE_ON_GROUND if p.landed else m.MAV_LANDED_STATE_IN_AIR
            return [mav.extended_sys_state_encode(0, landed)]
        if mid == m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            s = self.measurement()
            lat, lon, alt = self.global_position(s.p_ned_m)
            yaw = frames.quat_to_euler(s.q_ned_frd)[2]
            return [mav.global_position_int_encode(t_ms, lat, lon, alt, int(-s.p_ned_m[2] * 1000),
                                                   *(int(round(v * 100)) for v in s.v_ned_mps),
                                                   int(round(math.degrees(yaw) % 360 * 100)))]
        if mid == m.MAVLINK_MSG_ID_HOME_POSITION:
            lat, lon, alt = self.global_position((0.0, 0.0, 0.0))
            return [mav.home_position_encode(lat, lon, alt, 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                             0.0, 0.0, 0.0, int(p.t * 1e6))]
        if mid == m.MAVLINK_MSG_ID_ATTITUDE_TARGET:
            q = self.applied_q if self.applied_q is not None else self.measurement().q_ned_frd
            return [mav.attitude_target_encode(t_ms, 0, list(q), *self.applied_rates,
                                               frames.normalize_thrust(self.applied_thrust,
                                                                       self.limits.thrust_max_n))]
        if mid == m.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
            pwm = [int(1000 + 1000 * t / p.vehicle.motor_thrust_max_n) if self.armed else 900
                   for t in p.motors]
            return [mav.servo_output_raw_encode(int(p.t * 1e6) & 0xFFFFFFFF, 0, *pwm, *([0] * 4),
                                                *([0] * 8))]
        if mid == m.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (m.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | m.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET | m.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
            return [mav.autopilot_version_encode(caps, PX4_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                                                 [0] * 8, 0, 0, 0x4756414300000001, [0] * 18)]
        if mid == m.MAVLINK_MSG_ID_HEARTBEAT:
            return [self.heartbeat_msg(mav)]
        return []

    def global_position(self, p_ned) -> tuple[int, int, int]:
        lat0, lon0, alt0 = self.opt.home
        r_earth = 6378137.0
        lat = lat0 + math.degrees(p_ned[0] / r_earth)
        lon = lon0 + math.degrees(p_ned[1] / (r_earth * math.cos(math.radians(lat0))))
        return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round((alt0 - p_ned[2]) * 1000))

    def send_streams(self) -> bool:
        """Send what is due now; True if the offboard link sent its lockstep sample."""
        step = self.plant.steps
        sampled = False
        for link in self.links:
            if step < link.earliest:
                continue
            # the lockstep sample (ATTITUDE_QUATERNION) goes last, after the position of the
            # same instant, so a client that triggers on it has both
            for mid, due in sorted(link.next_due.items(), key=_sample_last):
                if due > step:
                    continue
                for msg in self.stream_msgs(link, mid):
                    link.send(msg)
                link.next_due[mid] = max(due + link.intervals[mid], step + 1)
                if link is self.links[0] and mid == m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
                    sampled = True
            link.earliest = min(link.next_due.values(), default=1 << 62)
        if sampled:
            self.note_sample()
        if step - self._hb_step >= self.phys_hz or time.monotonic() - self._hb_wall >= 1.0:
            self.send_heartbeats()
        self.flush()
        return sampled

    def flush(self) -> None:
        for link in self.links:
            link.flush()

    def note_sample(self) -> None:
        ms = self.time_ms()
        prev = self.last_sample_ms
        if prev is not None and prev not in self.answered and self.counting():
            self.late_or_missing += 1
            if len(self.late_stamps_ms) < 100:
                self.late_stamps_ms.append(prev)
        self.answered.discard(prev)
        self.last_sample_ms = ms
        self.sample_wall[ms] = time.perf_counter()
        if len(self.sample_wall) > 512:
            for k in sorted(self.sample_wall)[:256]:
                del self.sample_wall[k]

    def counting(self) -> bool:
        return self.armed and self.mode == (MAIN_OFFBOARD, 0)

    # ------------------------------------------------------------------ incoming
    def spin(self, seconds: float) -> None:
        """Busy-wait on the offboard link for the lockstep setpoint, up to ``seconds``: on a
        core of its own this answers faster than a sleep in select() and the wake-up after it."""
        if seconds <= 0.0:
            return
        self.flush()
        link = self.links[0]
        deadline = time.perf_counter() + seconds
        while self.waiting_ms is not None and time.perf_counter() < deadline:
            self.read_one(link)

    def read_one(self, link: Link) -> bool:
        """Handle one waiting datagram of ``link`` (and send its replies); False if none."""
        try:
            data, addr = link.sock.recvfrom(65535)
        except OSError:            # BlockingIOError: nothing waiting; others: nothing usable
            return False
        self.on_datagram(link, data, addr)
        link.flush()               # ACKs and replies at once
        return True

    def poll(self, timeout: float) -> None:
        self.flush()               # what is queued goes out before we wait
        socks = [link.sock for link in self.links]
        try:
            ready, _, _ = select.select(socks, [], [], max(0.0, timeout))
        except InterruptedError:
            return
        for s in ready:
            link = next(lnk for lnk in self.links if lnk.sock is s)
            for _ in range(256):
                if not self.read_one(link):
                    break

    def on_datagram(self, link: Link, data: bytes, addr) -> None:
        c = self.count
        c.rx_datagrams += 1
        try:
            msgs = link.mav.parse_buffer(data) or []
        except Exception:      # pymavlink raises a variety of errors on hostile bytes
            msgs = []
            c.malformed += 1
        leftover = link.mav.buf_len()
        if leftover:
            c.malformed += 1
        link.reset_parser()
        peer = False
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                reason = getattr(msg, "reason", "")
                if "signature" in reason.lower() or "unsigned" in reason.lower():
                    c.bad_signature += 1
                elif "unknown" in reason.lower():
                    c.unknown_message += 1
                else:
                    c.malformed += 1
                continue
            c.rx_messages += 1
            if self.on_message(link, msg) and msg.get_type() == "HEARTBEAT":
                peer = True
        if peer:
            link.remote = addr     # answer the peer that announces itself with a HEARTBEAT
        self.report_rejects()

    def targets_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.opt.system_id) and tc in (0, self.opt.component_id)

    def on_message(self, link: Link, msg) -> bool:
        """Handle one parsed message; False if it was rejected (counted)."""
        kind = msg.get_type()
        if kind in ("HEARTBEAT", "SYSTEM_TIME", "TIMESYNC", "PARAM_REQUEST_LIST", "PING"):
            return True
        if not self.targets_us(msg):
            self.count.wrong_target += 1
            return False
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.count.commands += 1
            return self.on_command(link, msg)
        if kind == "SET_ACTUATOR_CONTROL_TARGET":
            decode, stamp_ms = decode_torque_setpoint, msg.time_usec // 1000
        elif kind == "SET_ATTITUDE_TARGET":
            decode, stamp_ms = decode_attitude_target, msg.time_boot_ms
        else:
            self.count.unknown_message += 1
            return False
        try:
            sp = decode(msg, self.limits)
        except InvalidMessage as e:
            self.count.invalid_field += 1
            self.log(f"[sitl] dropped: {e}")
            return False
        self.on_setpoint(sp, stamp_ms)
        return True

    def on_setpoint(self, sp, stamp_ms: int) -> None:
        self.setpoint_rx_t = self.t
        self.partner_seen = True
        if self.waiting_ms is not None and stamp_ms >= self.waiting_ms:
            self.waiting_ms = None
            self.degraded = False
        if stamp_ms in self.sample_wall and stamp_ms not in self.answered:
            self.answered.add(stamp_ms)
            if self.counting():
                self.cycles += 1
                self.latencies_ms.append(1e3 * (time.perf_counter() - self.sample_wall[stamp_ms]))
        self.setpoint = sp
        if self.mode == (MAIN_OFFBOARD, 0):
            self.count.setpoints_applied += 1
        else:
            self.count.setpoints_not_offboard += 1

    def report_rejects(self) -> None:
        n = self.count.rejected
        last_wall, last_n = self._last_reject_report
        now = time.monotonic()
        if n > last_n and now - last_wall >= 1.0:
            c = self.count
            self.statustext(m.MAV_SEVERITY_WARNING,
                            f"Rejected {n} msgs: bad {c.malformed} sig {c.bad_signature} "
                            f"unk {c.unknown_message} tgt {c.wrong_target} val {c.invalid_field}")
            self._last_reject_report = (now, n)

    # ------------------------------------------------------------------ commands
    def ack(self, link: Link, command: int, result: int) -> None:
        link.send(link.mav.command_ack_encode(command, result, 0, 0, 0, 0))

    def on_command(self, link: Link, msg) -> bool:
        cmd = msg.command
        if msg.get_type() == "COMMAND_INT":
            params = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z]
        else:
            params = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        handler = {
            m.MAV_CMD_COMPONENT_ARM_DISARM: self.cmd_arm,
            m.MAV_CMD_DO_SET_MODE: self.cmd_set_mode,
            m.MAV_CMD_NAV_LAND: self.cmd_land,
            m.MAV_CMD_NAV_TAKEOFF: self.cmd_takeoff,
            m.MAV_CMD_SET_MESSAGE_INTERVAL: lambda p: self.cmd_message_interval(link, p),
            m.MAV_CMD_REQUEST_MESSAGE: lambda p: self.cmd_request_message(link, p),
        }.get(cmd)
        if handler is None:
            self.ack(link, cmd, m.MAV_RESULT_UNSUPPORTED)
            return True
        self._after_ack = []
        invalid_before = self.count.invalid_field
        self.ack(link, cmd, handler(params))
        for msg in self._after_ack:
            link.send(msg)
        return self.count.invalid_field == invalid_before

    def cmd_arm(self, p) -> int:
        arm = p[0]
        force = p[1] == FORCE_ARM_MAGIC
        if arm == 1.0:
            if self.armed:
                return m.MAV_RESULT_ACCEPTED
            if self.failsafe:
                self.statustext(m.MAV_SEVERITY_CRITICAL, "Arming denied: failsafe active")
                return m.MAV_RESULT_DENIED
            if not self.plant.landed and not force:
                self.statustext(m.MAV_SEVERITY_CRITICAL, "Arming denied: not landed")
                return m.MAV_RESULT_DENIED
            if self.mode == (MAIN_OFFBOARD, 0) and not self.stream_live():
                self.statustext(m.MAV_SEVERITY_CRITICAL, "Arming denied: no offboard setpoints")
                return m.MAV_RESULT_DENIED
            self.armed = True
            self.airborne_since_arm = False
            self.air_since = None
            self.landed_since = None
            self.rate_loop.reset()
            self.pos_ctrl.reset()
            if not math.isfinite(self.plant.disturbance_t0):
                self.plant.disturbance_t0 = self.t      # scenario time starts at first arming
            self.statustext(m.MAV_SEVERITY_INFO, "Armed")
            self.send_heartbeats()
            return m.MAV_RESULT_ACCEPTED
        if arm == 0.0:
            if not self.armed:
                return m.MAV_RESULT_ACCEPTED
            if not self.plant.landed and not force:
                self.statustext(m.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
                return m.MAV_RESULT_DENIED
            self.disarm("Disarmed")
            return m.MAV_RESULT_ACCEPTED
        self.count.invalid_field += 1
        return m.MAV_RESULT_DENIED

    def disarm(self, why: str) -> None:
        self.armed = False
        self.failsafe = False
        self.failsafe_since = None
        self.statustext(m.MAV_SEVERITY_INFO, why)
        self.send_heartbeats()

    def cmd_set_mode(self, p) -> int:
        if not all(math.isfinite(v) for v in p[:3]):
            self.count.invalid_field += 1
            return m.MAV_RESULT_DENIED
        if not int(p[0]) & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return m.MAV_RESULT_UNSUPPORTED
        main, sub = int(p[1]), int(p[2])
        if main == MAIN_OFFBOARD:
            if not self.stream_live():
                self.statustext(m.MAV_SEVERITY_CRITICAL, "Switching to Offboard denied: no setpoints")
                return m.MAV_RESULT_DENIED
            self.failsafe = False
            self.set_mode(MAIN_OFFBOARD, 0)
            return m.MAV_RESULT_ACCEPTED
        if main == MAIN_AUTO and sub in (SUB_AUTO_LOITER, SUB_AUTO_LAND):
            self.set_mode(main, sub)
            return m.MAV_RESULT_ACCEPTED
        if main == MAIN_AUTO and sub == SUB_AUTO_TAKEOFF:
            return self.cmd_takeoff([math.nan] * 7)
        return m.MAV_RESULT_UNSUPPORTED

    def cmd_land(self, p) -> int:
        self.set_mode(MAIN_AUTO, SUB_AUTO_LAND)
        return m.MAV_RESULT_ACCEPTED

    def cmd_takeoff(self, p) -> int:
        if not self.armed:
            self.statustext(m.MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            return m.MAV_RESULT_DENIED
        alt = p[6]                         # AMSL [m], as MAVLink's NAV_TAKEOFF param 7
        alt0 = self.opt.home[2]
        self.takeoff_alt_m = (alt - alt0) if math.isfinite(alt) and alt > alt0 else 2.5
        s = self.plant.true_state()
        self.hold_sp = (s.p_ned_m[0], s.p_ned_m[1], -self.takeoff_alt_m)
        self.hold_yaw = frames.quat_to_euler(s.q_ned_frd)[2]
        self.mode = (MAIN_AUTO, SUB_AUTO_TAKEOFF)
        self.send_heartbeats()
        return m.MAV_RESULT_ACCEPTED

    def cmd_message_interval(self, link: Link, p) -> int:
        mid, interval_us = p[0], p[1]
        if not (math.isfinite(mid) and math.isfinite(interval_us)):
            self.count.invalid_field += 1
            return m.MAV_RESULT_DENIED
        if int(mid) not in STREAMABLE:
            return m.MAV_RESULT_DENIED
        mid = int(mid)
        if interval_us == 0:
            hz = link.defaults.get(mid, 0.0)
        elif interval_us < 0:
            hz = 0.0
        else:
            hz = 1e6 / interval_us
            if hz > self.phys_hz:
                return m.MAV_RESULT_DENIED
        link.set_rate(mid, hz, self.plant.steps)
        return m.MAV_RESULT_ACCEPTED

    def cmd_request_message(self, link: Link, p) -> int:
        mid = p[0]
        if not math.isfinite(mid):
            self.count.invalid_field += 1
            return m.MAV_RESULT_DENIED
        if int(mid) not in REQUESTABLE:
            return m.MAV_RESULT_DENIED
        self._after_ack.extend(self.stream_msgs(link, int(mid)))     # ACK first, as PX4
        return m.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ flight
    def control(self) -> None:
        """Choose the mixer input for the coming physics step."""
        p = self.plant
        dt = p.dt
        if not self.armed:
            p.command_rotors([p.vehicle.motor_thrust_min_n] * 4)
            self.rate_loop.reset()
            self.applied_thrust, self.applied_rates = 0.0, (0.0, 0.0, 0.0)
            return
        offboard = self.mode == (MAIN_OFFBOARD, 0) and self.setpoint is not None
        if offboard and isinstance(self.setpoint, TorqueSetpoint):
            sp = self.setpoint
            if sp is not self._mixed:          # held between setpoints: mix once
                p.command_wrench(sp.thrust_n, sp.torque_frd_nm)
                self._mixed = sp
                self.applied_thrust, self.applied_rates = sp.thrust_n, (0.0, 0.0, 0.0)
                self.applied_q = None          # none: the vehicle's own attitude
            return
        self._mixed = None
        # the autopilot's own loops use a perfect estimate: the plant's state itself
        if offboard and isinstance(self.setpoint, RateSetpoint):
            sp = self.setpoint
            self.applied_q = None
            self.apply_rates(sp.thrust_n, sp.omega_frd_radps, p.x[10:13], dt)
            return
        s = p.true_state()
        if offboard:
            sp = self.setpoint
            rates = attitude_rate_setpoint(self.gains, s.q_ned_frd, sp.q_ned_frd, sp.yaw_rate_radps)
            self.applied_q = sp.q_ned_frd
            self.apply_rates(sp.thrust_n, rates, s.omega_frd_radps, dt)
            return
        # the autopilot's own modes: hold, land, take-off (also OFFBOARD before any setpoint)
        vz = None
        if self.mode == (MAIN_AUTO, SUB_AUTO_LAND):
            self.hold_sp = (self.hold_sp[0], self.hold_sp[1], s.p_ned_m[2])
            vz = self.gains.land_speed_mps
        elif self.mode == (MAIN_AUTO, SUB_AUTO_TAKEOFF):
            vz = -min(self.gains.takeoff_speed_mps, max(0.3, s.p_ned_m[2] - self.hold_sp[2]))
            if s.p_ned_m[2] - self.hold_sp[2] < 0.1:
                self.set_mode(MAIN_AUTO, SUB_AUTO_LOITER)
                vz = None
        thrust, q_sp = self.pos_ctrl.update(s.p_ned_m, s.v_ned_mps, self.hold_sp, self.hold_yaw, dt, vz)
        self.applied_q = q_sp
        rates = attitude_rate_setpoint(self.gains, s.q_ned_frd, q_sp)
        self.apply_rates(thrust, rates, s.omega_frd_radps, dt)

    def apply_rates(self, thrust: float, rates, omega_frd, dt: float) -> None:
        tq, sp = self.rate_loop.torque(rates, omega_frd, dt, landed=self.plant.landed)
        self.plant.command_wrench(thrust, tq)
        self.applied_thrust, self.applied_rates = thrust, sp

    def supervise(self) -> None:
        p = self.plant
        if not self.armed:
            return
        if not p.landed:
            # a landing counts only after a real flight: 1 s in the air (PX4's land
            # detector has a similar hysteresis)
            if self.air_since is None:
                self.air_since = self.t
            elif self.t - self.air_since >= 1.0:
                self.airborne_since_arm = True
            self.landed_since = None
        else:
            self.air_since = None
        if p.landed and self.airborne_since_arm:
            if self.landed_since is None:
                self.landed_since = self.t
                self.statustext(m.MAV_SEVERITY_INFO, "Landing detected")
            elif self.t - self.landed_since >= self.opt.disarm_after_land_s:
                self.disarm("Disarmed by landing")
                return
        if self.mode == (MAIN_OFFBOARD, 0) and self.setpoint_rx_t is not None \
                and self.t - self.setpoint_rx_t > self.opt.loss_timeout_s:
            self.failsafe = True
            self.failsafe_since = self.t
            self.set_mode(MAIN_AUTO, SUB_AUTO_LOITER)
            self.statustext(m.MAV_SEVERITY_CRITICAL, "Failsafe: offboard signal lost, holding")
        if self.failsafe and self.mode == (MAIN_AUTO, SUB_AUTO_LOITER) \
                and self.t - self.failsafe_since >= self.opt.failsafe_hold_s:
            self.set_mode(MAIN_AUTO, SUB_AUTO_LAND)
            self.statustext(m.MAV_SEVERITY_CRITICAL, "Failsafe: landing")

    def physics_step(self) -> None:
        self.control()
        self.plant.step()
        self.supervise()

    # ------------------------------------------------------------------ loops
    def run(self) -> None:
        self.say(f"[sitl] {'lockstep' if self.opt.lockstep else 'real time'}, physics "
                 f"{self.phys_hz:.0f} Hz; offboard link udp 127.0.0.1:{self.links[0].sock.getsockname()[1]}"
                 f" → {self.opt.offboard_remote[0]}:{self.opt.offboard_remote[1]}")
        self.send_heartbeats()
        # a real-time loop: move what exists now out of the collector's way, collect rarely
        gc.freeze()
        gc.set_threshold(50_000, 50, 100)
        wall0 = time.perf_counter()
        step0 = 0
        try:
            while not self.stop:
                if self.opt.max_sim_time_s is not None and self.t >= self.opt.max_sim_time_s:
                    break
                if self.opt.lockstep and not self.degraded:
                    self.lockstep_iteration()
                    wall0, step0 = time.perf_counter(), self.plant.steps
                else:
                    wall0, step0 = self.realtime_iteration(wall0, step0)
        finally:
            self.close()

    def lockstep_iteration(self) -> None:
        if self.waiting_ms is None:
            if self.send_streams():
                self.waiting_ms = self.last_sample_ms
                self.wait_started = time.monotonic()
                return
            self.physics_step()
            if self.plant.steps % 10 == 0:      # commands also get in between samples
                self.poll(0.0)
            return
        self.spin(self.opt.lockstep_spin_s)
        if self.waiting_ms is not None:
            self.poll(0.05)
        if self.waiting_ms is None:
            self.physics_step()
            return
        waited = time.monotonic() - self.wait_started
        if self.partner_seen and waited >= self.opt.lockstep_wait_s:
            self.count.lockstep_missed += 1
            self.degraded = True
            self.waiting_ms = None
            self.statustext(m.MAV_SEVERITY_WARNING, "Lockstep partner silent: running in real time")
            self.physics_step()
            return
        # beacon: the same sample again, so a partner that starts now (or lost it) can answer
        link = self.links[0]
        for mid in (m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION):
            for msg in self.stream_msgs(link, mid):
                link.send(msg)
        if time.monotonic() - self._hb_wall >= 1.0:
            self.send_heartbeats()

    def realtime_iteration(self, wall0: float, step0: int) -> tuple[float, int]:
        target = step0 + int((time.perf_counter() - wall0) * self.phys_hz)
        behind = target - self.plant.steps
        if behind > 50:            # more than 50 ms behind: do not try to catch up
            self.count.realtime_overruns += 1
            wall0 = time.perf_counter()
            step0 = self.plant.steps
            behind = 1
        for _ in range(max(0, behind)):
            self.physics_step()
            self.send_streams()
            self.poll(0.0)
        next_wall = wall0 + (self.plant.steps + 1 - step0) / self.phys_hz
        self.poll(next_wall - time.perf_counter())
        return wall0, step0

    def stats(self) -> dict:
        lat = sorted(self.latencies_ms)

        def pct(q):
            return lat[min(len(lat) - 1, int(q * len(lat)))] if lat else None
        return {
            "mode": "lockstep" if self.opt.lockstep else "realtime",
            "sim_time_s": self.t,
            "cycles": self.cycles,
            "late_or_missing_setpoints": self.late_or_missing,
            "late_stamps_s": [ms / 1000.0 for ms in self.late_stamps_ms],
            "latency_ms_p50": pct(0.5), "latency_ms_p99": pct(0.99),
            "latency_ms_max": lat[-1] if lat else None,
            "counters": {k: getattr(self.count, k) for k in Counters.__dataclass_fields__},
            "rejected": self.count.rejected,
            "armed": self.armed, "flight_mode": self.mode_name(), "failsafe": self.failsafe,
        }

    def close(self) -> None:
        self.flush()
        if self.opt.stats_out is not None:
            Path(self.opt.stats_out).write_text(json.dumps(self.stats(), indent=2) + "\n")
        for link in self.links:
            link.sock.close()
        self.say(f"[sitl] stopped at t={self.t:.3f} s; rejected {self.count.rejected} messages")
