# GVAC for the rates output on ArduCopter (gvac offboard against an ArduPilot vehicle, e.g.
# `gvac fly --autopilot ardupilot --output rates`). ArduCopter's attitude controller does
# not fly body rates as PX4's rate loop does: it integrates an attitude target from the
# rates and closes an angle loop (ATC_ANG_*_P, Pa = 4.5 /s) around its rate PID. On a rigid
# axis, a·ω̇ = P·e + I∫e with e = ω_in + Pa∫(ω_in − ω) − ω and a = J/τ_max + D, this closes to
# ω/ω_in = L/(a s + L), L = (P + I/s)(1 + Pa/s); its inverse is
# ω_in = ω_d + (a/P)·s/(s + I/P)·s/(s + Pa)·ω̇_d: rate_lead_s = a/P and two high-passes,
# rate_lead_corner_radps = I/P and rate_lead_corner2_radps = Pa (docs/ardupilot.md).
# ArduCopter's defaults on this vehicle: roll/pitch a = 0.03/2.263 + 0.0036 = 0.01686,
# P = I = 0.135 → 0.1249 s, 1.0 rad/s; yaw a = 0.04/0.256 = 0.1563, P 0.18, I 0.018 →
# 0.8681 s, 0.1 rad/s. Re-derive them for other ATC_RAT_* or ATC_ANG_* gains.
# The first step is softer than tuned-rates' (k0 10 /s, not 20): ArduCopter's own loops are
# slow here (angle 4.5 /s, yaw rate 1.15 /s), and with k0 20 a roll rate P off the one the lead
# was derived for (ATC_RAT_RLL_P 0.16 or 0.12 for 0.135) made the vehicle fall, in process;
# with k0 10 every rate P 20 % off flies within 1.1e-2 rad (docs/ardupilot.md).
extends: tuned-rates
roll: {rate_lead_s: 0.1249, rate_lead_corner_radps: 1.0, rate_lead_corner2_radps: 4.5,
       gain_v1: {k0: 10.0, gmax: 15.0}}
pitch: {rate_lead_s: 0.1249, rate_lead_corner_radps: 1.0, rate_lead_corner2_radps: 4.5,
        gain_v1: {k0: 10.0, gmax: 15.0}}
yaw: {rate_lead_s: 0.8681, rate_lead_corner_radps: 0.1, rate_lead_corner2_radps: 4.5,
      gain_v1: {k0: 10.0, gmax: 15.0}}
