# GVAC with a Type II function gain (SPEC §3), one setting: p1 makes G(ρ) − k0 equal
# `tuned`'s Type I at one error size, 3 /s at 0.1 rad for the angles (p1 = 3 / B(0.1)²,
# B(0.1) = 0.099668) and at 1 cm for the altitude (p1 = 3 / B(0.01)², B(0.01) = 0.00999967), on the
# same floor k0 = 10 /s, cap gmax = 20 /s and p2 = 2. Everything else as `tuned`.
extends: tuned
defaults:
  gain: {type: II, p1: 302.002, p2: 2.0, k0: 10.0, gmax: 20.0}
altitude:
  gain: {type: II, p1: 30002, p2: 2.0, k0: 10.0, gmax: 20.0}
