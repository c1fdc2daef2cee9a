"""N vehicles in one SITL process, on one clock, in one world (``gvac sitl --vehicles N``:
docs/fleet.md).

``Fleet`` runs N of the per-vehicle servers (``server.SitlServer``, each built on its instance's
ports, system id and spawn point by ``instances.with_instance``: its own commander, onboard
loops, streams, parameters, counters and signing) on one clock — the wall clock, or in
lockstep ``fleet_clock.FleetLockstep``, each vehicle waiting for its own setpoint: every
physics step, each vehicle's plant steps, then the world is judged, then each vehicle sends
what is due; one select waits on every vehicle's sockets and hands each datagram to the
vehicle whose socket it came to. The per-vehicle plants (the scalar ``Plant`` the servers
fly) step one after the other in this loop: the batch plant (``sitl_plant.physics.batch``)
does not step them yet (decision: not shown bit-equal to the scalar plant here).

One world (``World``): each vehicle's position, local to its own home, is put into the first
vehicle's frame (``instances.world_ned``); two vehicles whose centres are closer than the
sum of their rotor-tip radii collide: both fall (their rotors stop for good, as broken
propellers would: ``Fleet.step_vehicle``), the collision is logged with its time, the pair's
system ids and the distance, told to both (STATUSTEXT CRITICAL), and counted; the minimum
separation over the run (time and pair) is reported in the stats.

Decisions: the rotor-tip radius of a vehicle is ``rotor_tip_radius_m``: the arm length plus the
largest propeller an X frame of that arm carries without two adjacent discs overlapping (they
are arm·√2 apart, so a radius of arm/√2): arm · (1 + 1/√2), 0.341 m for the article's 0.2 m arm.
"""
from __future__ import annotations

import itertools
import json
import math
import select
from dataclasses import dataclass, field
from pathlib import Path

from mavlink_bridge.link import mavlink2 as mavlink

from sitl_plant.autopilot.clock import MAX_BEHIND_STEPS, WallClock
from sitl_plant.autopilot.fleet_clock import FleetLockstep
from sitl_plant.autopilot.instances import world_ned


def rotor_tip_radius_m(vehicle) -> float:
    """Centre to rotor tip [m]: the arm plus the largest propeller radius that fits (arm/√2)."""
    return vehicle.arm_length_m * (1.0 + 1.0 / math.sqrt(2.0))


@dataclass
class Collision:
    t_s: float
    pair: tuple[int, int]            # the two vehicles' system ids
    distance_m: float                # between their centres


@dataclass
class World:
    """Where the vehicles are in one frame: collisions and the minimum separation."""
    homes: list                      # each vehicle's home (lat, lon [deg], alt AMSL [m])
    radii_m: list                    # each vehicle's rotor-tip radius [m]
    ids: list                        # each vehicle's system id
    origin: tuple = None             # the world frame's home (default: the first vehicle's)
    collisions: list = field(default_factory=list)
    min_separation: tuple | None = None    # (distance [m], t [s], pair of system ids)

    def __post_init__(self):
        if self.origin is None:
            self.origin = tuple(self.homes[0])

    def judge(self, t_s: float, local_positions) -> list[Collision]:
        """The vehicles' local NED positions [m] at ``t_s``: the new collisions (each pair once)."""
        world = [world_ned(p, h, self.origin) for p, h in zip(local_positions, self.homes)]
        met = {c.pair for c in self.collisions}
        new = []
        for i, j in itertools.combinations(range(len(world)), 2):
            d = math.dist(world[i], world[j])
            pair = (self.ids[i], self.ids[j])
            if self.min_separation is None or d < self.min_separation[0]:
                self.min_separation = (d, t_s, pair)
            if d < self.radii_m[i] + self.radii_m[j] and pair not in met:
                new.append(Collision(t_s, pair, d))
        self.collisions.extend(new)
        return new

    def stats(self) -> dict:
        d, t, pair = self.min_separation if self.min_separation else (None, None, None)
        return {"min_separation_m": d, "min_separation_t_s": t, "min_separation_pair": pair,
                "collisions": [{"t_s": c.t_s, "pair": list(c.pair), "distance_m": c.distance_m}
                               for c in self.collisions]}


