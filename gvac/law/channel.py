"""One channel of the gain-varying adaptive command-filtered backstepping law (SPEC §2)."""
from __future__ import annotations

import math
from typing import NamedTuple

from flight_common.frames import wrap_pi

from .adaptive import FuzzyBasis, smooth_sign
from .filter import CommandFilter
from .gains import FunctionGain
from .params import ChannelParams


class ChannelStatus(NamedTuple):
    """Per-step internals of one channel, for logs (units of the channel: m or rad)."""
    z1: float          # x1 − x_d
    z2: float          # x2 − x_c
    v1: float          # z1 − ζ1
    v2: float          # z2 − ζ2
    zeta1: float
    zeta2: float
    alpha: float       # virtual control (x2 units)
    x_c: float         # command-filter output
    theta_hat: float
    eps_hat: float
    s_norm2: float     # ‖S(X)‖²
    u: float           # control before saturation
    u_sat: float       # control after saturation
    saturated: bool


class Channel:
    """ẋ1 = x2, ẋ2 = b·u + k + f + d, controlled by SPEC §2.

    ``update`` computes u from the states at the start of the step, then integrates the
    controller's own states over dt: the command filter exactly (ZOH), ζ1, ζ2, Θ̂ and ε̂ by
    forward Euler. Θ̂ and ε̂ are projected onto [0, bound] and frozen while u saturates; with
    ``saturation_compensation`` the excess b·(u_sat − u) enters ζ̇2, so the compensated error
    v2 does not see what the actuator could not deliver.
    """

    def __init__(self, p: ChannelParams, wrap: bool = False):
        self.p = p
        self.wrap = wrap
        self.g_v1 = FunctionGain(p.gain_v1)
        self.g_zeta1 = FunctionGain(p.gain_zeta1)
        self.g_v2 = FunctionGain(p.gain_v2)
        self.g_zeta2 = FunctionGain(p.gain_zeta2)
        self.filter = CommandFilter(p.omega_n, p.eta, p.alpha_limit)
        self.fuzzy = FuzzyBasis(p.fuzzy)
        self.reset()

    def reset(self) -> None:
        self.filter.reset()
        self.zeta1 = 0.0
        self.zeta2 = 0.0
        self.theta_hat = 0.0
        self.eps_hat = 0.0

    def update(self, x1: float, x2: float, xd: float, xd_dot: float, b: float, k: float,
               delta: float, dt: float, u_min: float, u_max: float) -> ChannelStatus:
        p = self.p
        z1 = x1 - xd
        if self.wrap:
            z1 = wrap_pi(z1)
        zeta1, zeta2 = self.zeta1, self.zeta2
        v1 = z1 - zeta1
        s_z1 = smooth_sign(zeta1, delta)
        alpha = -self.g_v1(v1) * v1 - 0.5 * self.g_zeta1(zeta1) * v1 - p.l1 * s_z1 + xd_dot
        filt = self.filter
        x_c, x_c_dot = filt.q1, filt.omega * filt.q2
        z2 = x2 - x_c
        v2 = z2 - zeta2
        s_z2 = smooth_sign(zeta2, delta)
        s2 = self.fuzzy.norm2(x1, x2)
        d_th = math.sqrt(v2 * v2 * s2 + delta * delta)
        d_eps = math.sqrt(v2 * v2 + delta * delta)
        th_term = v2 * s2 / d_th if d_th > 0.0 else 0.0
        eps_term = v2 / d_eps if d_eps > 0.0 else 0.0
        nu = (-self.g_v2(v2) * v2 - 0.5 * self.g_zeta2(zeta2) * v2 - z1 - p.l2 * s_z2
              - self.theta_hat * th_term - self.eps_hat * eps_term - k + x_c_dot)
        u = nu / b
        u_sat = u_max if u > u_max else (u_min if u < u_min else u)
        if not math.isfinite(u):
            u_sat = min(max(0.0, u_min), u_max)
        saturated = u_sat != u
        # integrate the controller's states over dt
        if dt > 0.0:
            filt.step(alpha, dt)
            sat_term = b * (u_sat - u) if (saturated and p.saturation_compensation) else 0.0
            if not math.isfinite(sat_term):
                sat_term = 0.0
            self.zeta1 = zeta1 + dt * (-p.l1 * s_z1 + zeta2 + (x_c - alpha))
            self.zeta2 = zeta2 + dt * (-p.l2 * s_z2 - zeta1 + sat_term)
            if not saturated:
                th = self.theta_hat + dt * p.c * (v2 * th_term - self.theta_hat * delta)
                ep = self.eps_hat + dt * p.r * (v2 * eps_term - self.eps_hat * delta)
                self.theta_hat = min(max(th, 0.0), p.theta_max)
                self.eps_hat = min(max(ep, 0.0), p.eps_max)
        return ChannelStatus(z1, z2, v1, v2, zeta1, zeta2, alpha, x_c, self.theta_hat,
                             self.eps_hat, s2, u, u_sat, saturated)
