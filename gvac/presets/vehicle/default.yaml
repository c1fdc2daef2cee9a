# The article's quadrotor (SPEC §4), with motor and drag constants chosen for a 1.8 kg
# X-quad: 4 × 8 N rotors put hover at 17.54 N / 32 N = 55 % of maximum thrust.
mass_kg: 1.79
inertia_kgm2: [0.03, 0.03, 0.04]
arm_length_m: 0.2
gravity_mps2: 9.8
motor_thrust_max_n: 8.0
motor_thrust_min_n: 0.0
motor_time_constant_s: 0.02
yaw_moment_coeff_m: 0.016
drag_linear_nspm: [0.25, 0.25, 0.35]
drag_quadratic_ns2pm2: [0.05, 0.05, 0.1]
drag_angular_nmspr: [0.002, 0.002, 0.002]
