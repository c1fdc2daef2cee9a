"""The controllers' time step from the state stamps (the one dt guard of the law)."""
from __future__ import annotations


class StepClock:
    """Controller time and step from the stamps of the states it is given [s].

    ``tick`` returns the interval since the previous stamp: 0 on the first (there is no
    interval yet, whatever the control rate), 0 for a repeated or out-of-order stamp, and
    ``dt_max_s`` for a longer gap, which is counted in ``gaps_clamped`` (with the time lost
    in ``time_clamped_s``) so that a caller can report it. Controller time is measured from
    the first stamp. No clock of its own: time comes only from the stamps.
    """

    __slots__ = ("dt_max_s", "t0", "prev", "gaps_clamped", "time_clamped_s")

    def __init__(self, dt_max_s: float):
        self.dt_max_s = dt_max_s
        self.t0: float | None = None
        self.prev: float | None = None
        self.gaps_clamped = 0
        self.time_clamped_s = 0.0

    def tick(self, stamp_s: float) -> tuple[float, float]:
        """(controller time [s], interval to integrate [s]) for a state stamped ``stamp_s``."""
        if self.t0 is None:
            self.t0 = self.prev = stamp_s
            return 0.0, 0.0
        dt = stamp_s - self.prev
        self.prev = stamp_s
        if not dt > 0.0:
            dt = 0.0
        elif dt > self.dt_max_s:
            self.gaps_clamped += 1
            self.time_clamped_s += dt - self.dt_max_s
            dt = self.dt_max_s
        return stamp_s - self.t0, dt
