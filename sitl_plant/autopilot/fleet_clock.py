"""The fleet's lockstep: N vehicles on one clock, each waiting for its own setpoint
(``gvac sitl --vehicles N --lockstep``; docs/fleet.md).

Each vehicle keeps the lockstep it has alone, in its own ``clock.Pacer`` (its server's
``on_setpoint`` tells it of each setpoint: ``partner_seen``, ``waiting_ms``, ``degraded``):
- *held*: until its controller's first setpoint its time stands still at its first sample,
  re-sent every 50 ms (as alone): a vehicle whose controller starts later boots later. It is
  not stepped and blocks nobody (it stands on the ground, at its spawn point);
- *awaited*: after it, each of its samples waits for the setpoint stamped with it;
- fallen back to real time (its partner silent ``lockstep_wait_s``: counted, said): stepped
  with the others, not waited for, until its partner answers the newest sample again.
One clock: each pass, every vehicle that is not held sends what is due; when no awaited
vehicle waits any more, they all step one physics step and the world is judged. When no
vehicle is awaited (every partner silent), the steps are paced on the wall clock.

Decision: a held vehicle's time starts at its controller's first setpoint, so every vehicle
flies as it flies alone in lockstep (its streams' phases included: a vehicle whose time ran
while its controller set its stream rates would sample them at other steps), and the world
holds vehicles whose boot times differ, as a real fleet powered on one by one does.
"""
from __future__ import annotations

from mavlink_bridge.link import mavlink2 as mavlink

from sitl_plant.autopilot.clock import BEACON_IDS


BEACON_PERIOD_S = 0.05       # a held vehicle's sample again, as alone (clock.Pacer)


class FleetLockstep:
    """``iteration()``: one pass of the fleet's lockstep loop (``fleet``: a ``Fleet``)."""

    def __init__(self, fleet, clock):
        self.fleet, self.clock = fleet, clock
        self.paced: tuple[float, int] | None = None       # (wall, step) while nobody is awaited
        self.beaconed: dict[int, float] = {}

    @staticmethod
    def held(srv) -> bool:
        """Its time stands still: a lockstep run waiting now, and no setpoint from its partner yet."""
        return srv.pacer.lockstep and srv.lockstep_now() and not srv.pacer.partner_seen

    @staticmethod
    def awaits(srv) -> bool:
        """Whether the fleet waits for ``srv``'s setpoints now."""
        p = srv.pacer
        return p.lockstep and not p.degraded and srv.lockstep_now() and p.partner_seen

    def iteration(self) -> None:
        fleet = self.fleet
        live = [k for k, s in enumerate(fleet.servers) if not self.held(s)]
        for k, srv in enumerate(fleet.servers):
            if k not in live:
                self.hold(k, srv)
        waiting = [fleet.servers[k] for k in live if fleet.servers[k].pacer.waiting_ms is not None]
        if not waiting:
            for k in live:
                srv = fleet.servers[k]
                if srv.send_streams() and self.awaits(srv):
                    srv.pacer.waiting_ms, srv.pacer.wait_started = srv.samples.last_sample_ms, self.clock.now()
            if any(fleet.servers[k].pacer.waiting_ms is not None for k in live):
                return
            self.step(live)
            return
        fleet.poll(0.05)
        for srv in waiting:
            self.judge_wait(srv)
        if not any(fleet.servers[k].pacer.waiting_ms is not None for k in live):
            self.step(live)

    def hold(self, k: int, srv) -> None:
        """A held vehicle: stepped alone up to its first sample, then that sample re-sent."""
        p = srv.pacer
        if p.waiting_ms is None:
            if srv.send_streams():
                p.waiting_ms, p.wait_started = srv.samples.last_sample_ms, self.clock.now()
            else:
                self.fleet.step_vehicle(k)
            return
        if self.clock.now() - self.beaconed.get(k, -1e9) >= BEACON_PERIOD_S:
            srv.beacon(BEACON_IDS)
            srv.keep_alive()
            self.beaconed[k] = self.clock.now()

    def judge_wait(self, srv) -> None:
        """An awaited vehicle still waiting: fallen back to real time if its partner has been
        silent for ``lockstep_wait_s``."""
        p = srv.pacer
        if p.waiting_ms is None:
            return
        if not self.awaits(srv):
            p.waiting_ms = None
        elif self.clock.now() - p.wait_started >= p.wait_s:
            srv.poll(0.0)              # what arrived while this process was descheduled counts
            if p.waiting_ms is None:
                return
            srv.count.lockstep_missed += 1
            p.degraded, p.waiting_ms = True, None
            if srv.commander.armed:
                p.fallbacks_in_flight += 1
                srv.statustext(mavlink.MAV_SEVERITY_WARNING, "Lockstep partner silent: running in real time")

    def step(self, live: list) -> None:
        """The vehicles not held one physics step, the world judged; paced on the wall clock
        while none is awaited."""
        fleet = self.fleet
        if not live:
            fleet.poll(BEACON_PERIOD_S)
            return
        if any(self.awaits(fleet.servers[k]) for k in live):
            self.paced = None
        else:
            if self.paced is None:
                self.paced = (self.clock.now(), fleet.servers[live[0]].plant.steps)
            wall0, step0 = self.paced
            fleet.poll(wall0 + (fleet.servers[live[0]].plant.steps + 1 - step0) / fleet.phys_hz - self.clock.now())
        for k in live:
            fleet.step_vehicle(k)
        fleet.judge()
        if fleet.servers[live[0]].plant.steps % 10 == 0:      # commands also get in between samples
            fleet.poll(0.0)
