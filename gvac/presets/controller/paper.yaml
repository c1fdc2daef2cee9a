# The article's values verbatim (SPEC §4): ω_n = η = 1, Type I with p1 = 1, p2 = 2, k0 = 0,
# l_ij in 0.1..0.9, the exact δ(t) = δ0·e^(−βt) (no floor), no limits of our own.
# SPEC §5 expected it to diverge (ω_n = 1 makes x_c lag α far beyond l1). Measured on the
# 6-DOF plant (`gvac sim --controller paper`): it does not diverge, the vehicle's thrust and
# torque limits keep it bounded, but it does not track either: after 10 s the attitude errors
# reach 0.78 rad (more than the 0.5 rad reference) and the altitude error 0.46 m.
delta: {delta0: 1.0, beta: 0.5, delta_min: 0.0}
defaults:
  omega_n: 1.0
  eta: 1.0
  l1: 0.5
  l2: 0.9
  c: 0.5
  r: 0.5
  theta_max: .inf
  eps_max: .inf
  saturation_compensation: false
  gain: {type: I, p1: 1.0, p2: 2.0, k0: 0.0}
