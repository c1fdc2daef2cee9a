# GVAC for the rates output on ArduCopter (gvac offboard against an ArduPilot vehicle, e.g.
# `gvac fly --autopilot ardupilot --output rates`). ArduCopter's attitude controller does
# not fly body rates as PX4's rate loop does: it integrates an attitude target from the
# (acceleration-limited) rates and closes an angle loop (ATC_ANG_*_P 4.5) around its rate
# PID, so the vehicle follows the integral of the rates sent with the angle loop's lag
# instead of the rate loop's. tuned-rates' lead, which inverts PX4's rate PID (0.78 s on
# yaw), would overdrive it; here there is none (docs/ardupilot.md: measured with and without).
extends: tuned-rates
roll: {rate_lead_s: 0.0, rate_lead_corner_radps: 0.0}
pitch: {rate_lead_s: 0.0, rate_lead_corner_radps: 0.0}
yaw: {rate_lead_s: 0.0, rate_lead_corner_radps: 0.0}
