# The article's scenario with 10 ms between the state sample and the setpoint applied.
extends: paper
latency_s: 0.010
