"""The SITL's clock: lockstep or real time, and the bookkeeping of samples and their answers.

- real time: physics follows the wall clock; the latest setpoint is held. More than 50
  physics steps behind (50 ms at 1 kHz), the loop does not try to catch up (counted as an
  overrun).
- lockstep: time stands still after each ATTITUDE_QUATERNION sample on the offboard link
  until the setpoint stamped with that sample's time arrives (so a run is deterministic and
  as fast as both processes allow). Until the first setpoint ever arrives the sample is
  re-sent every 50 ms (wall); if a partner that was there stops answering for
  ``lockstep_wait_s``, the plant falls back to real-time pacing, so that the offboard-loss
  failsafe can act; the next setpoint that arrives puts it back in lockstep.

The wall clock is injected (``clock``: an object with ``now()`` [s, monotonic] and
``sleep(dt)``; ``WallClock`` by default), so that this logic is tested with a fake clock and
no sleeps (tests/test_pacing.py). It paces the physics here and nowhere else (the server reads
it only for the heartbeat and reject-report timers). The loop waits only in the server's
``poll(timeout)`` (a select on its sockets: a sleep that wakes on input); it busy-waits only in
``spin``, with a ``spin_s`` > 0, which ``gvac sitl`` sets to 0 when it runs at real-time
priority (flight_common.realtime: a spin at SCHED_FIFO would starve its core).
"""
from __future__ import annotations

import time

from mavlink_bridge.link import mavlink2 as mavlink

BEACON_IDS = (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION)
MAX_BEHIND_STEPS = 50      # real time: further behind than this, do not catch up
LATE_STAMPS_KEPT = 100     # the first late samples' stamps, for diagnosis
SAMPLES_KEPT = 512         # sample stamps remembered for their answer (then the oldest half go)


class WallClock:
    """The host's clock: ``now()`` is time.perf_counter [s], ``sleep(dt)`` time.sleep."""

    @staticmethod
    def now() -> float:
        return time.perf_counter()

    @staticmethod
    def sleep(dt: float) -> None:
        if dt > 0.0:
            time.sleep(dt)


class LatencyHistogram:
    """Latencies [ms] in bins of ``bin_ms`` up to ``top_ms`` (and one overflow bin), so a run
    of any length keeps the same memory; quantiles are read as the upper edge of their bin
    (at most ``bin_ms`` above the true value), the maximum exactly."""

    def __init__(self, bin_ms: float = 0.01, top_ms: float = 200.0):
        self.bin_ms = bin_ms
        self.counts = [0] * (int(round(top_ms / bin_ms)) + 1)
        self.n = 0
        self.max_ms: float | None = None

    def add(self, ms: float) -> None:
        i = min(int(ms / self.bin_ms), len(self.counts) - 1) if ms > 0.0 else 0
        self.counts[i] += 1
        self.n += 1
        self.max_ms = ms if self.max_ms is None or ms > self.max_ms else self.max_ms

    def quantile(self, q: float) -> float | None:
        """The q-quantile (the latency of sample ⌊q·n⌋ in sorted order, as a sorted list
        would give), rounded up to its bin's edge; the overflow bin reports the maximum."""
        if not self.n:
            return None
        k = min(self.n - 1, int(q * self.n))
        seen = 0
        for i, c in enumerate(self.counts):
            seen += c
            if seen > k:
                return self.max_ms if i == len(self.counts) - 1 else min((i + 1) * self.bin_ms, self.max_ms)
        return self.max_ms


