# Level hover at 1 m: no attitude reference, no disturbance, no noise. The take-over tests
# use it: between two controllers the autopilot holds the last setpoint (as PX4 does), and a
# held hover setpoint keeps the vehicle up, where a held manoeuvre would not.
duration_s: 30.0
settle_after_s: 10.0
reference:
  altitude_m: 1.0
  attitude_amplitude_rad: [0.0, 0.0, 0.0]
