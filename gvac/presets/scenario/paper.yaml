# The article's scenario (SPEC §4): Z_d = 0.7 m, φ_d = θ_d = ψ_d = 0.5·sin(2πt/5) rad, 30 s,
# from rest on the ground, no disturbance, no noise.
duration_s: 30.0
settle_after_s: 10.0
reference:
  altitude_m: 0.7
  attitude_amplitude_rad: [0.5, 0.5, 0.5]
  attitude_period_s: 5.0
