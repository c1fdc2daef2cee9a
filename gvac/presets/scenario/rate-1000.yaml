# The article's scenario with the controller at 1 kHz (physics 1 kHz).
extends: paper
control_rate_hz: 1000.0
