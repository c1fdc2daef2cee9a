"""The RK4 step and the mixer of ``BatchPlant`` compiled with numba, when numba is installed
(optional): each a loop over the vehicles (numba's parallel ``prange``; serial inside
``flight_common.kernels.serial_kernels()``), each vehicle the scalar code (``dynamics.rk4`` and
``rates``, ``Mixer.mix``) with plain floats, in the numpy step's order of operations; numba
compiles without fast-math (no reassociation, no fused multiply-add), so the result is the numpy
step's to the last bit (tests/test_batch.py checks both), only faster: the numpy step is bound
by one pass over memory per operation.

Why a twin and not a call to ``dynamics.rates``: numba could compile that plain-arithmetic
function (``numba.extending.register_jitable``), but the kernels are cached on disk
(``cache=True``: a campaign's every worker would otherwise compile them again), and numba's
cache is keyed on this file alone: an edit to a function of another file that a cached kernel
calls is not seen, and the stale compiled physics would run. So the formulas are written out
here once more, and tests/test_batch.py keeps them equal to the numpy step bit for bit.
``_rk4_kernel`` mixes each vehicle's motor states and loops over the four stages; ``_rates``
(inlined by numba, called with tuples of floats) is one stage's derivative, the formulas of
``dynamics.rates``.
"""
from __future__ import annotations

import numpy as np

from flight_common.kernels import compiled, nan_max, nan_min
from flight_common.vehicle import PITCH_SIGN, ROLL_SIGN, YAW_SIGN

if (ROLL_SIGN, PITCH_SIGN, YAW_SIGN) != ((-1.0, 1.0, 1.0, -1.0), (1.0, -1.0, 1.0, -1.0), (1.0, 1.0, -1.0, -1.0)):
    raise ImportError("sitl_plant.physics.batch_jit writes PX4 quad-x's rotor signs out in _rk4_kernel: "
                      "port the new layout")

_nmax, _nmin = nan_max, nan_min      # compiled (inlined) below where numba is installed

try:
    import numba
    prange = numba.prange
except ImportError:          # the numpy step is used
    numba = None
    prange = range


def _rk4_kernel(x, motors, cmd, h, fe, te, wind, eff, e_half, e_full, m_inv, g, jx, jy, jz, jzy, jxz, jyx,
                a, kappa, ndl, dq, da, xn, fm):
    """wind (3, N) [m/s]: the drag is that of v − w; eff (4, N): rotor i's thrust and drag torque
    × eff (ones and zeros: the arithmetic of no wind and whole rotors, to the bit)."""
    n = x.shape[1]
    for i in prange(n):
        par = (wind[0, i], wind[1, i], wind[2, i], fe[0, i], fe[1, i], fe[2, i], te[0, i], te[1, i], te[2, i],
               m_inv[i], g[i], jx[i], jy[i], jz[i], jzy[i], jxz[i], jyx[i], a[i], kappa[i],
               ndl[0, i], ndl[1, i], ndl[2, i], dq[0, i], dq[1, i], dq[2, i], da[0, i], da[1, i], da[2, i])
        e0, e1, e2, e3 = eff[0, i], eff[1, i], eff[2, i], eff[3, i]
        k = np.empty((4, 13))    # this vehicle's stage derivatives
        c0, c1, c2, c3 = cmd[0, i], cmd[1, i], cmd[2, i], cmd[3, i]
        m0, m1, m2, m3 = motors[0, i], motors[1, i], motors[2, i], motors[3, i]
        eh, ef = e_half[i], e_full[i]
        hm0, hm1, hm2, hm3 = c0 + (m0 - c0) * eh, c1 + (m1 - c1) * eh, c2 + (m2 - c2) * eh, c3 + (m3 - c3) * eh
        f0, f1, f2, f3 = c0 + (m0 - c0) * ef, c1 + (m1 - c1) * ef, c2 + (m2 - c2) * ef, c3 + (m3 - c3) * ef
        fm[0, i], fm[1, i], fm[2, i], fm[3, i] = f0, f1, f2, f3
        for s in range(4):
            if s == 0:
                t = (m0 * e0, m1 * e1, m2 * e2, m3 * e3)
                y = (x[3, i], x[4, i], x[5, i], x[6, i], x[7, i], x[8, i], x[9, i], x[10, i], x[11, i], x[12, i])
            else:
                t = (f0 * e0, f1 * e1, f2 * e2, f3 * e3) if s == 3 else (hm0 * e0, hm1 * e1, hm2 * e2, hm3 * e3)
                hs = h if s == 3 else 0.5 * h
                y = (x[3, i] + hs * k[s - 1, 3], x[4, i] + hs * k[s - 1, 4], x[5, i] + hs * k[s - 1, 5],
                     x[6, i] + hs * k[s - 1, 6], x[7, i] + hs * k[s - 1, 7], x[8, i] + hs * k[s - 1, 8],
                     x[9, i] + hs * k[s - 1, 9], x[10, i] + hs * k[s - 1, 10], x[11, i] + hs * k[s - 1, 11],
                     x[12, i] + hs * k[s - 1, 12])
            d = _rates(y, t, par)
            for j in range(13):
                k[s, j] = d[j]
        h6 = h / 6.0
        for j in range(13):
            xn[j, i] = x[j, i] + h6 * (k[0, j] + 2.0 * (k[1, j] + k[2, j]) + k[3, j])
        nq = np.sqrt(xn[6, i] * xn[6, i] + xn[7, i] * xn[7, i] + xn[8, i] * xn[8, i] + xn[9, i] * xn[9, i])
        for j in range(6, 10):
            xn[j, i] /= nq


