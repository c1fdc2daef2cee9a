"""The ArduPilot personality's loops: ArduCopter's attitude controller flying GUIDED attitude
targets, reduced to what this vehicle needs (docs/ardupilot.md says what is left out).

- Body rates (attitude ignored), as AC_AttitudeControl::input_rate_bf_roll_pitch_yaw with
  ATC_RATE_FF_ENAB = 1: the rate is shaped by the acceleration limits ATC_ACCEL_*_MAX, the
  attitude target is integrated from the shaped rate, and the rate loop's target is the
  shaped rate plus ATC_ANG_*_P times the attitude error (the sqrt controller's linear
  region); with the feed-forward off the target is integrated from the input and the rate
  feed-forward is zero.
- A quaternion: the target is the quaternion, the feed-forward the given body rates.
- Rate PID with ArduCopter's ATC_RAT_* gains (normalised torque × the vehicle's maximum, D on
  the measured rate, the integrator within ±IMAX).
- Thrust as thrust (GUID_OPTIONS bit 3): throttle × the angle boost of ATC_ANGLE_BOOST,
  1/clamp(cos(tilt), 0.1, 1) with the body's current lean (``_thrust_angle``, as
  thrust_vector_rotation_angles sets it), and the inverted-flight factor clamp(10 cos(tilt),
  0, 1) (AC_AttitudeControl_Multi::get_throttle_boosted); else a climb rate flown by a
  vertical velocity PI (PSC_VELZ_P) with the same boost.
- On the ground the attitude target follows the vehicle (ArduCopter relaxes its attitude
  controller while landed), so rates asked before lift-off do not wind up an attitude error.
- GUID_TIMEOUT: no target for that long, and the vehicle levels (identity attitude target,
  as ModeGuided's attitude_quat.initialise()), rates zero, climb rate zero, in GUIDED.
Armed in GUIDED on the ground before a take-off or a target, the rotors idle (ArduCopter's
ground idle). GUIDED's position, velocity and acceleration targets (``ardu_guided``) fly
ArduCopter's position controller (``ardu_guided_control``), then this attitude controller with
the throttle as thrust (``fly_target``). The other modes (hold, take-off, land, RTL, and
GUIDED before any target) fly the PX4 personality's position cascade.
"""
from __future__ import annotations

import math
from dataclasses import replace

from flight_common import frames
from flight_common.px4_loops import Px4Gains, RateController

from sitl_plant.autopilot.ardu_guided import timed_out
from sitl_plant.autopilot.ardu_guided_control import ArduPosControl
from sitl_plant.autopilot.ardupilot import ArduTarget
from sitl_plant.autopilot.commander import OFFBOARD
from sitl_plant.autopilot.onboard import OnboardLoops

LEVEL = ArduTarget(0.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, False)


def _rotvec_quat(v) -> tuple:
    """The rotation by the vector ``v`` [rad] as a quaternion (axis-angle)."""
    a = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if a < 1e-12:
        return (1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2])
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), v[0] * s, v[1] * s, v[2] * s)


class ArduAttitudeControl:
    def __init__(self, commander, vehicle):
        self.c = commander
        self.v = vehicle
        self.torque_max = vehicle.torque_max_nm
        self.pid = RateController(self._gains())
        self.target = (1.0, 0.0, 0.0, 0.0)
        self.ang_vel = (0.0, 0.0, 0.0)          # the shaped body-rate target [rad/s]
        self.z_int = 0.0

    def _gains(self) -> Px4Gains:
        a = self.c.ardu
        return replace(Px4Gains(), rate_p=a.rat_p, rate_i=a.rat_i, rate_d=a.rat_d, rate_int_lim=a.rat_imax)

    def follow(self, q) -> None:
        """Outside angle control the target follows the vehicle (a bumpless entry)."""
        self.target, self.ang_vel = q, (0.0, 0.0, 0.0)
        self.z_int = 0.0

    def run(self, t: ArduTarget, q, omega, v_ned, dt: float, landed: bool):
        """Thrust [N] and body torques FRD [N·m] for target ``t`` at attitude ``q``."""
        a = self.c.ardu
        self.pid.g = self._gains()
        if t.q_ned_frd is None:
            if a.rate_ff:
                self.ang_vel = tuple(min(max(r, w - m * dt), w + m * dt) if m > 0.0 else r
                                     for r, w, m in zip(t.rates_frd_radps, self.ang_vel, a.accel_max))
                step = self.ang_vel
            else:
                self.ang_vel, step = (0.0, 0.0, 0.0), t.rates_frd_radps
        else:
            self.target, self.ang_vel, step = frames.quat_normalize(t.q_ned_frd), t.rates_frd_radps, None
        qe = frames.quat_multiply(frames.quat_conjugate(q), self.target)
        sgn = 1.0 if qe[0] >= 0.0 else -1.0
        err = (2.0 * sgn * qe[1], 2.0 * sgn * qe[2], 2.0 * sgn * qe[3])
        ff = _rotate(qe, self.ang_vel)              # the target's rate in the body frame
        rate_sp = tuple(p * e + f for p, e, f in zip(a.ang_p, err, ff))
        if step is not None:                        # the target moves on by the shaped rate
            self.target = frames.quat_normalize(frames.quat_multiply(
                self.target, _rotvec_quat(tuple(w * dt for w in step))))
        u = self.pid.update(rate_sp, omega, dt, landed=landed)
        torque = frames.denormalize_torque(u, self.torque_max)
        return self._thrust(t, q, v_ned, dt), torque, rate_sp

    def _thrust(self, t: ArduTarget, q, v_ned, dt: float) -> float:
        a, v = self.c.ardu, self.v
        cos_tilt = frames.quat_to_rotmat(q)[2][2]      # the body's lean (_thrust_angle)
        boost = 1.0 / min(max(cos_tilt, 0.1), 1.0) if a.angle_boost else 1.0
        inverted = min(max(10.0 * cos_tilt, 0.0), 1.0) if a.angle_boost else 1.0
        if t.use_thrust:
            throttle = t.value * inverted * boost
            return min(max(throttle, 0.0), 1.0) * v.thrust_max_n
        err = t.value - (-v_ned[2])                  # climb rate error [m/s, up]
        self.z_int = min(max(self.z_int + a.velz_i * err * dt, -v.gravity_mps2), v.gravity_mps2)
        acc = a.velz_p * err + self.z_int
        thrust = v.mass_kg * (v.gravity_mps2 + acc) * inverted * boost
        return min(max(thrust, 0.0), v.thrust_max_n)


