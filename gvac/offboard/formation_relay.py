"""The formation relay: the leader's state, heard as a ground station hears it, forwarded to each
follower's ``gvac offboard --setpoints`` link as SET_POSITION_TARGET_LOCAL_NED in that
follower's own local frame (``gvac fly --formation``; docs/fleet.md, "Formations").

Why here (gvac.offboard): it is a MAVLink client of the vehicles and of the controllers, with
no simulator, as the offboard process is; the layer's imports (flight_common, mavlink_bridge)
are all it needs, and ``gvac.apps`` (``gvac fly``) runs it.

What it reads, on the vehicles' ground-station links (one socket hears every system):
- the leader's GLOBAL_POSITION_INT (lat/lon 1e-7°, altitude AMSL mm, relative_alt mm, vx/vy/vz
  cm/s, hdg cdeg), asked at ``LEADER_HZ`` with MAV_CMD_SET_MESSAGE_INTERVAL (the ground
  link's default is 5 Hz): 1e-7° of latitude is 1.11 cm, of longitude 1.11·cos(lat) cm
  (0.75 cm at 47.4°), the velocity 1 cm/s;
- the leader's HEARTBEAT: it is forwarded only while it is armed, in OFFBOARD (PX4's
  custom_mode main mode 6) and ``AIRBORNE_M`` above its home (relative_alt). Decision: a
  leader on the ground, landing, or in a failsafe after its controller died is no path to
  follow; then nothing is sent, the followers' setpoints go stale after ``leader_timeout_s``
  and each holds where it is and says so (gvac.offboard.setpoints). Forwarding starts once
  the leader climbs or descends at most ``START_VZ_MPS`` (0.5 m/s): the follower's first
  setpoint is joined from its hover within PX4's 1 m/s vertical limit (the leader's take-off
  climb at 1.5 m/s, joined as a first setpoint, was joined over the ladder's longest 27 s and
  its velocity difference carried the follower's reference 15 m down, measured in process);
  after it, the stream is taken point by point (setpoints_path.streamed). A leader beyond
  its path's envelope (``envelope_of``: 1.2 × its reference's largest horizontal and vertical
  speed and acceleration + a margin) is out of control — a leader whose controller died flies on the last
  setpoint for PX4's COM_OF_LOSS_T (1 s) before its failsafe, and followers that followed it
  were carried off and lost in the hold after it (measured: three of four runs) — and nothing
  is forwarded;
- once forwarding has begun and stopped (the leader landed, in a failsafe, beyond its
  envelope, out of OFFBOARD), it is not taken up again in that flight (``withdrawn``): every
  follower holds; a second first join, started from a hold under way, was where followers were
  lost. A repeat of the leader's last sample (a duplicated datagram) is counted and dropped;
- each follower's HOME_POSITION (its local frame's origin: this SITL's EKF origin is its home,
  as a PX4 instance's GPS_GLOBAL_ORIGIN; 0.5 Hz on the ground link): nothing is sent to a
  follower before its home is known.

What it sends each follower, for each leader message (``setpoint_for``; a target lower than
``FLOOR_M``, 0.5 m above the follower's home, is put there and its descent taken out: a backstop
to the load's check, gvac.common.formation.check_floor):
- position = ``frames.global_to_ned`` of the leader about the follower's home, + the offset
  (frame ``leader``: turned by the leader's yaw; ``world``: as given). The axes of two local
  frames 2 m apart differ by the meridians' convergence (1e-5 rad per km east): neglected;
- velocity = the leader's, + ψ̇ ẑ × offset in the leader frame (included);
- acceleration = the leader's velocity differenced: the slope of a least-squares line through
  its last ``ACCEL_WINDOW_S`` of samples (the leader's time_boot_ms), minus ψ̇²·offset_h in the
  leader frame. With 1 cm/s steps (σ = 0.29 cm/s) at 50 Hz, an 0.2 s window's slope has
  σ ≈ 1.4 cm/s² and lags the true acceleration by half the window, 0.1 s;
- yaw = the leader's heading, yaw rate ψ̇ = the slope of its unwrapped heading over the same
  window. time_boot_ms: the leader's; target: the follower's system id.
"""
from __future__ import annotations

import math
import socket
from collections import deque
from dataclasses import dataclass

from flight_common import frames
from mavlink_bridge.link import mavlink2 as mavlink

LEADER_HZ = 50.0
AIRBORNE_M = 0.5
ACCEL_WINDOW_S = 0.2
START_VZ_MPS = 0.5
FLOOR_M = 0.5                  # no follower target below this height above its own home
PX4_MAIN_OFFBOARD = 6
RELAY_SYSID, RELAY_COMPID = 250, mavlink.MAV_COMP_ID_MISSIONPLANNER
HDG_UNKNOWN = 65535


@dataclass(frozen=True)
class Setpoint:
    """One SET_POSITION_TARGET_LOCAL_NED to a follower (its local NED frame, SI)."""
    target_system: int
    time_boot_ms: int
    p_ned_m: tuple
    v_ned_mps: tuple
    a_ned_mps2: tuple
    yaw_rad: float
    yaw_rate_radps: float


