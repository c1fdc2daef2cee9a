"""The article's law as pure math, and the baselines behind the same interface.

State and reference in, command and status out: no I/O, no clock (time comes from the
state stamps), no plant and no wire. Imports only ``flight_common``, the standard library
and numpy. Read in this order: ``params`` (every parameter, with unit and range), ``gains``
(Table 1), ``filter`` (the command filter), ``adaptive`` (smooth sign, δ(t), fuzzy basis),
``channel`` (one channel of the law), ``controller`` (the four channels composed),
``stepclock`` (dt from the stamps), ``baselines`` (PX4's PID cascade, Lee's geometric
controller), ``registry`` (controller kinds and the factory). docs/law.md states the law.
"""
