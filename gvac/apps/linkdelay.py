"""The offboard process's view of the link's delay: TIMESYNC requests and answers, and the
delay to compensate for each sample (``mavlink_bridge.timesync`` explains the estimate)."""
from __future__ import annotations

import math
import time

from mavlink_bridge.timesync import TimeSync


class LinkDelay:
    def __init__(self, conn, setting: float | None, period_s: float = 0.1):
        """``setting``: None (auto: the measured delay) or a fixed delay [s] (0: off)."""
        self.conn, self.setting, self.period_s = conn, setting, period_s
        self.sync = TimeSync()
        self._sent = -math.inf
        self.compute_s = 0.0                # mean computing time, sample arrival → setpoint sent
        self.horizons: list[float] = []     # the delay compensated at each flying step [s]

    def tick(self) -> None:
        """Send a TIMESYNC request if one is due."""
        now = time.monotonic()
        if now - self._sent >= self.period_s:
            self.conn.mav.timesync_send(0, self.sync.request())
            self._sent = now

    def on_timesync(self, msg) -> None:
        """A TIMESYNC from the autopilot: its own request is answered as PX4 answers."""
        if msg.tc1 == 0:
            self.conn.mav.timesync_send(time.monotonic_ns(), msg.ts1)
        else:
            self.sync.reply(msg.tc1, msg.ts1)

    def horizon_s(self, stamp_s: float, arrived_ns: int) -> float:
        """The delay to compensate for the sample stamped ``stamp_s``: the configured value, or
        (auto) its age on arrival + computing + the mean up leg, once measured; 0 before that
        and when the autopilot's clock is not real time (lockstep)."""
        age = self.sync.age_s(stamp_s, arrived_ns)
        if self.setting is not None:
            return self.setting
        up = self.sync.up_leg_s()
        if age is None or up is None:
            return 0.0
        return max(0.0, age + self.compute_s + up)

    def computed(self, arrived_ns: int) -> None:
        """A setpoint was sent for the sample that arrived at ``arrived_ns``."""
        self.compute_s += 0.05 * ((time.monotonic_ns() - arrived_ns) * 1e-9 - self.compute_s)

    def stats(self) -> dict:
        h = sorted(self.horizons)
        return {"timesync": self.sync.stats(), "compute_ms_mean": 1e3 * self.compute_s,
                "delay_compensation": {
                    "setting": "auto" if self.setting is None else self.setting,
                    "horizon_ms_p50": 1e3 * h[len(h) // 2] if h else None,
                    "horizon_ms_p90": 1e3 * h[int(0.9 * len(h))] if h else None,
                    "horizon_ms_mean": 1e3 * sum(h) / len(h) if h else None}}
