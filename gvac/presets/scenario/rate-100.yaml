# The article's scenario with the controller at 100 Hz (physics 1 kHz).
extends: paper
control_rate_hz: 100.0
