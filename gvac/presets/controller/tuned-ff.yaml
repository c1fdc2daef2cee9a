# `tuned` with the rigid-body feed-forward of SPEC §1: the attitude torques are
# τ = J W⁻¹(ν − k), k = Ẇω − W J⁻¹(ω × Jω), from the vehicle model the controller is told
# (J and the Euler kinematics); only what the model misses stays in the unknown f_i.
# With the coupling known, the loops can be stiffer than `tuned`'s, and the values below were
# chosen that way: a random search of 1 500 settings with the batch engine (session of
# 2026-12-14, docs/benchmarks.md "Issue 12"), scored on issue 12's targets (paper ≤ 2 × and
# mismatch, aggressive ≤ 1 × the geometric controller's RMSE on every channel) with guards
# (rate-100, latency, gust, turbulence no worse than 2 × the previous tuned-ff), then rounded
# and checked on 24 dispersed vehicles (mass and inertia ±3 %, motor lag 18–22 ms).
# - Floor k0 = 16 /s (cap 38, yaw 32) and l2 = 2.7 (tuned: 10, 20, 0.5); command filter
#   ω_n = 200 rad/s (ω_n·dt = 0.8 at 250 Hz, discretised exactly), η = 1 (tuned: 100, 0.7).
# - l1 = 2.25 (roll, pitch), 1.85 (yaw): what is left of the attitude error is mostly ζ1,
#   which settles where l1·ζ1/δ balances the filter lag, |z1| ≈ δ_min·|x_c − α|/l1. Forward
#   Euler of ζ1 has its pole at 1 − dt·l1/δ_min: 0.55 at 250 Hz, −0.13 at 100 Hz (on
#   rate-100 no channel is more than 4 % worse than with the previous preset).
# - yaw_headroom: command: the altitude's thrust leaves the mixer the yaw torque the law
#   commands, never going below what holds the altitude at the present tilt (W/cos φ cos θ):
#   on `mismatch` (30 % heavier) the mixer cut yaw in up to 35 % of the control steps of each
#   yaw reversal; with it and these gains, yaw RMSE 1.39e-2 → 3.6e-4 rad (docs/benchmarks.md).
# - altitude_priority_m: 0.1 (issue 12): more than 10 cm below its altitude reference the
#   vehicle takes back the thrust the headroom leaves to yaw, all of it at 20 cm, so that it
#   can climb back between `aggressive`'s tilt peaks: z RMSE 0.361 → 0.267 m (the geometric
#   controller's 0.324; a median 1.53 → 0.87 × over 24 dispersed vehicles), yaw 1.19 → 1.13
#   rad; `mismatch` and `paper` (after 10 s at most 3.2 cm and 0.3 mm off) do not move.
# - The price of the stiffer loops: chatter on the noisy scenarios ~4 × the previous preset's.
# - A cut by the vehicle is compensated on the attitude channels (vehicle_cut: compensate):
#   with the feed-forward a yaw torque the mixer gives up is also roll and pitch acceleration
#   not delivered (W J⁻¹ Δτ); the altitude freezes its adaptation instead (the default).
extends: tuned
feedforward: rigid_body
yaw_headroom: command
altitude_priority_m: 0.1
defaults:
  vehicle_cut: compensate
  omega_n: 200.0
  eta: 1.0
  l2: 2.7
  gain: {k0: 16.0, gmax: 38.0}
altitude:
  vehicle_cut: freeze
roll:
  l1: 2.25
pitch:
  l1: 2.25
yaw:
  l1: 1.85
  gain: {gmax: 32.0}
