# GVAC for the rates output (SET_ATTITUDE_TARGET body rates + thrust, the path real
# autopilots take). Only the law's first step is closed by GVAC for the attitude: its
# virtual control α (an Euler-rate target) goes to the autopilot's rate loop, which makes
# the torques. Two things differ from `tuned`:
# - a stiffer first step (gain_v1 k0 = 20 /s): the rate loop, not the law's second step,
#   is now the inner loop;
# - a lead on the rate setpoint, α + T·ẋ_c, with T the time constant of PX4's default rate
#   P loop on this vehicle, T = J / (MC_*RATE_P · τ_max): roll/pitch 0.03 / (0.15 · 2.263)
#   = 0.088 s, yaw 0.04 / (0.2 · 0.256) = 0.78 s. Re-derive T for another vehicle or gains.
extends: tuned
roll:
  rate_lead_s: 0.09
  gain_v1: {k0: 20.0, gmax: 30.0}
pitch:
  rate_lead_s: 0.09
  gain_v1: {k0: 20.0, gmax: 30.0}
yaw:
  rate_lead_s: 0.8
  gain_v1: {k0: 20.0, gmax: 30.0}