def _rotate(q, w) -> tuple:
    """The vector ``w`` of q's frame in the frame q rotates from: R(q)·w."""
    r = frames.quat_to_rotmat(q)
    return tuple(r[i][0] * w[0] + r[i][1] * w[1] + r[i][2] * w[2] for i in range(3))


class ArduOnboard(OnboardLoops):
    def __init__(self, plant, gains: Px4Gains, commander):
        super().__init__(plant, gains, commander)
        self.att = ArduAttitudeControl(commander, plant.vehicle)
        self.pos = ArduPosControl(plant.vehicle.hover_thrust_fraction)
        self._session = commander.guided_sessions
        self.guided_ref = self.guided_out = None      # the target flown, and what the cascade made of it

    def fly_target(self) -> None:
        """GUIDED's position/velocity/acceleration target through AC_PosControl, then the
        attitude controller with the throttle as thrust (boosted); after GUID_TIMEOUT without
        a new target its velocity and acceleration are zeroed (brake and hold)."""
        c, p = self.commander, self.plant
        ref = c.guided_target
        if p.t - c.guided_target_t > c.ardu.guid_timeout_s:
            ref = timed_out(ref)
        self.fly_ref(ref)

    def fly_ref(self, ref) -> None:
        """``ref`` (a FlatReference, NaN = not set) through AC_PosControl and the attitude
        controller: GUIDED's target, or what AUTO flies (``ardu_auto``)."""
        c, p = self.commander, self.plant
        self._sync()
        s = p.true_state()
        if c.guided_sessions != self._session:
            self._session = c.guided_sessions
            self.pos.reset(s)
        out = self.pos.update(c.ardu, s, ref, p.dt)
        t = ArduTarget(p.t, out.q_ned_frd, (0.0, 0.0, out.yaw_rate_radps), out.throttle, True)
        thrust, torque, rates = self.att.run(t, s.q_ned_frd, s.omega_frd_radps, s.v_ned_mps, p.dt, p.landed)
        p.command_wrench(thrust, torque)
        self.applied_thrust, self.applied_rates, self.applied_q = thrust, rates, self.att.target
        self._mixed = None
        self.guided_ref, self.guided_out = ref, out

    def control(self, setpoint) -> None:
        c, p = self.commander, self.plant
        if c.flies_target:
            self.fly_target()
            return
        auto = c.auto_setpoint() if hasattr(c, "auto_setpoint") else None
        if auto is not None:                 # AUTO's mission (ardu_auto)
            self.fly_ref(auto)
            return
        self.guided_ref = self.guided_out = None
        if c.armed and c.offboard and isinstance(setpoint, ArduTarget):
            self._sync()
            if c.setpoint_rx_t is not None and p.t - c.setpoint_rx_t > c.ardu.guid_timeout_s:
                setpoint = LEVEL
            s = p.true_state()
            if p.landed:          # on the ground the target stays with the vehicle (relaxed)
                self.att.follow(s.q_ned_frd)
            thrust, torque, rates = self.att.run(setpoint, s.q_ned_frd, s.omega_frd_radps, s.v_ned_mps,
                                                 p.dt, p.landed)
            if p.landed and thrust < p.vehicle.mass_kg * p.vehicle.gravity_mps2 and not setpoint.use_thrust:
                torque = (0.0, 0.0, 0.0)        # on the ground, no climb asked: spin, do not tip
            p.command_wrench(thrust, torque)
            self.applied_thrust, self.applied_rates = thrust, rates
            self.applied_q = self.att.target
            self._mixed = None
            return
        self.att.follow(p.true_state().q_ned_frd)
        if c.armed and c.mode == OFFBOARD and p.landed and not c.airborne_since_arm:
            p.command_rotors([p.vehicle.motor_thrust_min_n] * 4)    # GUIDED on the ground: idle
            self.applied_thrust, self.applied_rates = 0.0, (0.0, 0.0, 0.0)
            return
        if self.gains.land_speed_mps != c.ardu.land_speed_mps:
            self.set_gains(replace(self.gains, land_speed_mps=c.ardu.land_speed_mps))
        super().control(None if isinstance(setpoint, ArduTarget) else setpoint)
