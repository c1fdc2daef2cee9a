"""ArduCopter's position controller (AC_PosControl) as it flies GUIDED targets, reduced to what
this vehicle needs: pure math, the caller owns the clock and passes dt.

Read from ArduPilot's ``libraries/AC_AttitudeControl/AC_PosControl.cpp`` (the stored copy of
the 4.x controller: AC_P_1D/AC_PID_Basic/AC_PID_2D, the jerk-limited shaping of
``input_pos_xyz``) and ``libraries/AP_Math/control.cpp`` (``sqrt_controller``). Copter's
defaults, from that file's ``#else // default gains for Copter`` block: PSC_POSXY_P 1.0,
PSC_VELXY_P 2.0 / _I 1.0 / _D 0.5 / _IMAX 1000 cm/s² (D on a 5 Hz filtered error),
PSC_POSZ_P 1.0, PSC_VELZ_P 5.0 (I 0), PSC_ACCZ_P 0.5 / _I 1.0 / _IMAX 800 (‰ throttle) with
its 20 Hz input filter (the 0.3 of ACCZ_P in the same file is Plane's); WPNAV_SPEED 1000 cm/s,
WPNAV_ACCEL 250 cm/s², WPNAV_ACCEL_Z 100 cm/s², WPNAV_SPEED_UP/DN, ANGLE_MAX 30°.

The cascade, per step:
1. velocity demand: position error through ``sqrt_controller`` (P, limited by the axis'
   acceleration: linear within a/P², a square root beyond), limited to WPNAV_SPEED
   horizontally and WPNAV_SPEED_UP / _DN vertically, plus the target's velocity; a velocity
   target alone is the demand; an acceleration target alone has no velocity feedback;
2. shaping: the demand moves towards that at most WPNAV_ACCEL (horizontal) and WPNAV_ACCEL_Z
   (vertical) per second, the slope fed forward as acceleration (AC_PosControl's kinematic
   shaping, without its jerk limit);
3. horizontal acceleration: PSC_VELXY PID on the velocity error plus the feed-forward and the
   target's acceleration, limited to g·tan(ANGLE_MAX), turned into roll and pitch about the
   current heading (``accel_to_lean_angles``);
4. vertical: PSC_VELZ_P on the climb-rate error plus the feed-forwards, then PSC_ACCZ PI on
   the acceleration error (cm/s² → ‰ throttle, as AC_PosControl::update_z_controller) about
   the hover throttle (MOT_THST_HOVER: this vehicle's hover thrust, where ArduCopter's hover
   learning settles); the measured acceleration is the velocity's finite difference filtered
   at 20 Hz (the SITL's perfect estimate);
5. yaw: a yaw target is the heading target slewed towards it at the yaw rate sent with it, else
   at AUTO_YAW_SLEW_RATE (60°/s, ArduCopter's fixed-yaw slew), the slew fed forward; a yaw rate
   alone is integrated into the heading target and fed forward; neither: the heading held (ArduCopter's WP_YAW_BEHAVIOR 0; its default 2 turns
   the nose along the path, not done here).
The output (attitude, throttle 0..1, yaw-rate feed-forward) goes to ArduCopter's attitude
controller (``ardu_loops``), which adds the angle boost to the throttle.
Left out, beside the jerk limit: the position target integrated from a velocity target
(ArduCopter also holds the position a velocity command leads to; here the velocity loop's
integrator alone holds a velocity), terrain following, and the motors' limit flags.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from flight_common import frames
from flight_common.types import FlatReference

GRAVITY = 9.80665                 # ArduPilot's GRAVITY_MSS
VELXY_D_HZ = 5.0                  # PSC_VELXY_FLTD
ACCZ_HZ = 20.0                    # PSC_ACCZ_FLTE
AUTO_YAW_SLEW_RADPS = math.radians(60.0)   # ArduCopter's AUTO_YAW_SLEW_RATE (autoyaw.cpp) [60 deg/s]


@dataclass(frozen=True)
class GuidedOutput:
    q_ned_frd: tuple
    throttle: float               # 0..1 of the maximum thrust, before the angle boost
    yaw_rate_radps: float         # the heading's feed-forward
    vel_sp: tuple                 # the shaped velocity demand [NED, m/s]
    acc_sp: tuple                 # the acceleration asked [NED, m/s²]


def sqrt_controller(error: float, p: float, limit: float, dt: float) -> float:
    """ArduPilot's sqrt_controller: P within limit/p² of the target, beyond it the speed from
    which ``limit`` stops at the target; never more than the error in one step."""
    if limit <= 0.0:
        rate = error * p
    elif p == 0.0:
        rate = math.copysign(math.sqrt(2.0 * limit * abs(error)), error)
    else:
        linear = limit / (p * p)
        if abs(error) > linear:
            rate = math.copysign(math.sqrt(2.0 * limit * (abs(error) - linear / 2.0)), error)
        else:
            rate = error * p
    if dt > 0.0:
        rate = min(max(rate, -abs(error) / dt), abs(error) / dt)
    return rate


def _lp(prev: float, value: float, hz: float, dt: float) -> float:
    alpha = dt / (dt + 1.0 / (2.0 * math.pi * hz))
    return prev + alpha * (value - prev)


def _fin(x: float) -> bool:
    return math.isfinite(x)


class ArduPosControl:
    """``update(settings, state, target, dt)`` → GuidedOutput; ``reset(state)`` starts afresh
    (a new GUIDED target session): the shaped demand at the vehicle's velocity, integrators 0."""

    def __init__(self, hover_throttle: float):
        self.hover = hover_throttle
        self.reset(None)

    def reset(self, state) -> None:
        v = state.v_ned_mps if state is not None else (0.0, 0.0, 0.0)
        self.vel_demand = list(v)
        self.int_xy = [0.0, 0.0]
        self.d_xy = [0.0, 0.0]
        self.err_prev: list | None = None
        self.v_prev: tuple | None = None
        self.acc_z = 0.0
        self.int_thr = 0.0
        self.yaw_sp = frames.quat_to_euler(state.q_ned_frd)[2] if state is not None else 0.0

    def _demand(self, a, p, v, ref: FlatReference, dt: float) -> list:
        """Step 1: the unshaped velocity demand (NED); NaN on an axis group with no feedback."""
        out = [math.nan, math.nan, math.nan]
        if _fin(ref.p_ned_m[0]):
            e = (ref.p_ned_m[0] - p[0], ref.p_ned_m[1] - p[1])
            n = math.hypot(*e)
            s = min(sqrt_controller(n, a.posxy_p, a.wpnav_accel_mps2, dt), a.wpnav_speed_mps)
            out[0:2] = [c / n * s if n > 0.0 else 0.0 for c in e]
        if _fin(ref.p_ned_m[2]):
            vz = sqrt_controller(ref.p_ned_m[2] - p[2], a.posz_p, a.wpnav_accel_z_mps2, dt)
            out[2] = min(max(vz, -a.speed_up_mps), a.speed_dn_mps)
        for i in range(3):
            if _fin(ref.v_ned_mps[i]):
                out[i] = (out[i] if _fin(out[i]) else 0.0) + ref.v_ned_mps[i]
        return out

    def _shape(self, a, want: list, v, dt: float) -> list:
        """Step 2: the demand moved towards ``want`` within the acceleration limits; returns
        the feed-forward acceleration (NaN-free); an axis without a demand follows ``v``."""
        old = list(self.vel_demand)
        if _fin(want[0]):
            dx, dy = want[0] - old[0], want[1] - old[1]
            n, lim = math.hypot(dx, dy), a.wpnav_accel_mps2 * dt
            k = min(1.0, lim / n) if n > 0.0 else 0.0
            self.vel_demand[0:2] = [old[0] + k * dx, old[1] + k * dy]
        else:
            self.vel_demand[0:2] = [v[0], v[1]]
        if _fin(want[2]):
            lim = a.wpnav_accel_z_mps2 * dt
            self.vel_demand[2] = old[2] + min(max(want[2] - old[2], -lim), lim)
        else:
            self.vel_demand[2] = v[2]
        return [(self.vel_demand[i] - old[i]) / dt if _fin(want[i]) else 0.0 for i in range(3)]

    def _accel_xy(self, a, v, ff: list, ref: FlatReference, feedback: bool, dt: float) -> list:
        """Step 3: PSC_VELXY PID + feed-forwards, limited by ANGLE_MAX."""
        acc = [ff[0], ff[1]]
        if feedback:
            err = [self.vel_demand[0] - v[0], self.vel_demand[1] - v[1]]
            prev = self.err_prev if self.err_prev is not None else err
            self.d_xy = [_lp(d, (e - q) / dt, VELXY_D_HZ, dt) for d, e, q in zip(self.d_xy, err, prev)]
            self.err_prev = err
            self.int_xy = [i + a.velxy_i * e * dt for i, e in zip(self.int_xy, err)]
            n = math.hypot(*self.int_xy)
            if n > a.velxy_imax_mps2:
                self.int_xy = [i / n * a.velxy_imax_mps2 for i in self.int_xy]
            acc = [acc[i] + a.velxy_p * err[i] + self.int_xy[i] + a.velxy_d * self.d_xy[i] for i in range(2)]
        if _fin(ref.a_ned_mps2[0]):
            acc = [acc[0] + ref.a_ned_mps2[0], acc[1] + ref.a_ned_mps2[1]]
        lim = GRAVITY * math.tan(a.angle_max_rad)
        n = math.hypot(*acc)
        return [c / n * lim for c in acc] if n > lim else acc

    def _throttle(self, a, v, ff_z: float, ref: FlatReference, feedback: bool, dt: float):
        """Step 4: PSC_VELZ_P, then PSC_ACCZ PI about the hover throttle; (throttle, az [NED])."""
        az = ff_z + (a.velz_p * (self.vel_demand[2] - v[2]) if feedback else 0.0)
        if _fin(ref.a_ned_mps2[2]):
            az += ref.a_ned_mps2[2]
        if self.v_prev is not None:
            self.acc_z = _lp(self.acc_z, (v[2] - self.v_prev[2]) / dt, ACCZ_HZ, dt)
        self.v_prev = tuple(v)
        err_cmss = 100.0 * (self.acc_z - az)           # up-positive: (−az) − (−acc_z)
        self.int_thr = min(max(self.int_thr + 0.001 * a.accz_i * err_cmss * dt, -a.accz_imax), a.accz_imax)
        thr = self.hover + 0.001 * a.accz_p * err_cmss + self.int_thr
        return min(max(thr, 0.0), 1.0), az

    def _yaw(self, ref: FlatReference, yaw_now: float, dt: float) -> float:
        """Step 5: the heading target, and its rate's feed-forward."""
        if _fin(ref.yaw_rad):                # slewed at the yaw rate given, else AUTO_YAW_SLEW_RATE
            rate = abs(ref.yaw_rate_radps) if _fin(ref.yaw_rate_radps) and ref.yaw_rate_radps != 0.0 \
                else AUTO_YAW_SLEW_RADPS
            step = min(max(frames.wrap_pi(ref.yaw_rad - self.yaw_sp), -rate * dt), rate * dt)
            self.yaw_sp = frames.wrap_pi(self.yaw_sp + step)
            return step / dt
        if _fin(ref.yaw_rate_radps):
            self.yaw_sp = frames.wrap_pi(self.yaw_sp + ref.yaw_rate_radps * dt)
            return ref.yaw_rate_radps
        return 0.0

    def update(self, a, state, ref: FlatReference, dt: float) -> GuidedOutput:
        """One step for ``ref`` (NaN: not set) from the vehicle's ``state`` with the settings
        ``a`` (``ardupilot.ArduSettings``)."""
        p, v = state.p_ned_m, state.v_ned_mps
        yaw_now = frames.quat_to_euler(state.q_ned_frd)[2]
        want = self._demand(a, p, v, ref, dt)
        ff = self._shape(a, want, v, dt)
        acc = self._accel_xy(a, v, ff, ref, _fin(want[0]), dt)
        thr, az = self._throttle(a, v, ff[2], ref, _fin(want[2]), dt)
        rate = self._yaw(ref, yaw_now, dt)
        c, s = math.cos(yaw_now), math.sin(yaw_now)
        fwd, right = acc[0] * c + acc[1] * s, -acc[0] * s + acc[1] * c
        pitch = math.atan(-fwd / GRAVITY)
        roll = math.atan(right * math.cos(pitch) / GRAVITY)
        q = frames.euler_to_quat(roll, pitch, self.yaw_sp)
        return GuidedOutput(q, thr, rate, tuple(self.vel_demand), (acc[0], acc[1], az))
