# GVAC for the rates output (SET_ATTITUDE_TARGET body rates + thrust, the path real
# autopilots take). Only the law's first step is closed by GVAC for the attitude: its
# virtual control α (an Euler-rate target) goes, as body rates, to the autopilot's rate
# loop, which makes the torques. Two things differ from `tuned`:
# - a stiffer first step (gain_v1 k0 = 20 /s): the rate loop, not the law's second step,
#   is now the inner loop;
# - a lead per body axis that inverts PX4's default rate PID on this vehicle
#   (docs/law.md, "Rates output"). The loop J·ω̇ = τ_max·(P·e + I∫e − D·ω̇) gives
#   ω/ω_sp = (P s + I)/(a s² + P s + I), a = J/τ_max + D, so ω_sp = ω_d + (a/P)·s/(s + I/P)·ω̇_d:
#   rate_lead_s = a/P and rate_lead_corner_radps = I/P. Roll/pitch: τ_max = 2.263 N·m,
#   a = 0.03/2.263 + 0.003 = 0.01626, P = 0.15, I = 0.2 → 0.1084 s, 1.333 rad/s. Yaw:
#   τ_max = 0.256 N·m, a = 0.04/0.256 = 0.1563, P = 0.2, I = 0.1 → 0.7813 s, 0.5 rad/s.
#   Re-derive both for another vehicle or other MC_*RATE_* gains.
# - the command filter's damping η = 1 (`tuned` has 0.7 since issue 12): the rates path's
#   figures (README, docs/law.md) were measured with it and not again at 0.7; the leads'
#   derivation above does not involve η. On this path the filter feeds the rate setpoint
#   only, and the autopilot's rate loop, not the law, closes the inner loop.
extends: tuned
defaults:
  eta: 1.0
roll:
  rate_lead_s: 0.1084
  rate_lead_corner_radps: 1.333
  gain_v1: {k0: 20.0, gmax: 30.0}
pitch:
  rate_lead_s: 0.1084
  rate_lead_corner_radps: 1.333
  gain_v1: {k0: 20.0, gmax: 30.0}
yaw:
  rate_lead_s: 0.7813
  rate_lead_corner_radps: 0.5
  gain_v1: {k0: 20.0, gmax: 30.0}
