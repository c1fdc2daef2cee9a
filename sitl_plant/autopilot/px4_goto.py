"""A straight flight to a point, as PX4's auto modes fly a reposition (Hold at a new place,
MAV_CMD_DO_REPOSITION) and the Orbit task its approach: the setpoint moves along the line from
where the vehicle was to the target with a trapezoidal speed profile, and the position control
tracks it (position, velocity and acceleration feed-forward), then holds the target.

PX4 (v1.15, FlightTaskAuto with ``PositionSmoothing``) plans a jerk-limited trajectory at
MPC_XY_CRUISE (5 m/s; a reposition's ground speed, param1, when it is > 0), MPC_ACC_HOR
(3 m/s²), MPC_Z_V_AUTO_UP / _DN (3 / 1.5 m/s). Here the profile has the same speed and
acceleration limits but no jerk limit (a trapezoid): the vehicle starts and stops as sharply as
the position control lets it. Pure: time is passed in.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from flight_common.types import FlatReference

XY_CRUISE_MPS = 5.0       # MPC_XY_CRUISE
ACC_HOR_MPS2 = 3.0        # MPC_ACC_HOR
Z_V_AUTO_UP_MPS = 3.0     # MPC_Z_V_AUTO_UP
Z_V_AUTO_DN_MPS = 1.5     # MPC_Z_V_AUTO_DN


@dataclass(frozen=True)
class Speeds:
    """The limits of an auto-mode line [m/s, m/s²] (PX4's MPC_* names)."""
    xy_cruise_mps: float = XY_CRUISE_MPS
    acc_hor_mps2: float = ACC_HOR_MPS2
    z_up_mps: float = Z_V_AUTO_UP_MPS
    z_dn_mps: float = Z_V_AUTO_DN_MPS


def line_speed(delta, s: Speeds) -> float:
    """The speed along the line ``delta`` [m, NED] that keeps horizontal speed within the
    cruise speed and vertical within the climb / descent limit."""
    length = math.sqrt(sum(c * c for c in delta))
    if length == 0.0:
        return s.xy_cruise_mps
    hor = math.hypot(delta[0], delta[1]) / length
    ver = abs(delta[2]) / length
    vz_max = s.z_dn_mps if delta[2] > 0 else s.z_up_mps
    return min(s.xy_cruise_mps / hor if hor > 0 else math.inf, vz_max / ver if ver > 0 else math.inf)


class LineTask:
    """From ``start`` to ``target`` (NED [m]) beginning at ``t0_s``, facing ``yaw_rad``."""

    def __init__(self, start, target, t0_s: float, yaw_rad: float, speeds: Speeds = Speeds()):
        self.start, self.target, self.t0, self.yaw = tuple(start), tuple(target), t0_s, yaw_rad
        delta = [b - a for a, b in zip(self.start, self.target)]
        self.length = math.sqrt(sum(c * c for c in delta))
        self.unit = tuple(c / self.length for c in delta) if self.length > 0 else (0.0, 0.0, 0.0)
        self.v = line_speed(delta, speeds)
        self.a = speeds.acc_hor_mps2
        t_acc = self.v / self.a
        if self.a * t_acc * t_acc > self.length:        # never reaches v: a triangle
            t_acc = math.sqrt(self.length / self.a)
            self.v = self.a * t_acc
        self.t_acc = t_acc
        self.t_cruise = (self.length - self.a * t_acc * t_acc) / self.v if self.v > 0 else 0.0
        self.duration_s = 2.0 * t_acc + self.t_cruise

    def progress(self, t_s: float) -> tuple[float, float, float]:
        """Distance along the line [m], its speed and acceleration at ``t_s``."""
        t = min(max(t_s - self.t0, 0.0), self.duration_s)
        a, v, ta = self.a, self.v, self.t_acc
        if t < ta:
            return 0.5 * a * t * t, a * t, a
        d_acc = 0.5 * a * ta * ta
        if t < ta + self.t_cruise:
            return d_acc + v * (t - ta), v, 0.0
        if t >= self.duration_s:
            return self.length, 0.0, 0.0
        r = self.duration_s - t
        return self.length - 0.5 * a * r * r, a * r, -a

    def done(self, t_s: float) -> bool:
        return t_s - self.t0 >= self.duration_s

    def at(self, t_s: float) -> FlatReference:
        s, ds, dds = self.progress(t_s)
        u = self.unit
        p = self.target if s >= self.length else tuple(a + s * c for a, c in zip(self.start, u))
        return FlatReference(p, tuple(ds * c for c in u), tuple(dds * c for c in u), yaw_rad=self.yaw,
                             yaw_rate_radps=math.nan)


class BrakeTask:
    """A stop from the velocity the vehicle has, at MPC_ACC_HOR, to the braking point PX4's
    ``preproject_stop_point`` computes (p + v|v|/(2a), horizontally; the altitude held): what
    Hold flies when a pause or a geofence breach finds the vehicle moving."""

    def __init__(self, p_ned, v_ned, t0_s: float, yaw_rad: float, acc_hor_mps2: float = ACC_HOR_MPS2):
        self.start, self.t0, self.yaw, self.a = tuple(p_ned), t0_s, yaw_rad, acc_hor_mps2
        speed = math.hypot(v_ned[0], v_ned[1])
        self.speed = speed
        self.unit = (v_ned[0] / speed, v_ned[1] / speed) if speed > 0 else (0.0, 0.0)
        self.duration_s = speed / self.a
        d = speed * speed / (2 * self.a)
        self.target = (self.start[0] + d * self.unit[0], self.start[1] + d * self.unit[1], self.start[2])

    def done(self, t_s: float) -> bool:
        return t_s - self.t0 >= self.duration_s

    def at(self, t_s: float) -> FlatReference:
        t = min(max(t_s - self.t0, 0.0), self.duration_s)
        if t >= self.duration_s:
            return FlatReference(self.target, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw_rad=self.yaw,
                                 yaw_rate_radps=math.nan)
        s, ds = self.speed * t - 0.5 * self.a * t * t, self.speed - self.a * t
        u = self.unit
        p = (self.start[0] + s * u[0], self.start[1] + s * u[1], self.start[2])
        return FlatReference(p, (ds * u[0], ds * u[1], 0.0), (-self.a * u[0], -self.a * u[1], 0.0),
                             yaw_rad=self.yaw, yaw_rate_radps=math.nan)
