"""The controllers' time step from the state stamps (the one dt guard of the law)."""
from __future__ import annotations


class StepClock:
    """Controller time and step from the stamps of the states it is given [s].

    The first update integrates over ``nominal_dt_s`` (there is no previous stamp); a
    repeated or out-of-order stamp integrates nothing (dt = 0); a gap longer than
    ``dt_max_s`` is integrated as ``dt_max_s``. Controller time is measured from the first
    stamp. No clock of its own: time comes only from the stamps.
    """

    __slots__ = ("nominal_dt_s", "dt_max_s", "t0", "prev")

    def __init__(self, nominal_dt_s: float, dt_max_s: float):
        self.nominal_dt_s, self.dt_max_s = nominal_dt_s, dt_max_s
        self.t0: float | None = None
        self.prev: float | None = None

    def tick(self, stamp_s: float) -> tuple[float, float]:
        """(controller time [s], dt to integrate [s]) for a state stamped ``stamp_s``."""
        if self.t0 is None:
            self.t0 = self.prev = stamp_s
            return 0.0, self.nominal_dt_s
        dt = stamp_s - self.prev
        self.prev = stamp_s
        if not dt > 0.0:
            dt = 0.0
        elif dt > self.dt_max_s:
            dt = self.dt_max_s
        return stamp_s - self.t0, dt
