# The article's claim (b): function gains reject disturbances better than static gains.
# `tuned` (Type I function gains) against `static` (the same law with p1 = 0) and PX4's `pid`,
# on the same 3334 draws of the 30 s `gust` scenario: 10 002 runs. The report's last table
# is the verdict (median ratio of gust peaks, tuned / static, with its 95 % bootstrap interval).
#   gvac campaign config/campaign/article.yaml --out out/article
seed: 2026
draws: 3334
chunk_size: 500
scenario: gust
controllers: [tuned, static, pid]
claim: {tuned: tuned, static: static}
dispersions:
  mass_scale: {dist: normal, mean: 1.0, std: 0.05, low: 0.85, high: 1.15}
  inertia_scale: {dist: normal, mean: 1.0, std: 0.05, low: 0.85, high: 1.15}
  motor_time_constant_s: {dist: uniform, low: 0.015, high: 0.03}
  motor_thrust_max_n: {dist: uniform, low: 7.5, high: 8.5}
  gust_scale: {dist: uniform, low: 0.5, high: 1.5}
  gust_time_shift_s: {dist: uniform, low: -1.0, high: 1.0}
  gust_direction_rad: {dist: uniform, low: -3.14159, high: 3.14159}
  turbulence_scale: {dist: uniform, low: 0.0, high: 2.0}
  noise_scale: {dist: uniform, low: 0.0, high: 2.0}
  latency_steps: {dist: choice, values: [0, 0, 0, 1]}
