# Issue 20: the faults adaptive control is bought for. Every controller the batch engine flies
# (GVAC `tuned` and `tuned-ff`, `static`, PX4's cascade `pid`, Lee's `geometric`: all five) on
# the same 1 000 draws of each of three 30 s hovers: `rotor-loe` (one rotor, drawn 1–4, keeps
# k ∈ [0.5, 1] of its thrust and drag torque from the fault time on), `payload` (mass × [0.6,
# 1.4] at the fault time, back 10 s later) and `battery` (a 4-cell 0.3 A·h pack from take-off,
# its charge drawn in [0.3, 1]); the fault time in [11, 14] s (after settling at 10 s, with a
# pre-fault band of at least 1 s); the vehicle dispersed as in article.yaml. 15 000 runs.
# The report: failure rates with Wilson intervals, per fault the peak error after it and the
# time to recover (docs/faults.md, "Campaigns").
#   gvac campaign config/campaign/faults.yaml --out out/faults --workers 2
seed: 20
draws: 1000
chunk_size: 500
scenario: [rotor-loe, payload, battery]
controllers: [tuned, tuned-ff, static, pid, geometric]
dispersions:
  fault_motor: {dist: integers, low: 1, high: 4}
  fault_effectiveness: {dist: uniform, low: 0.5, high: 1.0}
  fault_start_s: {dist: uniform, low: 11.0, high: 14.0}
  payload_mass_scale: {dist: uniform, low: 0.6, high: 1.4}
  battery_state_of_charge: {dist: uniform, low: 0.3, high: 1.0}
  mass_scale: {dist: normal, mean: 1.0, std: 0.05, low: 0.85, high: 1.15}
  inertia_scale: {dist: normal, mean: 1.0, std: 0.05, low: 0.85, high: 1.15}
  motor_time_constant_s: {dist: uniform, low: 0.015, high: 0.03}
