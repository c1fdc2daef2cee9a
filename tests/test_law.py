"""Command filter, compensation signals, smooth sign, fuzzy basis, δ(t)."""
import math

import numpy as np
import pytest

from gvac.law.channel import Channel
from gvac.law.adaptive import FuzzyBasis, delta_schedule, smooth_sign
from gvac.law.filter import CommandFilter
from gvac.law.params import ChannelParams, DeltaParams, FuzzyParams, GainParams

DT = 1e-3


def step_response(omega, eta, alpha=1.0, t_end=None):
    f = CommandFilter(omega, eta)
    n = int((t_end or 20.0 / (eta * omega)) / DT)
    out = []
    for _ in range(n):
        f.step(alpha, DT)
        out.append((f.x_c, f.x_c_dot))
    return np.array(out)


@pytest.mark.parametrize("omega", (5.0, 40.0, 100.0))
def test_filter_step_response_settles_to_alpha_without_overshoot_when_critically_damped(omega):
    y = step_response(omega, 1.0, alpha=0.8)
    assert y[-1, 0] == pytest.approx(0.8, abs=1e-6)
    assert y[:, 0].max() <= 0.8 + 1e-9           # η = 1: no overshoot
    assert abs(y[-1, 1]) < 1e-5                  # ẋ_c → 0


@pytest.mark.parametrize("eta", (0.3, 0.5, 0.7))
def test_filter_overshoot_matches_the_damping(eta):
    omega = 20.0
    y = step_response(omega, eta, t_end=10.0)
    overshoot = y[:, 0].max() - 1.0
    assert overshoot == pytest.approx(math.exp(-math.pi * eta / math.sqrt(1.0 - eta ** 2)), rel=1e-3)
    assert y[-1, 0] == pytest.approx(1.0, abs=1e-6)


def test_filter_exact_discretisation_matches_the_analytic_step_response():
    omega, t = 30.0, 0.1
    f = CommandFilter(omega, 1.0)
    for _ in range(int(round(t / 0.004))):
        f.step(1.0, 0.004)
    # critically damped: x_c(t) = 1 − (1 + ωt) e^(−ωt)
    assert f.x_c == pytest.approx(1.0 - (1.0 + omega * t) * math.exp(-omega * t), abs=1e-12)


def test_filter_input_is_magnitude_limited():
    f = CommandFilter(50.0, 1.0, limit=2.0)
    for _ in range(2000):
        f.step(10.0, DT)
    assert f.x_c == pytest.approx(2.0, abs=1e-6)


def test_compensation_signals_decay_once_the_filter_has_settled():
    """α constant, filter settled: ζ̇ has no drive left and ζ decays to about zero."""
    p = ChannelParams(l1=0.5, l2=0.5, omega_n=40.0)
    ch = Channel(p)
    ch.filter.reset(0.3)        # settled at α
    ch.zeta1, ch.zeta2 = 0.2, -0.1
    # a state for which α = 0.3 exactly: zero error, reference rate 0.3 + l1·s_δ(ζ1) terms;
    # drive the channel with x1 = x_d + ζ1 so that v1 = 0 and α = ẋ_d − l1 s_δ(ζ1)
    delta = 0.01
    for _ in range(20000):
        s1 = smooth_sign(ch.zeta1, delta)
        xd_dot = 0.3 + p.l1 * s1
        ch.update(ch.zeta1, 0.3, 0.0, xd_dot, 1.0, 0.0, delta, DT, -1e9, 1e9)
    assert abs(ch.zeta1) < 2e-3 and abs(ch.zeta2) < 2e-3


def test_smooth_sign_is_bounded_odd_and_tends_to_sign():
    a = np.linspace(-5, 5, 1001)
    for d in (1e-6, 0.01, 1.0):
        s = np.array([smooth_sign(x, d) for x in a])
        assert np.all(np.abs(s) <= 1.0)
        assert np.allclose(s, -s[::-1])
    assert smooth_sign(0.0, 0.0) == 0.0
    assert smooth_sign(1e-3, 1e-9) == pytest.approx(1.0, abs=1e-9)
    assert smooth_sign(3.0, 4.0) == pytest.approx(0.6)


def test_fuzzy_norm_known_values():
    one = FuzzyBasis(FuzzyParams(centers=(0.0,), width=1.0))
    assert one.norm2(3.0, -2.0) == pytest.approx(1.0)          # a single rule: S = 1
    two = FuzzyBasis(FuzzyParams(centers=(-1.0, 1.0), width=1.0))
    assert two.norm2(0.0, 0.0) == pytest.approx(0.5)           # midway: S = (½, ½)
    five = FuzzyBasis(FuzzyParams())
    for x in ((0.0, 0.0), (0.3, -2.0), (50.0, 50.0), (-1e3, 1e3)):
        v = five.norm2(*x)
        assert 1.0 / 5.0 - 1e-12 <= v <= 1.0 + 1e-12 and math.isfinite(v)