def slope(samples) -> float:
    """The least-squares slope of (t, y) samples (0 with fewer than two times)."""
    n = len(samples)
    if n < 2:
        return 0.0
    tm = sum(t for t, _ in samples) / n
    ym = sum(y for _, y in samples) / n
    stt = sum((t - tm) ** 2 for t, _ in samples)
    return 0.0 if stt == 0.0 else sum((t - tm) * (y - ym) for t, y in samples) / stt


class LeaderTrack:
    """The leader's state from its GLOBAL_POSITION_INT messages."""

    def __init__(self, window_s: float = ACCEL_WINDOW_S):
        self.window_s = window_s
        self.hist: deque = deque()        # (t_s, vn, ve, vd, unwrapped yaw)
        self.last = None

    def take(self, m) -> bool:
        """Take one GLOBAL_POSITION_INT; False (nothing changed) for a repeat of the last one's time."""
        t = m.time_boot_ms / 1000.0
        if self.hist and t == self.hist[-1][0]:
            return False                  # the same sample again (a duplicated datagram)
        if self.hist and t < self.hist[-1][0]:
            self.hist.clear()             # time went back (a reboot): start again
        yaw = self.hist[-1][4] if self.hist else 0.0
        if m.hdg != HDG_UNKNOWN:
            raw = math.radians(m.hdg / 100.0)
            yaw = raw if not self.hist else yaw + frames.wrap_pi(raw - yaw)
        v = (m.vx / 100.0, m.vy / 100.0, m.vz / 100.0)
        self.hist.append((t, *v, yaw))
        while self.hist[-1][0] - self.hist[0][0] > self.window_s + 1e-9:
            self.hist.popleft()
        self.last = m
        return True

    def global_position(self) -> tuple[float, float, float]:
        m = self.last
        return m.lat * 1e-7, m.lon * 1e-7, m.alt / 1000.0

    def velocity(self) -> tuple:
        return tuple(self.hist[-1][1:4])

    def yaw(self) -> float:
        return frames.wrap_pi(self.hist[-1][4])

    def accel(self) -> tuple:
        return tuple(slope([(h[0], h[k]) for h in self.hist]) for k in (1, 2, 3))

    def yaw_rate(self) -> float:
        return slope([(h[0], h[4]) for h in self.hist])


def offset_terms(offset, frame: str, yaw: float, yaw_rate: float):
    """(offset, its velocity, its acceleration) in NED for a leader at ``yaw`` turning at
    ``yaw_rate``: turned and spun for the ``leader`` frame, fixed for ``world``."""
    if frame == "world":
        return tuple(offset), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    c, s = math.cos(yaw), math.sin(yaw)
    n, e = c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]
    w = yaw_rate
    return (n, e, offset[2]), (-w * e, w * n, 0.0), (-w * w * n, -w * w * e, 0.0)


def setpoint_for(track: LeaderTrack, home, follower, target_system: int) -> Setpoint:
    """The setpoint of one follower (``follower``: offset_m, frame) about its ``home`` (lat, lon
    [deg], alt AMSL [m]), from the leader's track."""
    lat, lon, alt = track.global_position()
    p = frames.global_to_ned(lat, lon, alt, home)
    yaw, rate = track.yaw(), track.yaw_rate()
    o, ov, oa = offset_terms(follower.offset_m, follower.frame, yaw, rate)
    v, a = track.velocity(), track.accel()
    pos, vel, acc = ([x[i] + y[i] for i in range(3)] for x, y in ((p, o), (v, ov), (a, oa)))
    if pos[2] > -FLOOR_M:          # a backstop to the load's check: never a target near the ground
        pos[2], vel[2], acc[2] = -FLOOR_M, min(vel[2], 0.0), min(acc[2], 0.0)
    return Setpoint(target_system, int(track.last.time_boot_ms), tuple(pos), tuple(vel), tuple(acc), yaw, rate)


