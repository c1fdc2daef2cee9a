"""``predictor.DelayPredictor`` (torque path) for N vehicles that share one horizon.

The commands of every vehicle of the group are sent at the same sample times and take
effect at the same times (the group shares its latency), so the schedule of the scalar
predictor is one deque of times with (4, N) commands; the delivered wrench ``w`` is (4, N).
Same formulas in the same order as the scalar ``DelayPredictor``; the motor-lag factors
1 − e^(−h/τ) come from ``math.exp`` per distinct τ, as the scalar computes them.
"""
from __future__ import annotations

import math
from collections import deque
from typing import Sequence

import numpy as np

from .params import VehicleModel


class BatchDelayPredictor:
    def __init__(self, models: Sequence[VehicleModel], step_s: float = 0.001, max_horizon_s: float = 0.1):
        self.n = n = len(models)
        self.step_s, self.max_horizon_s = step_s, max_horizon_s
        self.tau = np.array([getattr(m, "motor_time_constant_s", 0.0) for m in models])
        self._taus = [(float(t), self.tau == t) for t in np.unique(self.tau)]
        self.mass = np.array([m.mass_kg for m in models])
        self.g = np.array([m.gravity_mps2 for m in models])
        j = np.array([m.inertia_kgm2 for m in models]).T
        self.jx, self.jy, self.jz = j
        self.jzy, self.jxz, self.jyx = self.jz - self.jy, self.jx - self.jz, self.jy - self.jx
        self.schedule: deque = deque()
        self.current: np.ndarray | None = None
        self.w = np.zeros((4, n))
        self.t: float | None = None

    def record(self, t_apply: float, thrust_n, torque_frd_nm) -> None:
        u = np.vstack((thrust_n, torque_frd_nm))
        while self.schedule and self.schedule[-1][0] >= t_apply:
            self.schedule.pop()
        self.schedule.append((t_apply, u))

    def _gain(self, h: float) -> np.ndarray:
        out = np.empty(self.n)
        for tau, idx in self._taus:
            out[idx] = 1.0 if tau <= 0.0 else 1.0 - math.exp(-h / tau)
        return out

    def _target(self, u):
        return self.w.copy() if u is None else u

    def _lag(self, target, h: float) -> None:
        if h <= 0.0:
            return
        a = self._gain(h)
        self.w = self.w + a * (target - self.w)

    def _advance_to(self, t: float) -> None:
        if self.t is None:
            self.t = min(t, self.schedule[0][0]) if self.schedule else t
        while self.schedule and self.schedule[0][0] <= t:
            t_apply, u = self.schedule.popleft()
            self._lag(self._target(self.current), t_apply - self.t)
            self.t, self.current = max(self.t, t_apply), u
        self._lag(self._target(self.current), t - self.t)
        self.t = max(self.t, t)

    def horizon(self, horizon_s: float) -> float:
        """``DelayPredictor.horizon``: ``horizon_s`` within [0, max_horizon_s]."""
        return min(max(horizon_s, 0.0), self.max_horizon_s)

    def predict(self, time_s: float, p, v, q, w, horizon_s: float):
        """(stamp, p, v, q, omega): the measured state carried ``horizon_s`` ahead (capped)."""
        self._advance_to(time_s)
        h_total = self.horizon(horizon_s)
        if h_total <= 0.0:
            return time_s, p, v, q, w
        n = max(1, math.ceil(h_total / self.step_s - 1e-9))
        h = h_total / n
        a_lag = self._gain(h)
        c_mean = np.where(self.tau <= 0.0, 0.0, self.tau / h * a_lag)
        px, py, pz = p
        vx, vy, vz = v
        qw, qx, qy, qz = q
        pr, qr, rr = w
        wd = self.w.copy()
        sched = list(self.schedule)
        u, k = self.current, 0
        t = time_s
        for _ in range(n):
            while k < len(sched) and sched[k][0] <= t + 1e-12:
                u = sched[k][1]
                k += 1
            tgt = wd.copy() if u is None else u
            T, tx, ty, tz = tgt - c_mean * (tgt - wd)
            wd = wd + a_lag * (tgt - wd)
            dp = (tx - self.jzy * qr * rr) / self.jx
            dq = (ty - self.jxz * pr * rr) / self.jy
            dr = (tz - self.jyx * pr * qr) / self.jz
            pr, qr, rr = pr + h * dp, qr + h * dq, rr + h * dr
            dw = -0.5 * (qx * pr + qy * qr + qz * rr)
            dx = 0.5 * (qw * pr + qy * rr - qz * qr)
            dy = 0.5 * (qw * qr + qz * pr - qx * rr)
            dz = 0.5 * (qw * rr + qx * qr - qy * pr)
            qw, qx, qy, qz = qw + h * dw, qx + h * dx, qy + h * dy, qz + h * dz
            nq = np.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            qw, qx, qy, qz = qw / nq, qx / nq, qy / nq, qz / nq
            a = T / self.mass
            ax = -a * 2.0 * (qx * qz + qw * qy)
            ay = -a * 2.0 * (qy * qz - qw * qx)
            az = self.g - a * (1.0 - 2.0 * (qx * qx + qy * qy))
            px, py, pz = px + h * (vx + 0.5 * h * ax), py + h * (vy + 0.5 * h * ay), pz + h * (vz + 0.5 * h * az)
            vx, vy, vz = vx + h * ax, vy + h * ay, vz + h * az
            ground = (pz >= 0.0) & (vz > 0.0)
            pz, vz = np.where(ground, 0.0, pz), np.where(ground, 0.0, vz)
            t += h
        return (time_s + h_total, np.stack((px, py, pz)), np.stack((vx, vy, vz)),
                np.stack((qw, qx, qy, qz)), np.stack((pr, qr, rr)))
