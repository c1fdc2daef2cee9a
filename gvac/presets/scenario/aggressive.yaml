# A harder reference: attitude amplitude 0.8 rad and a 3.5 s period. At the peaks roll and
# pitch together tilt the thrust by 1.07 rad: holding Z then needs 36 N against the rotors'
# 32 N, so altitude sags there by design; this scenario tests saturation handling.
extends: paper
reference:
  attitude_amplitude_rad: [0.8, 0.8, 0.8]
  attitude_period_s: 3.5
