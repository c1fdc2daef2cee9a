"""``BatchGvac``'s control step compiled with numba, when numba is installed (optional).

One loop over the vehicles and the four channels, each the scalar code of
``QuadrotorController.update`` and ``Channel.update`` with plain floats (the gains of
``gains.py``, the fuzzy basis of ``adaptive.py``, the command filter's step), in the same
order of operations; the math functions are libm's, as in the scalar engine; the fuzzy
basis squares as d·d (Python's ``d ** 2`` is libm's ``pow``: an ulp apart now and then, as in
the numpy path outside exact mode).
Inputs and outputs are the arrays ``BatchGvac`` holds. tests/test_batch.py checks this path
against the scalar engine as it checks the numpy one.
"""
from __future__ import annotations

import math

import numpy as np

try:
    import numba
except ImportError:
    numba = None

PI = math.pi
TWO_PI = 2.0 * math.pi


def _gain(kind, rho, k0, p1, p2, gmax, log_lam, lam, Pi):
    if p1 == 0.0:
        return min(k0, gmax)
    a = abs(rho)
    if kind == 0:
        b = a
    elif kind == 1:
        b = math.tanh(a)
    elif kind == 2:
        e = a * log_lam
        b = math.inf if e > 700.0 else math.expm1(e)
    elif kind == 3:
        b = math.log1p(a) / log_lam
    elif kind == 4:
        b = 1.0 / (1.0 + lam ** (-a)) - 0.5
    else:
        b = a / (Pi * (Pi + a))
    g = k0 + p1 * b ** p2
    return g if g < gmax else gmax


def _ss(a, delta):
    d = math.sqrt(a * a + delta * delta)
    return a / d if d > 0.0 else 0.0


# per channel, the columns of ``chp``: l1, l2, c, r, theta_max, eps_max, alpha_limit, omega_n,
# saturation_compensation, 1/width², k (drift), u_min, u_max
CHP = ("l1", "l2", "c", "r", "theta_max", "eps_max", "alpha_limit", "omega", "sat_comp", "inv_w2", "k",
       "u_min", "u_max")


