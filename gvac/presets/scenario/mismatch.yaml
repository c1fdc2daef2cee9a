# Parameter mismatch: the true vehicle is 30 % heavier and its inertia 20 % off per axis
# (+20 %, −20 %, +20 %) against what every controller is told (gvac/presets/vehicle/default.yaml).
extends: paper
mismatch:
  mass_scale: 1.3
  inertia_scale: [1.2, 0.8, 1.2]