class SampleBook:
    """Which lockstep samples were answered, how fast, and which were late or missing.

    A sample is keyed by its stamp [ms]; latency is the wall time from sending the sample to
    receiving its setpoint. Counted only while ``counting`` (armed in OFFBOARD)."""

    def __init__(self, clock=WallClock):
        self.clock = clock
        self.sample_wall: dict[int, float] = {}       # sample stamp [ms] → wall time sent
        self.answered: set[int] = set()               # ⊆ sample_wall's stamps
        self.last_sample_ms: int | None = None
        self.latency = LatencyHistogram()
        self.cycles = 0
        self.late_or_missing = 0
        self.late_stamps_ms: list[int] = []

    def sent(self, ms: int, counting: bool) -> None:
        prev = self.last_sample_ms
        if prev is not None and prev not in self.answered and counting:
            self.late_or_missing += 1
            if len(self.late_stamps_ms) < LATE_STAMPS_KEPT:
                self.late_stamps_ms.append(prev)
        self.answered.discard(prev)
        self.last_sample_ms = ms
        self.sample_wall[ms] = self.clock.now()
        if len(self.sample_wall) > SAMPLES_KEPT:
            old = sorted(self.sample_wall)[: SAMPLES_KEPT // 2]
            for k in old:
                del self.sample_wall[k]
            self.answered.difference_update(old)

    def answer(self, stamp_ms: int, counting: bool) -> None:
        if stamp_ms in self.sample_wall and stamp_ms not in self.answered:
            self.answered.add(stamp_ms)
            if counting:
                self.cycles += 1
                self.latency.add(1e3 * (self.clock.now() - self.sample_wall[stamp_ms]))

    def stats(self) -> dict:
        h = self.latency
        return {"cycles": self.cycles, "late_or_missing_setpoints": self.late_or_missing,
                "late_stamps_s": [ms / 1000.0 for ms in self.late_stamps_ms],
                "latency_ms_p50": h.quantile(0.5), "latency_ms_p99": h.quantile(0.99),
                "latency_ms_max": h.max_ms}


class Pacer:
    """Runs the server's loop in lockstep or real time (``server`` provides plant, links,
    samples, count, physics_step, send_streams, poll, read_one, flush, beacon,
    keep_alive, statustext and lockstep_now: whether to wait for setpoints now)."""

    def __init__(self, server, lockstep: bool, wait_s: float, spin_s: float, phys_hz: float,
                 clock=WallClock):
        self.srv, self.clock = server, clock
        self.lockstep, self.wait_s, self.spin_s, self.phys_hz = lockstep, wait_s, spin_s, phys_hz
        self.partner_seen = False
        self.waiting_ms: int | None = None
        self.wait_started = 0.0
        self.degraded = False
        self.fallbacks_in_flight = 0     # the fall-backs while armed (not a partner that finished)

    def setpoint(self, stamp_ms: int, last_sample_ms: int | None) -> None:
        """A setpoint stamped ``stamp_ms`` arrived: the wait for that sample ends. After a
        fall-back to real time, an answer to the latest sample (not a late answer to an old
        one) resumes lockstep: the next sample is waited for again."""
        self.partner_seen = True
        if self.waiting_ms is not None and stamp_ms >= self.waiting_ms:
            self.waiting_ms = None
        if self.degraded and last_sample_ms is not None and stamp_ms >= last_sample_ms:
            self.degraded = False
            self.srv.statustext(mavlink.MAV_SEVERITY_INFO, "Lockstep partner back: lockstep resumed")

    def run(self, should_stop) -> None:
        wall0 = self.clock.now()
        step0 = 0
        plant = self.srv.plant
        while not should_stop():
            if self.locked():
                self.lockstep_iteration()
                wall0, step0 = self.clock.now(), plant.steps
            else:
                wall0, step0 = self.realtime_iteration(wall0, step0)

    def locked(self) -> bool:
        """Whether the loop waits for setpoints now (a lockstep run, not fallen back to real
        time, and the personality waiting now)."""
        return self.lockstep and not self.degraded and self.srv.lockstep_now()

    def spin(self, seconds: float) -> None:
        """Busy-wait on the offboard link for the lockstep setpoint, up to ``seconds``: on a
        core of its own this answers faster than a sleep in select() and the wake-up after it."""
        if seconds <= 0.0:
            return
        srv = self.srv
        srv.flush()
        link = srv.links[0]
        deadline = self.clock.now() + seconds
        while self.waiting_ms is not None and self.clock.now() < deadline:
            srv.read_one(link)

    def lockstep_iteration(self) -> None:
        srv = self.srv
        if self.waiting_ms is None:
            if srv.send_streams():
                self.waiting_ms = srv.samples.last_sample_ms
                self.wait_started = self.clock.now()
                return
            srv.physics_step()
            if srv.plant.steps % 10 == 0:      # commands also get in between samples
                srv.poll(0.0)
            return
        self.spin(self.spin_s)
        if self.waiting_ms is not None:
            srv.poll(0.05)
        if self.waiting_ms is None:
            srv.physics_step()
            return
        waited = self.clock.now() - self.wait_started
        if self.partner_seen and waited >= self.wait_s:
            srv.poll(0.0)          # what arrived while this process itself was descheduled counts
            if self.waiting_ms is None:
                srv.physics_step()
                return
            srv.count.lockstep_missed += 1
            self.degraded = True
            self.waiting_ms = None
            # a warning only for a vehicle that flies: after the land and disarm the partner
            # has simply finished, which nobody must act on (counted all the same)
            if getattr(getattr(srv, "commander", None), "armed", True):
                self.fallbacks_in_flight += 1
                srv.statustext(mavlink.MAV_SEVERITY_WARNING, "Lockstep partner silent: running in real time")
            srv.physics_step()
            return
        # beacon: the same sample again, so a partner that starts now (or lost it) can answer
        srv.beacon(BEACON_IDS)
        srv.keep_alive()

    def realtime_iteration(self, wall0: float, step0: int) -> tuple[float, int]:
        srv = self.srv
        # the steps due by now; 1e-6 of a step of slack, so that a wake-up at the step's time
        # itself (next_wall below, up to rounding) counts it due rather than waiting again
        target = step0 + int((self.clock.now() - wall0) * self.phys_hz + 1e-6)
        behind = target - srv.plant.steps
        if behind > MAX_BEHIND_STEPS:
            srv.count.realtime_overruns += 1
            wall0 = self.clock.now()
            step0 = srv.plant.steps
            behind = 1
        for _ in range(max(0, behind)):
            srv.physics_step()
            srv.send_streams()
            srv.poll(0.0)
            if self.locked():     # what was read made the run lockstep (ArduCopter's arming in
                return wall0, step0   # GUIDED): no sample more in real time, the partner's is next
        next_wall = wall0 + (srv.plant.steps + 1 - step0) / self.phys_hz
        srv.poll(next_wall - self.clock.now())
        return wall0, step0
