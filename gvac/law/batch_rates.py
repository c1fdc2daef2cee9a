"""The rates output of ``BatchGvac`` (``QuadrotorController._rate_setpoint`` for N vehicles):
the body-rate setpoint with its lead, and the lead's low-pass states, which live on the batch
controller (``ctrl``: ``alpha_limit``, ``lead``, ``corner``, ``corner2``, ``_lead_lp``,
``_lead_lp2``)."""
from __future__ import annotations

import numpy as np


def rate_setpoint(ctrl, roll, pitch, alpha, x_c_dot, dt):
    """``QuadrotorController._rate_setpoint``: clip(W⁻¹α + T·HP₂(HP(ω̇_α))) per body axis."""
    lim = ctrl.alpha_limit[1:]
    a = np.minimum(np.maximum(alpha, -lim), lim)
    sphi, cphi, sth, cth = np.sin(roll), np.cos(roll), np.sin(pitch), np.cos(pitch)
    body = np.stack((a[0] - sth * a[2], cphi * a[1] + sphi * cth * a[2],
                     -sphi * a[1] + cphi * cth * a[2]))
    lead, c1, c2, xd, (dphi, dth, dpsi) = ctrl.lead[1:], ctrl.corner[1:], ctrl.corner2[1:], x_c_dot, a
    # frames.euler_motion_to_body in its order: W⁻¹ẋ_c, then + (dW⁻¹/dt)α
    acc = (xd[0] - sth * xd[2], cphi * xd[1] + sphi * cth * xd[2], -sphi * xd[1] + cphi * cth * xd[2])
    d0 = -cth * dth * dpsi
    d1 = -sphi * dphi * dth + (cphi * cth * dphi - sphi * sth * dth) * dpsi
    d2 = -cphi * dphi * dth + (-sphi * cth * dphi - cphi * sth * dth) * dpsi
    dw = np.stack((acc[0] + d0, acc[1] + d1, acc[2] + d2))
    if dt > 0.0:                                   # dw: frames.euler_motion_to_body's
        ctrl._lead_lp += np.where(c1 > 0.0, -np.expm1(-c1 * dt), 0.0) * (dw - ctrl._lead_lp)
        ctrl._lead_lp2 += np.where(c2 > 0.0, -np.expm1(-c2 * dt), 0.0) * ((dw - ctrl._lead_lp) - ctrl._lead_lp2)
    return np.minimum(np.maximum(body + lead * ((dw - ctrl._lead_lp) - ctrl._lead_lp2), -lim), lim)
