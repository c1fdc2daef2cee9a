# GVAC with a Type V function gain (SPEC §3), one setting: p1 makes G(ρ) − k0 equal
# `tuned`'s Type I at one error size, 3 /s at 0.1 rad for the angles (p1 = 3 / B(0.1)²,
# B(0.1) = 0.0249792) and at 1 cm for the altitude (p1 = 3 / B(0.01)², B(0.01) = 0.00249998), on the
# same floor k0 = 10 /s, cap gmax = 20 /s and p2 = 2. Everything else as `tuned`.
extends: tuned
defaults:
  gain: {type: V, p1: 4808, p2: 2.0, k0: 10.0, gmax: 20.0, lam: 2.71828}
altitude:
  gain: {type: V, p1: 480008, p2: 2.0, k0: 10.0, gmax: 20.0, lam: 2.71828}
