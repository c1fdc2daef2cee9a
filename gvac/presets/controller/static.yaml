# The article's "traditional" method: static-gain command-filtered backstepping with error
# compensation — GVAC with p1 = 0 everywhere, every other setting as in `tuned`.
extends: tuned
defaults:
  gain: {p1: 0.0}
altitude:
  gain: {p1: 0.0}