def _rates(y, t, par):
    """``dynamics.rates`` of one vehicle: y = (v_ned, q, ω) at the stage, t its four rotor
    thrusts, par its parameters (``_rk4_kernel``'s tuple) → the 13 state derivatives."""
    vn, ve, vd, qw, qx, qy, qz, p, q, r = y
    t1, t2, t3, t4 = t
    (wn, we, wd, fen, fee, fed, tex, tey, tez, m_inv, g, jx, jy, jz, jzy, jxz, jyx, a, kappa,
     nx, ny, nz, dqx, dqy, dqz, dax, day, daz) = par
    thrust = t1 + t2 + t3 + t4
    xx, yy, zz = qx * qx, qy * qy, qz * qz
    xy, xz, yz = qx * qy, qx * qz, qy * qz
    wx, wy, wz = qw * qx, qw * qy, qw * qz
    r00, r01, r02 = 1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)
    r10, r11, r12 = 2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)
    r20, r21, r22 = 2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)
    an, ae, ad = vn - wn, ve - we, vd - wd
    ub = r00 * an + r10 * ae + r20 * ad
    vb = r01 * an + r11 * ae + r21 * ad
    wb = r02 * an + r12 * ae + r22 * ad
    fx = nx * ub - dqx * abs(ub) * ub
    fy = ny * vb - dqy * abs(vb) * vb
    fz = nz * wb - dqz * abs(wb) * wb - thrust
    return (vn, ve, vd,
            (r00 * fx + r01 * fy + r02 * fz + fen) * m_inv,
            (r10 * fx + r11 * fy + r12 * fz + fee) * m_inv,
            (r20 * fx + r21 * fy + r22 * fz + fed) * m_inv + g,
            0.5 * (-qx * p - qy * q - qz * r), 0.5 * (qw * p + qy * r - qz * q),
            0.5 * (qw * q - qx * r + qz * p), 0.5 * (qw * r + qx * q - qy * p),
            (a * (-t1 + t2 + t3 - t4) + tex - dax * p - jzy * q * r) / jx,
            (a * (t1 - t2 + t3 - t4) + tey - day * q - jxz * p * r) / jy,
            (kappa * (t1 + t2 - t3 - t4) + tez - daz * r - jyx * p * q) / jz)


def _mix_kernel(thrust, tx, ty, tz, four_a, four_kappa, lo_v, hi_v, roll_sign, pitch_sign, yaw_sign,
                out, saturated):
    """``batch.mix`` per vehicle, in its order of operations (rotor thrusts into ``out``)."""
    n = thrust.shape[0]
    for i in prange(n):
        lo, hi = lo_v[i], hi_v[i]
        rx, ry, yz = tx[i] / four_a[i], ty[i] / four_a[i], tz[i] / four_kappa[i]
        rp = np.empty(4)
        for j in range(4):
            rp[j] = rx * roll_sign[j] + ry * pitch_sign[j]
        mx, mn = rp[0], rp[0]
        for j in range(1, 4):
            mx, mn = _nmax(mx, rp[j]), _nmin(mn, rp[j])
        span = mx - mn
        rng = hi - lo
        over = span > rng
        if over:
            k = rng / span
            for j in range(4):
                rp[j] = rp[j] * k
            mx, mn = rp[0], rp[0]
            for j in range(1, 4):
                mx, mn = _nmax(mx, rp[j]), _nmin(mn, rp[j])
        sat = over
        base = thrust[i] / 4.0
        base_lo, base_hi = lo - mn, hi - mx
        if base < base_lo:
            base, sat = base_lo, True
        elif base > base_hi:
            base, sat = base_hi, True
        k_yaw = 1.0
        for j in range(4):
            y = yz * yaw_sign[j]
            t = base + rp[j]
            if y > 0.0 and t + y > hi:
                k_yaw = _nmin(k_yaw, (hi - t) / y)
            elif y < 0.0 and t + y < lo:
                k_yaw = _nmin(k_yaw, (lo - t) / y)
        k_yaw = _nmax(k_yaw, 0.0)
        if k_yaw < 1.0:
            sat = True
        for j in range(4):
            out[j, i] = _nmin(_nmax(base + rp[j] + k_yaw * (yz * yaw_sign[j]), lo), hi)
        saturated[i] = sat


if numba is not None:
    _nmax, _nmin = numba.njit(inline="always")(nan_max), numba.njit(inline="always")(nan_min)
    _rates = numba.njit(inline="always")(_rates)
    rk4_kernel, mix_kernel = compiled(numba, _rk4_kernel), compiled(numba, _mix_kernel)
else:
    rk4_kernel = mix_kernel = None
