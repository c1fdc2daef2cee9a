# `tuned` with the rigid-body feed-forward of SPEC §1: the attitude torques are
# τ = J W⁻¹(ν − k), k = Ẇω − W J⁻¹(ω × Jω), from the vehicle model the controller is told
# (J and the Euler kinematics); only what the model misses stays in the unknown f_i.
# With the coupling known, what is left of the attitude error is mostly ζ1, which settles
# where l1·ζ1/δ balances the filter lag x_c − α: |z1| ≈ δ_min·|x_c − α|/l1. So l1 is raised
# from 0.5 to 2 on the angles, as far as forward Euler of ζ1 allows down to 100 Hz: its
# pole 1 − dt·l1/δ_min is 0.6 at 250 Hz and 0 (dead-beat) at 100 Hz; beyond, it rings.
# A cut by the vehicle is compensated (vehicle_cut: compensate, all four channels): with the
# feed-forward a yaw torque the mixer gives up is also roll and pitch acceleration not
# delivered (W J⁻¹ Δτ), and compensating it and the collective shift is what keeps roll and
# pitch on `aggressive` (measured with `bench/figures.py`: roll, pitch RMSE 0.14, 0.15 rad;
# 1.32, 0.67 with the default freeze).
# No yaw headroom (tuned has it): with it, on `aggressive` this law's yaw RMSE falls from 1.05
# to 0.84 rad but roll and pitch rise from 0.14 and 0.15 to 0.70 and 0.75 rad (measured,
# `gvac sim --scenario aggressive --controller tuned-ff`).
extends: tuned
feedforward: rigid_body
yaw_headroom: none
defaults:
  vehicle_cut: compensate
altitude:
  vehicle_cut: compensate
roll:
  l1: 2.0
pitch:
  l1: 2.0
yaw:
  l1: 2.0