class Fleet:
    """N ``SitlServer``s on one clock in one world."""

    def __init__(self, servers: list, say=print, clock=WallClock, stats_out: Path | None = None):
        rates = {s.phys_hz for s in servers}
        if len(rates) != 1:
            raise ValueError(f"a fleet steps on one clock: every vehicle at one physics rate, got {sorted(rates)}")
        self.servers, self.say, self.clock, self.stats_out = servers, say, clock, stats_out
        self.phys_hz = rates.pop()
        self.world = World([s.opt.home for s in servers], [rotor_tip_radius_m(s.plant.vehicle) for s in servers],
                           [s.opt.system_id for s in servers])
        self.fallen: set[int] = set()       # indices of the vehicles whose rotors stopped
        self.stop = False

    # ------------------------------------------------------------------ one step
    def step_vehicle(self, k: int) -> None:
        """Vehicle ``k``'s physics step, as its server's, with its rotors stopped once fallen."""
        srv = self.servers[k]
        srv.onboard.control(srv.setpoint)
        if k in self.fallen:
            srv.plant.command_rotors((0.0, 0.0, 0.0, 0.0))
        srv.plant.step()
        srv.commander.update(srv.plant.landed)

    def step(self) -> None:
        """Every vehicle one physics step, the world judged, then what is due sent."""
        for k in range(len(self.servers)):
            self.step_vehicle(k)
        self.judge()
        for srv in self.servers:
            srv.send_streams()

    def judge(self) -> None:
        t = max(s.t for s in self.servers)      # the world's: the earliest-booted vehicle's time
        for c in self.world.judge(t, [s.plant.true_state().p_ned_m for s in self.servers]):
            index = {s.opt.system_id: k for k, s in enumerate(self.servers)}
            self.say(f"[fleet t={t:7.3f}] collision: systems {c.pair[0]} and {c.pair[1]}, centres "
                     f"{c.distance_m:.3f} m apart: both fall")
            for me, other in (c.pair, c.pair[::-1]):
                self.fallen.add(index[me])
                self.servers[index[me]].statustext(mavlink.MAV_SEVERITY_CRITICAL,
                                                   f"Collision with system {other}: rotors stopped")

    # ------------------------------------------------------------------ sockets
    def poll(self, timeout: float) -> None:
        """Wait up to ``timeout`` [s] on every vehicle's sockets; each datagram to its vehicle."""
        owner = {}
        for srv in self.servers:
            srv.flush()
            for link in srv.links:
                for s in link.sockets():
                    owner[s] = (srv, link)
        try:
            ready, _, _ = select.select(list(owner), [], [], max(0.0, timeout))
        except InterruptedError:
            return
        for s in ready:
            srv, link = owner[s]
            for _ in range(256 if link.stream is False else 1):
                if not srv.read_one(link, s):
                    break

    # ------------------------------------------------------------------ the run
    def run(self) -> None:
        for srv in self.servers:
            srv.say("[sitl] " + srv.personality.describe(srv.links, srv.opt))
            srv.send_heartbeats()
        lock = FleetLockstep(self, self.clock) if any(s.opt.lockstep for s in self.servers) else None
        self.say(f"[fleet] {len(self.servers)} vehicles, {'lockstep' if lock else 'real time'}, "
                 f"physics {self.phys_hz:.0f} Hz")
        try:
            wall0, step0 = self.clock.now(), self.servers[0].plant.steps
            while not self.stop and not any(s._should_stop() for s in self.servers):
                if lock is not None:
                    lock.iteration()
                else:
                    wall0, step0 = self.iteration(wall0, step0)
        finally:
            self.close()

    def iteration(self, wall0: float, step0: int) -> tuple[float, int]:
        """The steps due by now on the wall clock (as ``clock.Pacer.realtime_iteration``)."""
        steps = self.servers[0].plant.steps
        behind = step0 + int((self.clock.now() - wall0) * self.phys_hz + 1e-6) - steps
        if behind > MAX_BEHIND_STEPS:
            for srv in self.servers:
                srv.count.realtime_overruns += 1
            wall0, step0, behind = self.clock.now(), steps, 1
        for _ in range(max(0, behind)):
            self.step()
            self.poll(0.0)
        next_wall = wall0 + (self.servers[0].plant.steps + 1 - step0) / self.phys_hz
        self.poll(next_wall - self.clock.now())
        return wall0, step0

    def stats(self) -> dict:
        mode = "lockstep" if any(s.opt.lockstep for s in self.servers) else "realtime"
        world_t = max(s.t for s in self.servers)
        # each vehicle's clock behind the world's (lockstep: it booted later; constant once booted)
        behind = {str(s.opt.system_id): world_t - s.t for s in self.servers}
        return {"mode": mode, "vehicles": {str(s.opt.system_id): s.stats() for s in self.servers},
                "world": {**self.world.stats(), "t_s": world_t, "clock_behind_s": behind}}

    def close(self) -> None:
        if self.stats_out is not None:
            Path(self.stats_out).write_text(json.dumps(self.stats(), indent=2) + "\n")
        for srv in self.servers:
            srv.close()
        ms = self.world.min_separation
        if ms is not None:
            self.say(f"[fleet] minimum separation {ms[0]:.3f} m (systems {ms[2][0]} and {ms[2][1]}, "
                     f"t={ms[1]:.3f} s); {len(self.world.collisions)} collision(s)")
