# The article's references with step force and torque disturbances (no turbulence, no noise).
# Each step: NED force [N] and FRD torque [N·m]; the torques are 3 and 2 rad/s² on J.
extends: paper
gust_margin_s: 1.0
disturbances:
  - {kind: step, start_s: 12.0, duration_s: 1.0, force_ned_n: [2.0, -1.5, 3.0]}
  - {kind: step, start_s: 17.0, duration_s: 1.0, torque_frd_nm: [0.09, -0.09, 0.06]}
  - {kind: step, start_s: 22.0, duration_s: 0.5, force_ned_n: [0.0, 0.0, -3.0], torque_frd_nm: [-0.06, 0.06, -0.04]}
