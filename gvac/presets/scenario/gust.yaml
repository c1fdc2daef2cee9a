# The article's references with step force/torque gusts, turbulence and sensor noise.
extends: steps
seed: 7
disturbances:
  - {kind: step, start_s: 12.0, duration_s: 1.0, force_ned_n: [2.0, -1.5, 3.0]}
  - {kind: step, start_s: 17.0, duration_s: 1.0, torque_frd_nm: [0.09, -0.09, 0.06]}
  - {kind: step, start_s: 22.0, duration_s: 0.5, force_ned_n: [0.0, 0.0, -3.0], torque_frd_nm: [-0.06, 0.06, -0.04]}
  - {kind: turbulence, force_ned_n: [0.3, 0.3, 0.3], torque_frd_nm: [0.005, 0.005, 0.003], correlation_time_s: 0.5}
noise:
  attitude_rad: 0.0005
  rate_radps: 0.002
  position_m: 0.0005
  velocity_mps: 0.002
