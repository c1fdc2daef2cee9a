# GVAC with a Type VI function gain (SPEC §3), one setting: p1 makes G(ρ) − k0 equal
# `tuned`'s Type I at one error size, 3 /s at 0.1 rad for the angles (p1 = 3 / B(0.1)²,
# B(0.1) = 0.0909091) and at 1 cm for the altitude (p1 = 3 / B(0.01)², B(0.01) = 0.00990099), on the
# same floor k0 = 10 /s, cap gmax = 20 /s and p2 = 2. Everything else as `tuned`.
extends: tuned
defaults:
  gain: {type: VI, p1: 363, p2: 2.0, k0: 10.0, gmax: 20.0, Pi: 1}
altitude:
  gain: {type: VI, p1: 30603, p2: 2.0, k0: 10.0, gmax: 20.0, Pi: 1}
