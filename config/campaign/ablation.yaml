# Issue 20: which of the article's three mechanisms earns its keep. `tuned` and its three
# ablations, each with one mechanism off (`no-function-gains` = `static`: constant gains;
# `no-adaptation`: Θ̂, ε̂ frozen at their initial values; `no-compensation`: ζ ≡ 0), on the same
# 1 000 draws (paired) of the `gust` scenario (its gusts dispersed as in article.yaml) and of
# the three fault hovers of faults.yaml (the same fault dispersions). 16 000 runs. The report's
# "Ablation" tables: per mechanism the paired median change (ablated − tuned) of the gust peak,
# each fault's peak and the RMSE, with a 95 % bootstrap interval (docs/faults.md, "Campaigns").
#   gvac campaign config/campaign/ablation.yaml --out out/ablation --workers 2
seed: 21
draws: 1000
chunk_size: 500
scenario: [gust, rotor-loe, payload, battery]
controllers: [tuned, no-function-gains, no-adaptation, no-compensation]
claim: {tuned: tuned, static: no-function-gains}
ablation: {base: tuned, variants: [no-function-gains, no-adaptation, no-compensation]}
dispersions:
  fault_motor: {dist: integers, low: 1, high: 4}
  fault_effectiveness: {dist: uniform, low: 0.5, high: 1.0}
  fault_start_s: {dist: uniform, low: 11.0, high: 14.0}
  payload_mass_scale: {dist: uniform, low: 0.6, high: 1.4}
  battery_state_of_charge: {dist: uniform, low: 0.3, high: 1.0}
  mass_scale: {dist: normal, mean: 1.0, std: 0.05, low: 0.85, high: 1.15}
  inertia_scale: {dist: normal, mean: 1.0, std: 0.05, low: 0.85, high: 1.15}
  motor_time_constant_s: {dist: uniform, low: 0.015, high: 0.03}
  gust_scale: {dist: uniform, low: 0.5, high: 1.5}
  gust_time_shift_s: {dist: uniform, low: -1.0, high: 1.0}
  gust_direction_rad: {dist: uniform, low: -3.14159, high: 3.14159}
  turbulence_scale: {dist: uniform, low: 0.0, high: 2.0}
  noise_scale: {dist: uniform, low: 0.0, high: 2.0}
