# The article's references in Dryden-style turbulence (forces and torques, correlation time
# 0.5 s) with sensor noise on attitude, rates, position and velocity.
extends: paper
seed: 11
disturbances:
  - {kind: turbulence, force_ned_n: [0.8, 0.8, 0.8], torque_frd_nm: [0.02, 0.02, 0.01], correlation_time_s: 0.5}
noise:
  attitude_rad: 0.0005
  rate_radps: 0.002
  position_m: 0.0005
  velocity_mps: 0.002