def _step(dt, q, w, p_z, v_z, xd, xd_dot, delta, gains, fz_c, fz_n, chp, vpar, mats, state, out, euler):
    """Vehicle-major arrays (index [i, channel, …]): each vehicle's numbers sit together.
    gains (N, 4, 4, 8): per channel, per gain (v1, ζ1, v2, ζ2): type, k0, p1, p2, gmax,
    log λ, λ, Π; vpar (N, 5): cos(max tilt), mass, 1/Jx, 1/Jy, 1/Jz; mats (N, 4, 6): the
    command filter's ZOH step; state (N, 4, 6): q1, q2, ζ1, ζ2, Θ̂, ε̂ (updated in place);
    out (N, 4, 9): z1, v1, v2, ζ1, ζ2, α, u, u_sat, saturated."""
    n = q.shape[0]
    x1 = np.empty(4)
    x2 = np.empty(4)
    bb = np.empty(4)
    ev = np.empty(fz_c.shape[2])
    for i in range(n):
        qw, qx, qy, qz = q[i, 0], q[i, 1], q[i, 2], q[i, 3]
        roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
        s = 2.0 * (qw * qy - qz * qx)
        if s > 1.0:
            s = 1.0
        elif s < -1.0:
            s = -1.0
        pitch = math.asin(s)
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        euler[i, 0], euler[i, 1] = roll, pitch
        pr, qr, rr = w[i, 0], w[i, 1], w[i, 2]
        sphi, cphi = math.sin(roll), math.cos(roll)
        cth = math.cos(pitch)
        tth = math.sin(pitch) / cth
        x1[0], x1[1], x1[2], x1[3] = -p_z[i], roll, pitch, yaw
        x2[0] = -v_z[i]
        x2[1] = pr + (qr * sphi + rr * cphi) * tth
        x2[2] = qr * cphi - rr * sphi
        x2[3] = (qr * sphi + rr * cphi) / cth
        cc = max(math.cos(roll) * math.cos(pitch), vpar[i, 0])
        bb[0] = cc / vpar[i, 1]
        bb[1], bb[2], bb[3] = vpar[i, 2], vpar[i, 3], vpar[i, 4]
        dl = delta[i]
        for c in range(4):
            g = gains[i, c]
            h = chp[i, c]
            st = state[i, c]
            b = bb[c]
            z1 = x1[c] - xd[c]
            if c == 3:
                a_ = np.fmod(z1 + PI, TWO_PI)     # fmod is exact: any implementation agrees
                if a_ <= 0.0:
                    a_ += TWO_PI
                z1 = a_ - PI
            ze1, ze2 = st[2], st[3]
            v1 = z1 - ze1
            s_z1 = _ss(ze1, dl)
            alpha = (-_gain(g[0, 0], v1, g[0, 1], g[0, 2], g[0, 3], g[0, 4], g[0, 5], g[0, 6], g[0, 7]) * v1
                     - 0.5 * _gain(g[1, 0], ze1, g[1, 1], g[1, 2], g[1, 3], g[1, 4], g[1, 5], g[1, 6], g[1, 7]) * v1
                     - h[0] * s_z1 + xd_dot[c])
            x_c, x_c_dot = st[0], h[7] * st[1]
            z2 = x2[c] - x_c
            v2 = z2 - ze2
            s_z2 = _ss(ze2, dl)
            # FuzzyBasis.norm2(x1, x2)
            m = math.inf
            nf = fz_n[i, c]
            for j in range(nf):
                d1, d2 = x1[c] - fz_c[i, c, j], x2[c] - fz_c[i, c, j]
                e = (d1 * d1 + d2 * d2) * h[9]     # d·d, as the numpy fast path
                ev[j] = e
                if e < m:
                    m = e
            tot = 0.0
            sq = 0.0
            for j in range(nf):
                sj = math.exp(m - ev[j])
                tot += sj
                sq += sj * sj
            s2 = sq / (tot * tot)
            d_th = math.sqrt(v2 * v2 * s2 + dl * dl)
            d_eps = math.sqrt(v2 * v2 + dl * dl)
            th_term = v2 * s2 / d_th if d_th > 0.0 else 0.0
            eps_term = v2 / d_eps if d_eps > 0.0 else 0.0
            th, ep = st[4], st[5]
            nu = (-_gain(g[2, 0], v2, g[2, 1], g[2, 2], g[2, 3], g[2, 4], g[2, 5], g[2, 6], g[2, 7]) * v2
                  - 0.5 * _gain(g[3, 0], ze2, g[3, 1], g[3, 2], g[3, 3], g[3, 4], g[3, 5], g[3, 6], g[3, 7]) * v2
                  - z1 - h[1] * s_z2 - th * th_term - ep * eps_term - h[10] + x_c_dot)
            u = nu / b
            umin, umax = h[11], h[12]
            u_sat = umax if u > umax else (umin if u < umin else u)
            if not math.isfinite(u):
                u_sat = min(max(0.0, umin), umax)
            saturated = u_sat != u
            if dt > 0.0:
                lim = h[6]
                a = lim if alpha > lim else (-lim if alpha < -lim else alpha)
                mm = mats[i, c]
                qq1, qq2 = st[0], st[1]
                st[0] = mm[0] * qq1 + mm[1] * qq2 + mm[2] * a
                st[1] = mm[3] * qq1 + mm[4] * qq2 + mm[5] * a
                sat_term = b * (u_sat - u) if (saturated and h[8] != 0.0) else 0.0
                if not math.isfinite(sat_term):
                    sat_term = 0.0
                st[2] = ze1 + dt * (-h[0] * s_z1 + ze2 + (x_c - alpha))
                st[3] = ze2 + dt * (-h[1] * s_z2 - ze1 + sat_term)
                if not saturated:
                    th_n = th + dt * h[2] * (v2 * th_term - th * dl)
                    ep_n = ep + dt * h[3] * (v2 * eps_term - ep * dl)
                    st[4] = min(max(th_n, 0.0), h[4])
                    st[5] = min(max(ep_n, 0.0), h[5])
            o = out[i, c]
            o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7] = z1, v1, v2, ze1, ze2, alpha, u, u_sat
            o[8] = 1.0 if saturated else 0.0


if numba is not None:
    _gain = numba.njit(cache=True)(_gain)
    _ss = numba.njit(cache=True)(_ss)
    gvac_kernel = numba.njit(cache=True)(_step)
else:
    gvac_kernel = None