def test_delta_schedule():
    p = DeltaParams(delta0=2.0, beta=0.5, delta_min=0.1)
    assert delta_schedule(p, 0.0) == 2.0
    assert delta_schedule(p, 2.0) == pytest.approx(2.0 * math.exp(-1.0))
    assert delta_schedule(p, 100.0) == 0.1
    assert delta_schedule(DeltaParams(delta0=1.0, beta=1.0, delta_min=0.0), 50.0) == pytest.approx(math.exp(-50))


M_KG, G_MPS2 = 1.79, 9.8


def fly_channel_model(delta_min: float, t_end: float = 20.0, dt: float = 1e-4):
    """SPEC §1 altitude channel (b = 1/m, k = −g, f = d = 0) under the SPEC §2 law, from
    0 to x_d = 0.7 m. Returns per-step (t, V, drive, ∫δ, z1) and the last status."""
    gain = GainParams(type="I", p1=1.0, p2=2.0, k0=2.0)
    p = ChannelParams(gain_v1=gain, gain_zeta1=gain, gain_v2=gain, gain_zeta2=gain,
                      l1=0.5, l2=0.5, omega_n=40.0, c=0.5, r=0.5, theta_max=math.inf,
                      eps_max=math.inf, saturation_compensation=False)
    dp = DeltaParams(delta0=1.0, beta=0.5, delta_min=delta_min)
    ch = Channel(p)
    x1, x2, xd = 0.0, 0.0, 0.7
    drive = int_delta = 0.0
    rows = []
    for k in range(int(round(t_end / dt))):
        delta = delta_schedule(dp, k * dt)
        s = ch.update(x1, x2, xd, 0.0, 1.0 / M_KG, -G_MPS2, delta, dt, -1e9, 1e9)
        V = 0.5 * (s.v1 ** 2 + s.v2 ** 2 + s.zeta1 ** 2 + s.zeta2 ** 2) \
            + s.theta_hat ** 2 / (2 * p.c) + s.eps_hat ** 2 / (2 * p.r)
        rows.append((k * dt, V, drive, int_delta, s.z1))
        drive += dt * max(0.0, s.zeta1 * (s.x_c - s.alpha))
        int_delta += dt * delta
        a = s.u_sat / M_KG - G_MPS2          # the model: ẋ2 = b u + k
        x1 += x2 * dt + 0.5 * a * dt * dt
        x2 += a * dt
    return np.array(rows), p


def test_lyapunov_function_does_not_grow_beyond_filter_and_delta_terms():
    """V = ½(v1² + v2² + ζ1² + ζ2²) + Θ̂²/(2c) + ε̂²/(2r) (true Θ = ε = 0 here). Along the
    continuous closed loop V̇ = −1.5G(v1² + v2²) − Σ lζ s_δ(ζ) + ζ1(x_c − α) − δ(Θ̂² + ε̂²):
    the only term that can raise V is ζ1(x_c − α). So V(t) ≤ V(0) + ∫[ζ1(x_c − α)]⁺ dt,
    with δ-sized slack for the discretisation; and the errors converge.
    """
    rows, p = fly_channel_model(delta_min=0.0)
    t, V, drive, int_delta, z1 = rows.T
    V0 = V[0]
    assert np.all(V <= V0 + drive + 2.0 * (p.l1 + p.l2) * int_delta * 1e-3 + 1e-12)
    assert np.max(V[t > 5.0]) < 1e-3 * V0
    assert np.max(np.abs(z1[(t > 9.0) & (t < 11.0)])) < 1e-9     # converged to ~0


def test_delta_to_zero_brings_back_chatter_and_a_floor_prevents_it():
    """SPEC §5: with δ → 0 the smooth signs become relays; once δ(t) falls to ~1e-3 the
    ζ1 relay and the command-filter lag form a limit cycle and |z1| grows again to
    millimetres. A floor δ_min keeps the converged error."""
    rows, _ = fly_channel_model(delta_min=0.0)
    late = rows[:, 0] > 15.0
    assert np.max(np.abs(rows[late, 4])) > 1e-3
    rows, _ = fly_channel_model(delta_min=0.02)
    late = rows[:, 0] > 15.0
    assert np.max(np.abs(rows[late, 4])) < 1e-6


def test_expm3_matches_scipy():
    from scipy.linalg import expm

    from gvac.law.filter import expm3
    rng = np.random.default_rng(1)
    for scale in (0.01, 1.0, 40.0):
        a = rng.standard_normal((3, 3)) * scale
        assert np.array(expm3(a.tolist())) == pytest.approx(expm(a), rel=1e-12, abs=1e-12 * np.abs(expm(a)).max())
