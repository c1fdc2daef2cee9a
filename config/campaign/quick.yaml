# A small campaign (24 runs, under a minute on 2 cores): the `gust` scenario, `tuned` and
# `static` on the same 12 draws, every kind of dispersion; one chunk per controller.
#   gvac campaign config/campaign/quick.yaml --out out/quick
seed: 1
draws: 12
chunk_size: 12
scenario: gust
controllers: [tuned, static]
dispersions:
  mass_scale: {dist: normal, mean: 1.0, std: 0.05, low: 0.85, high: 1.15}
  inertia_scale: {dist: uniform, low: 0.9, high: 1.1}
  motor_time_constant_s: {dist: uniform, low: 0.015, high: 0.03}
  motor_thrust_max_n: {dist: uniform, low: 7.5, high: 8.5}
  gust_scale: {dist: uniform, low: 0.5, high: 1.5}
  gust_time_shift_s: {dist: uniform, low: -1.0, high: 1.0}
  gust_direction_rad: {dist: uniform, low: -3.14159, high: 3.14159}
  turbulence_scale: {dist: uniform, low: 0.0, high: 2.0}
  noise_scale: {dist: uniform, low: 0.0, high: 2.0}
  latency_steps: {dist: integers, low: 0, high: 1}
