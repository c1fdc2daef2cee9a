"""PX4's PID cascade of ``baselines.PidController`` (torque output) for N vehicles (numpy).

Same formulas in the same order as ``PidController.update``,
``px4_loops.attitude_rate_setpoint`` and ``px4_loops.RateController.update``; the
reference's quaternion and body-rate feed-forward are shared by the batch and computed by
the scalar functions themselves.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from flight_common import frames

from .baselines import PidParams
from .batch import BatchCommand, BatchStatus, quat_to_euler, wrap_pi
from .controller import Reference
from .params import VehicleModel
from .stepclock import StepClock


def _clip(v, lo, hi):
    return np.where(v < lo, lo, np.where(v > hi, hi, v))


class BatchPid:
    def __init__(self, params: Sequence[PidParams], models: Sequence[VehicleModel]):
        params, models = list(params), list(models)
        self.n = len(params)
        p0 = params[0]
        for p in params:
            if p.dt_max_s != p0.dt_max_s:
                raise ValueError("a batch shares one step clock: dt_max_s must agree")
        self.ff = np.array([p.rate_feedforward for p in params])

        def a(get):
            return np.array([get(p) for p in params], dtype=float)
        self.z_p = a(lambda p: p.gains.z_p)
        self.z_vel_p, self.z_vel_i = a(lambda p: p.gains.z_vel_p), a(lambda p: p.gains.z_vel_i)
        self.z_vel_d, self.z_vel_max = a(lambda p: p.z_vel_d), a(lambda p: p.z_vel_max_mps)
        self.z_int_lim = a(lambda p: p.z_int_lim_mps2)
        self.att_p2 = np.stack([2.0 * a(lambda p: p.gains.roll_p), 2.0 * a(lambda p: p.gains.pitch_p),
                                2.0 * a(lambda p: p.gains.yaw_p)])
        self.rate_max = a(lambda p: p.gains.rate_max_radps).T
        self.rate_p, self.rate_i = a(lambda p: p.gains.rate_p).T, a(lambda p: p.gains.rate_i).T
        self.rate_d, self.rate_int_lim = a(lambda p: p.gains.rate_d).T, a(lambda p: p.gains.rate_int_lim).T
        self.cos_min = a(lambda p: math.cos(p.max_tilt_rad))
        self.mass = np.array([m.mass_kg for m in models])
        self.grav = np.array([m.gravity_mps2 for m in models])
        self.t_min = np.array([m.thrust_min_n for m in models])
        self.t_max = np.array([m.thrust_max_n for m in models])
        self.tq_max = np.array([m.torque_max_nm for m in models]).T
        self.dt_max_s = p0.dt_max_s
        self.reset()

    def reset(self) -> None:
        self.z_int = np.zeros(self.n)
        self.prev_vz_err = None
        self.integral = np.zeros((3, self.n))
        self.prev_rate = None
        self.clock = StepClock(self.dt_max_s)

    def update(self, stamp_s: float, p, v, q, w, ref: Reference, rates_out: bool = False):
        t, dt = self.clock.tick(stamp_s)
        roll, pitch, yaw = quat_to_euler(q)
        alt, alt_rate = -p[2], -v[2]
        e_z = alt - ref.altitude_m
        vz_sp = _clip(ref.altitude_rate_mps - self.z_p * e_z, -self.z_vel_max, self.z_vel_max)
        ev = vz_sp - alt_rate
        if self.prev_vz_err is None or dt == 0.0:
            dev = np.zeros(self.n)
        else:
            dev = (ev - self.prev_vz_err) / dt
        self.prev_vz_err = ev
        acc = self.z_vel_p * ev + self.z_int + self.z_vel_d * dev
        cc = np.maximum(np.cos(roll) * np.cos(pitch), self.cos_min)
        thrust = self.mass * (self.grav + acc) / cc
        thrust_sat = _clip(thrust, self.t_min, self.t_max)
        if dt > 0.0:
            zi = _clip(self.z_int + self.z_vel_i * ev * dt, -self.z_int_lim, self.z_int_lim)
            self.z_int = np.where(thrust_sat == thrust, zi, self.z_int)
        # attitude_rate_setpoint(gains, q, q_sp): quaternion P, shortest rotation
        sw, sx, sy, sz = frames.euler_to_quat(*ref.euler_rad)
        aw, ax, ay, az = q[0], -q[1], -q[2], -q[3]
        qe1 = aw * sx + ax * sw + ay * sz - az * sy
        qe2 = aw * sy - ax * sz + ay * sw + az * sx
        qe3 = aw * sz + ax * sy - ay * sx + az * sw
        qe0 = aw * sw - ax * sx - ay * sy - az * sz
        s = np.where(qe0 >= 0.0, 1.0, -1.0)
        lim = self.rate_max
        r = np.stack((self.att_p2[0] * s * qe1, self.att_p2[1] * s * qe2, self.att_p2[2] * s * qe3))
        rates_sp = _clip(r, -lim, lim)
        if self.ff.any():
            ff = np.array(frames.euler_rates_to_body(ref.euler_rad[0], ref.euler_rad[1],
                                                     ref.euler_rate_radps))[:, None]
            rates_sp = np.where(self.ff, _clip(rates_sp + ff, -lim, lim), rates_sp)
        # RateController.update (landed = False)
        prev = self.prev_rate if self.prev_rate is not None else w
        e = rates_sp - w
        d = (w - prev) / dt if dt > 0.0 else np.zeros_like(w)
        u = self.rate_p * e + self.integral - self.rate_d * d
        sat = np.minimum(np.maximum(u, -1.0), 1.0)
        if dt > 0.0:
            ok = (sat == u) | ((u > 1.0) != (e > 0.0))
            li = self.rate_int_lim
            self.integral = np.where(ok, np.minimum(np.maximum(self.integral + self.rate_i * e * dt, -li), li),
                                     self.integral)
        self.prev_rate = w.copy()
        torque = sat * self.tq_max
        errs = np.stack((e_z, roll - ref.euler_rad[0], pitch - ref.euler_rad[1], wrap_pi(yaw - ref.euler_rad[2])))
        u_all = np.vstack((thrust_sat, torque))
        saturated = np.vstack((thrust_sat != thrust, np.abs(torque) >= (1.0 - 1e-12) * self.tq_max))
        z = np.zeros((4, self.n))
        st = BatchStatus(t, np.zeros(self.n), errs, z, z, z, z, z, z, z, u_all, u_all, saturated)
        return BatchCommand(thrust_sat, torque, rates_sp), st
