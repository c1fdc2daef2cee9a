"""PX4's Orbit flight task (MAV_CMD_DO_ORBIT) as setpoints for the position control, pure:
position and time are passed in.

Read in PX4-Autopilot's src/modules/flight_mode_manager/tasks/Orbit/FlightTaskOrbit.cpp and
.hpp (stored copies of the v1.13–v1.15 line: ``applyCommandParameters``, ``_sanitizeParams``,
``_generate_circle_approach_setpoints``, ``_generate_circle_setpoints``,
``_generate_circle_yaw_setpoints``) and flight_task_orbit_params.yaml:
- param1 radius [m]: |r| clamped to [1, MC_ORBIT_RAD_MAX = 1000], its sign the direction
  (> 0 clockwise seen from above); param2 the speed [m/s] (NaN: keep), clamped to ±10 m/s;
  v² ≥ a_max·r (a_max = 2 m/s²) → the speed is cut to √(a_max·r) ("small radius + low
  velocity is better for safety"); param3 the yaw behaviour (ORBIT_YAW_BEHAVIOUR; 5 UNCHANGED
  keeps it); param5/6 the centre (NaN: where the vehicle is when the orbit starts); param7 the
  altitude AMSL (NaN: the current altitude);
- on the circle (within 2 m of the radius, _horizontal_acceptance_radius) it circles:
  velocity = v along the tangent + (r − |d|) towards the circle, acceleration −d̂ v²/r, position
  NaN horizontally, the altitude held; away from it, the approach flies a line to the
  circle's nearest point at MPC_XY_CRUISE (``px4_goto.LineTask``) and then circles;
- yaw: 0 front to the centre (yaw rate feed-forward v/r), 1 the heading when the orbit was
  commanded, 2 uncontrolled (the yaw held as it is), 3 front tangent to the circle, 4 RC
  (none here: as 1); the yaw setpoint slews at MPC_YAWRAUTO_MAX (45 °/s);
- ORBIT_EXECUTION_STATUS: radius signed by the direction, frame MAV_FRAME_GLOBAL, the centre's
  lat/lon and its altitude AMSL (``status``), sent while the orbit is flown.
"""
from __future__ import annotations

import math

from flight_common import frames
from flight_common.types import FlatReference

from sitl_plant.autopilot.px4_goto import LineTask, Speeds

RADIUS_MIN_M = 1.0
RADIUS_MAX_M = 1000.0          # MC_ORBIT_RAD_MAX
VELOCITY_MAX_MPS = 10.0
ACCEL_MAX_MPS2 = 2.0
ON_CIRCLE_M = 2.0              # _horizontal_acceptance_radius
YAWRATE_MAX_RADPS = math.radians(45.0)     # MPC_YAWRAUTO_MAX
FRONT_TO_CENTER, HOLD_INITIAL, UNCONTROLLED, FRONT_TANGENT, RC_CONTROLLED, UNCHANGED = range(6)
NAN = math.nan


def sanitize(radius_m: float, velocity_mps: float) -> tuple[float, float]:
    """PX4's _sanitizeParams: the radius clamped, then the speed, then cut to the
    centripetal limit."""
    r = min(max(abs(radius_m), RADIUS_MIN_M), RADIUS_MAX_M)
    v = min(max(velocity_mps, -VELOCITY_MAX_MPS), VELOCITY_MAX_MPS)
    if v * v >= ACCEL_MAX_MPS2 * r:
        v = math.copysign(math.sqrt(ACCEL_MAX_MPS2 * r), v)
    return r, v


class OrbitTask:
    """An orbit about ``center`` (north, east [m]) at ``down_m``; ``velocity_mps`` > 0 clockwise."""

    def __init__(self, center, down_m: float, radius_m: float, velocity_mps: float, yaw_behaviour: int,
                 p_ned, yaw_rad: float, t_s: float, speeds: Speeds = Speeds()):
        self.center, self.down = (float(center[0]), float(center[1])), float(down_m)
        self.r, self.v = sanitize(radius_m, velocity_mps)
        self.yaw_behaviour = yaw_behaviour
        self.initial_heading = yaw_rad
        self.speeds = speeds
        self._yaw_sp = yaw_rad
        self._t = t_s
        self.approach: LineTask | None = None
        if not self.on_circle(p_ned):
            self.approach = self._approach_line(p_ned, yaw_rad, t_s)

    def on_circle(self, p_ned) -> bool:
        d = math.hypot(p_ned[0] - self.center[0], p_ned[1] - self.center[1])
        return abs(d - self.r) < ON_CIRCLE_M

    def _approach_line(self, p_ned, yaw_rad: float, t_s: float) -> LineTask:
        dn, de = p_ned[0] - self.center[0], p_ned[1] - self.center[1]
        d = math.hypot(dn, de)
        un, ue = (dn / d, de / d) if d > 1e-6 else (1.0, 0.0)
        target = (self.center[0] + un * self.r, self.center[1] + ue * self.r, self.down)
        return LineTask(p_ned, target, t_s, yaw_rad, self.speeds)

    def setpoint(self, p_ned, yaw_rad: float, t_s: float) -> FlatReference:
        """What the position control flies now (vehicle at ``p_ned``, facing ``yaw_rad``)."""
        dt, self._t = max(t_s - self._t, 0.0), t_s
        if self.approach is not None:
            if not self.approach.done(t_s):
                return self.approach.at(t_s)
            self.approach = None
        dn, de = p_ned[0] - self.center[0], p_ned[1] - self.center[1]
        d = math.hypot(dn, de)
        un, ue = (dn / d, de / d) if d > 1e-6 else (1.0, 0.0)
        v, r = self.v, self.r
        vel = (-ue * v + (r - d) * un, un * v + (r - d) * ue, 0.0)
        acc = (-un * v * v / r, -ue * v * v / r, 0.0)
        yaw, rate = self._yaw(un, ue, yaw_rad)
        if math.isfinite(yaw):
            yaw = self._slew(yaw, dt)
        return FlatReference((NAN, NAN, self.down), vel, acc, yaw_rad=yaw, yaw_rate_radps=rate)

    def _yaw(self, un: float, ue: float, yaw_rad: float) -> tuple[float, float]:
        b, v, r = self.yaw_behaviour, self.v, self.r
        if b in (HOLD_INITIAL, RC_CONTROLLED):
            return self.initial_heading, NAN
        if b == UNCONTROLLED:
            return NAN, NAN
        if b == FRONT_TANGENT:
            s = math.copysign(1.0, v)
            return math.atan2(s * un, -s * ue), v / r
        return math.atan2(-ue, -un), v / r         # FRONT_TO_CENTER (the default)

    def _slew(self, yaw: float, dt: float) -> float:
        step = YAWRATE_MAX_RADPS * dt
        err = frames.wrap_pi(yaw - self._yaw_sp)
        self._yaw_sp = frames.wrap_pi(self._yaw_sp + max(-step, min(step, err)))
        return self._yaw_sp

    def status(self, home) -> tuple[float, int, int, float]:
        """ORBIT_EXECUTION_STATUS's radius [m, signed], lat, lon [1e-7 deg], altitude AMSL [m]."""
        lat, lon, alt = frames.ned_to_global((self.center[0], self.center[1], self.down), home)
        return math.copysign(self.r, self.v), int(round(lat * 1e7)), int(round(lon * 1e7)), alt