class Relay:
    """Messages in (``take``), setpoints out (a list), one leader and its followers.

    ``followers``: {system id: Follower}; ``say``: where the changes are said (the leader
    flying or not, a follower's home known). ``counts``: what was heard, sent and withheld."""

    def __init__(self, leader_sysid: int, followers: dict, say=print, envelope=None):
        """``envelope``: (horizontal speed, acceleration, vertical speed, acceleration) [m/s,
        m/s²] beyond which the leader is out of control (None: no such check; ``envelope_of``)."""
        self.leader_sysid, self.followers, self.say = leader_sysid, dict(followers), say
        self.envelope = envelope
        self.track = LeaderTrack()
        self.homes: dict[int, tuple] = {}
        self.armed_offboard = False
        self.forwarding = False
        self.withdrawn = False         # forwarding began and ended: not again in this flight
        self.error: str | None = None  # set by whoever runs the loop, if it died
        self.rate_acked = False
        self.counts = {"leader_positions": 0, "setpoints": 0, "withheld_not_flying": 0,
                       "withheld_no_home": 0, "homes": 0, "other": 0, "leader_repeats": 0}

    def take(self, msg) -> list[Setpoint]:
        kind, src = msg.get_type(), msg.get_srcSystem()
        if kind == "HOME_POSITION" and src in self.followers:
            home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude / 1000.0)
            if src not in self.homes:
                self.say(f"[relay] system {src}: home {home[0]:.7f}, {home[1]:.7f}, {home[2]:.3f} m")
            self.homes[src] = home
            self.counts["homes"] += 1
        elif src != self.leader_sysid:
            self.counts["other"] += 1
        elif kind == "HEARTBEAT":
            self.armed_offboard = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) and \
                (msg.custom_mode >> 16) & 0xFF == PX4_MAIN_OFFBOARD
        elif kind == "COMMAND_ACK" and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            self.rate_acked = msg.result == mavlink.MAV_RESULT_ACCEPTED
        elif kind == "GLOBAL_POSITION_INT":
            self.counts["leader_positions"] += 1
            if not self.track.take(msg):
                self.counts["leader_repeats"] += 1
                return []
            return self._forward(msg)
        return []

    def flying(self, msg) -> bool:
        """The leader is a path to follow: armed, in OFFBOARD, above AIRBORNE_M; to start, its
        climb or descent below START_VZ_MPS too (module docstring)."""
        up = self.armed_offboard and msg.relative_alt >= AIRBORNE_M * 1000.0
        return up and self.within_envelope() and (self.forwarding or abs(msg.vz) <= START_VZ_MPS * 100.0)

    def within_envelope(self) -> bool:
        if self.envelope is None:
            return True
        v, a = self.track.velocity(), self.track.accel()
        now = (math.hypot(v[0], v[1]), math.hypot(a[0], a[1]), abs(v[2]), abs(a[2]))
        return all(x <= lim for x, lim in zip(now, self.envelope))

    def _forward(self, msg) -> list[Setpoint]:
        flying = self.flying(msg) and not self.withdrawn
        if self.forwarding and not flying:
            # latched: a leader that stopped being a path (landed, a failsafe, beyond its
            # envelope) is not followed again in this flight; each follower holds (a second
            # first join from a hold under way was where followers were lost)
            self.withdrawn = True
        if flying != self.forwarding:
            self.forwarding = flying
            self.say(f"[relay] leader (system {self.leader_sysid}) at t={msg.time_boot_ms / 1000.0:.2f} s: "
                     + ("flying: forwarded to the followers" if flying else
                        "not flying its path (landed, landing, not in OFFBOARD or beyond its path's "
                        "speed or acceleration): nothing forwarded"))
        if not flying:
            self.counts["withheld_not_flying"] += 1
            return []
        out = []
        for sysid, f in self.followers.items():
            home = self.homes.get(sysid)
            if home is None:
                self.counts["withheld_no_home"] += 1
                continue
            out.append(setpoint_for(self.track, home, f, sysid))
        self.counts["setpoints"] += len(out)
        return out

    def rate_request(self):
        """(target system, the COMMAND_LONG's params) asking the leader's GLOBAL_POSITION_INT at
        LEADER_HZ, until it is acknowledged (None then)."""
        if self.rate_acked:
            return None
        return self.leader_sysid, (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 1e6 / LEADER_HZ, 0, 0, 0, 0, 0)


def envelope_of(trajectory, dt_s: float = 0.01):
    """Limits of a leader flying ``trajectory``: (horizontal speed, horizontal acceleration,
    vertical speed, vertical acceleration) = 1.2 × its path's largest + (0.5 m/s, 0.5 m/s²,
    0.6 m/s, 1.5 m/s²) (the vertical margins: a take-off's settling, 0.4 m/s and 1.1 m/s²
    measured); None without a path (the article's kind)."""
    if trajectory is None:
        return None
    n = max(2, int(trajectory.duration_s / dt_s) + 1)
    refs = [trajectory.at(k * dt_s) for k in range(n)]
    peak = [max(f(r) for r in refs) for f in (lambda r: math.hypot(*r.v_ned_mps[:2]), lambda r: math.hypot(*r.a_ned_mps2[:2]),
                                              lambda r: abs(r.v_ned_mps[2]), lambda r: abs(r.a_ned_mps2[2]))]
    return tuple(1.2 * p + m for p, m in zip(peak, (0.5, 0.5, 0.6, 1.5)))


# the type_mask: nothing ignored (position, velocity, acceleration, yaw and yaw rate all set)
TYPE_MASK = 0


def encode_setpoint(mav, sp: Setpoint):
    """The SET_POSITION_TARGET_LOCAL_NED of ``sp`` (MAV_FRAME_LOCAL_NED, target component 1)."""
    return mav.set_position_target_local_ned_encode(
        sp.time_boot_ms & 0xFFFFFFFF, sp.target_system, 1, mavlink.MAV_FRAME_LOCAL_NED, TYPE_MASK,
        *sp.p_ned_m, *sp.v_ned_mps, *sp.a_ned_mps2, sp.yaw_rad, sp.yaw_rate_radps)
