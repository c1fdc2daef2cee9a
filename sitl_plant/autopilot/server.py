"""The SITL's MAVLink server: the plant behaves like a PX4 SITL vehicle on the wire (SPEC §6),
or, with ``autopilot="ardupilot"``, like ArduCopter's SITL. What differs between the two is
the personality's (``personality``: ``px4.Px4Personality``, ``arducopter.ArduCopterPersonality``);
this server is shared and never asks which one it runs.

One thread, one loop, composed of PX4's seams:
- ``commander``: arming, modes, failsafe, land detector (pure, sim time);
- ``onboard``: the loops that drive the mixer in each mode;
- ``streams``: which telemetry goes out when, and its encoding;
- ``intake``: every datagram parsed, validated and counted; only what passes is applied;
- ``clock``: lockstep or real-time pacing, and the latency bookkeeping, on an injected clock;
- ``endpoint``: the sockets: the personality's links (PX4: the UDP offboard link; ArduPilot:
  TCP SERIAL1 5762, the companion computer's, and SERIAL0 5760) and UDP out to a ground
  station (14550).

Each physics step: the onboard loops pick what drives the mixer, the plant steps, the
commander runs (offboard loss → hold → land, landing detection, auto-disarm), then the
streams due at the new time are sent. Between steps the sockets are polled.
"""
from __future__ import annotations

import gc
import json
import select
from dataclasses import dataclass
from pathlib import Path

from flight_common.px4_loops import Px4Gains
from mavlink_bridge.link import mavlink2 as mavlink, signed
from mavlink_bridge.messages import Limits

from sitl_plant.autopilot.arducopter import ArduCopterPersonality
from sitl_plant.autopilot.clock import Pacer, SampleBook, WallClock
from sitl_plant.autopilot.commander import CommanderSettings
from sitl_plant.autopilot.commands import CommandHandling
from sitl_plant.autopilot.endpoint import UdpEndpoint
from sitl_plant.autopilot.gcs import GroundProtocols
from sitl_plant.autopilot.intake import Counters
from sitl_plant.autopilot.px4 import Px4Personality
from sitl_plant.autopilot.streams import SAMPLE_ID, Telemetry
from sitl_plant.physics.plant import Plant

PERSONALITIES = {p.name: p for p in (Px4Personality, ArduCopterPersonality)}


@dataclass
class SitlOptions:
    """How the SITL process meets the world (ports, ids, clocks, failsafe timings)."""
    offboard_remote: tuple[str, int] = ("127.0.0.1", 14540)
    offboard_local_port: int = 14580
    gcs_remote: tuple[str, int] | None = ("127.0.0.1", 14550)
    gcs_local_port: int = 18570
    system_id: int = 1
    component_id: int = 1
    lockstep: bool = False
    lockstep_wait_s: float = 0.5
    lockstep_spin_s: float = 0.0        # busy-wait this long for a setpoint before sleeping
    loss_timeout_s: float = 1.0          # PX4 COM_OF_LOSS_T
    disarm_after_land_s: float = 2.0     # PX4 COM_DISARM_LAND
    stream_live_s: float = 0.5           # a setpoint this recent makes the stream "live"
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)   # PX4 SITL's default
    autopilot: str = "px4"               # a key of PERSONALITIES: "px4" or "ardupilot"
    serial0_port: int = 5760             # ArduPilot: TCP SERIAL0 (a ground station)
    serial1_port: int = 5762             # ArduPilot: TCP SERIAL1 (the companion computer)
    refuse_message_interval: bool = False    # SET_MESSAGE_INTERVAL ACKed DENIED: default rates stay
    px4_version: tuple[int, int, int] = (1, 13, 3)   # the PX4 personality's AUTOPILOT_VERSION
    signing_key: bytes | None = None
    stats_out: Path | None = None
    max_sim_time_s: float | None = None
    verbose: bool = False

    def commander_settings(self) -> CommanderSettings:
        return CommanderSettings(self.loss_timeout_s, self.disarm_after_land_s,
                                 self.stream_live_s, self.home[2])


LATCH_MATCHES = 3          # sample-stamped setpoints in a row that make a sender's stamps trusted


def personality_of(options: SitlOptions):
    """The personality named by ``options.autopilot`` (ValueError naming the choices)."""
    if options.autopilot not in PERSONALITIES:
        raise ValueError(f"autopilot must be one of {', '.join(PERSONALITIES)}, got {options.autopilot!r}")
    return PERSONALITIES[options.autopilot].from_options(options)


class SitlServer(CommandHandling):
    def __init__(self, plant: Plant, options: SitlOptions, gains: Px4Gains = Px4Gains(),
                 log=print, clock=WallClock):
        """``clock``: now() [s] and sleep(dt) of the pacing and the wall-time timers."""
        self.plant, self.opt, self.clock = plant, options, clock
        self.log = log if options.verbose else (lambda *a, **k: None)
        self.say = log
        self.phys_hz = 1.0 / plant.dt
        self.personality = personality_of(options)
        self.limits = Limits(plant.vehicle.thrust_max_n, plant.vehicle.torque_max_nm)
        self.links = self._open_links()
        self.count = Counters()
        self._build_vehicle(gains)
        self.samples = SampleBook(clock)
        self.pacer = Pacer(self, options.lockstep, options.lockstep_wait_s, options.lockstep_spin_s,
                           self.phys_hz, clock)
        self.setpoint = None                 # the newest valid offboard setpoint
        self.setpoint_stamp_us: int | None = None
        # senders (system, component) that stamp setpoints with our samples' time: the number
        # of their setpoints in a row that matched a sample (LATCH_MATCHES: latched for good)
        self.stamp_matches: dict[tuple[int, int], int] = {}
        self._owner_t: float | None = None   # sim time of the last setpoint applied by stamp
        self._hb_wall = 0.0
        self._hb_step = -10**9
        self._last_reject_report = (0.0, 0)
        self._after_ack: list = []
        self._refused_said: set = set()
        self.stop = False

    def _open_links(self) -> list:
        """The personality's links (the offboard link first), then the UDP ground-station link;
        one signing timestamp table for every link: no cross-link replay."""
        o = self.opt
        stamps: dict = {}
        ids = (o.system_id, o.component_id, self.phys_hz, o.signing_key)
        links = self.personality.links(o, ids, stamps)
        if o.gcs_remote is not None:
            links.append(UdpEndpoint("gcs", o.gcs_local_port, o.gcs_remote, self.personality.gcs_streams,
                                     *ids, len(links), stamps))
        return links

    def _build_vehicle(self, gains: Px4Gains) -> None:
        """The personality's commander, onboard loops, parameters and intake; the telemetry
        and the ground-station protocols over them."""
        pers, o, plant = self.personality, self.opt, self.plant
        hooks = dict(now=lambda: plant.t, where=plant.true_state, text=self.statustext, announce=self._announce)
        self.commander = pers.commander(o.commander_settings(), hooks)
        self.onboard = pers.onboard(plant, gains, self.commander)
        self.params = pers.params(self.commander, self.onboard, o.system_id)
        self.intake = pers.intake(self.count, o, self.limits, self.commander)
        self.telemetry = Telemetry(plant, self.commander, self.onboard, o.home, self.limits, pers)
        self.gcs = GroundProtocols(self.params, self.count, self.log, pers,
                                   home=lambda: self.telemetry.global_position((0.0, 0.0, 0.0)),
                                   steps=lambda: plant.steps, phys_hz=self.phys_hz,
                                   refuse_rates=o.refuse_message_interval, now=self.clock.now)
        self.intake.gcs_kinds = self.gcs.kinds

    # ------------------------------------------------------------------ helpers
    @property
    def t(self) -> float:
        return self.plant.t

    def time_ms(self) -> int:
        return int(round(self.plant.t * 1000.0))

    def lockstep_now(self) -> bool:
        """Whether lockstep waits for setpoints now: the personality's answer (PX4: but while
        armed in a mode of its own; ArduCopter: while GUIDED flies attitude targets or awaits
        the first one)."""
        return self.personality.lockstep_now(self.commander)

    def counting(self) -> bool:
        """Samples count for latency and misses while armed in OFFBOARD."""
        return self.commander.armed and self.commander.offboard

    def broadcast(self, msg) -> None:
        for link in self.links:
            link.send(msg)

    def statustext(self, severity: int, text: str) -> None:
        self.say(f"[sitl t={self.t:7.3f}] {text}")
        self.broadcast(self.links[0].mav.statustext_encode(severity, text.encode()[:50], 0, 0))

    def _announce(self) -> None:
        """The commander changed armed state or mode: say so, and send HEARTBEATs now."""
        c = self.commander
        self.log(f"[sitl t={self.t:7.3f}] {'armed' if c.armed else 'disarmed'}, mode {c.mode_name()}")
        self.send_heartbeats()

    # ------------------------------------------------------------------ outgoing
    def send_heartbeats(self) -> None:
        for link in self.links:
            link.send(self.telemetry.heartbeat(link.mav))
        self._hb_wall = self.clock.now()
        self._hb_step = self.plant.steps

    def keep_alive(self) -> None:
        """What is due on the wall clock: the heartbeat after 1 s of silence, a mission
        request that went unanswered."""
        if self.clock.now() - self._hb_wall >= 1.0:
            self.send_heartbeats()
        self.gcs.tick()

    def send_streams(self) -> bool:
        """Send what is due now; True if the offboard link sent its lockstep sample."""
        step = self.plant.steps
        sampled = False
        for link in self.links:
            for mid in link.schedule.take_due(step):
                for msg in self.telemetry.messages(link.mav, mid):
                    link.send(msg)
                if mid == SAMPLE_ID and link is self.links[0]:
                    sampled = True
        if sampled:
            self.samples.sent(self.time_ms(), self.counting())
        if step - self._hb_step >= self.phys_hz:       # 1 Hz of sim time, or of wall time
            self.send_heartbeats()
        else:
            self.keep_alive()
        self.flush()
        return sampled

    def beacon(self, ids) -> None:
        """The current sample again on the offboard link (lockstep, while waiting)."""
        link = self.links[0]
        for mid in ids:
            for msg in self.telemetry.messages(link.mav, mid):
                link.send(msg)

    def flush(self) -> None:
        for link in self.links:
            link.flush()

    # ------------------------------------------------------------------ incoming
    def read_one(self, link, sock=None) -> bool:
        """Handle one waiting datagram (or TCP read) of ``link`` on ``sock`` (its data socket
        by default) and send its replies; False if nothing was read."""
        got = link.receive(sock if sock is not None else link.sockets()[-1])
        if got is None:
            return False
        self.on_datagram(link, *got)
        link.flush()               # ACKs and replies at once
        return True

    def poll(self, timeout: float) -> None:
        self.flush()               # what is queued goes out before we wait
        owner = {s: link for link in self.links for s in link.sockets()}
        try:
            ready, _, _ = select.select(list(owner), [], [], max(0.0, timeout))
        except InterruptedError:
            return
        for s in ready:
            for _ in range(256 if owner[s].stream is False else 1):
                if not self.read_one(owner[s], s):
                    break

    def on_datagram(self, link, data: bytes, addr) -> None:
        peer = False
        for msg in self.intake.parse(link, data):
            if self.on_message(link, msg) and msg.get_type() == "HEARTBEAT":
                # a link's peer: the one that announces itself with a HEARTBEAT, which on a
                # signed link must be signed (heartbeats may come unsigned, as on PX4, but an
                # unsigned one must not redirect the telemetry)
                if not link.signing or signed(msg):
                    peer = True
                elif addr != link.remote:
                    self.count.peer_refused += 1
        if peer:
            link.remote = addr
            self.personality.peer_heard(self.commander)
        self.report_rejects()

    def on_message(self, link, msg) -> bool:
        """Handle one parsed message; False if it was rejected (counted)."""
        verdict, payload = self.intake.classify(msg)
        if verdict in ("ignored", "unsupported"):
            return True
        if verdict == "refused":             # as the autopilot ignores it: no ACK, said once
            if payload not in self._refused_said:
                self._refused_said.add(payload)
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, payload)
            return True
        if verdict == "command":
            return self.on_command(link, msg)
        if verdict == "setpoint":
            return self.on_setpoint(*payload, (msg.get_srcSystem(), msg.get_srcComponent()))
        if verdict == "gcs":
            return self.gcs.handle(link, msg)
        if verdict == "set_mode":
            return self.on_set_mode(link, msg)
        if verdict == "timesync":
            self.on_timesync(link, payload)
            return True
        if payload:                          # a setpoint dropped as invalid
            self.log(f"[sitl] dropped: {payload}")
            self.personality.setpoint_dropped(self.commander, msg)
        return False

    def on_setpoint(self, sp, stamp_us: int, sender=(0, 0)) -> bool:
        """The newest setpoint wins, for a sender that stamps its setpoints with the sample they
        answer (as ``gvac offboard`` and any lockstep partner do: three setpoints in a row whose
        stamps are samples' tell): one stamped after the newest sample sent is invalid (False:
        counted as rejected, releases no lockstep wait); one stamped at or before the one
        applied is not applied (an exact repeat counts as ``duplicate``, anything else as
        ``reordered``: late, or overtaken on the link). While such a sender streams, another
        sender's setpoints are judged by the same stamps (a stranger cannot slip one in); when
        none does, setpoints apply in the order they arrive, as PX4 applies them (clients stamp
        0 or their own clock)."""
        c = self.count
        newest_ms = self.samples.last_sample_ms
        n = self.stamp_matches.get(sender, 0)
        if n < LATCH_MATCHES:
            sample = stamp_us % 1000 == 0 and stamp_us // 1000 in self.samples.sample_wall
            n = self.stamp_matches[sender] = n + 1 if sample else 0
        # while a stamped sender streams (a setpoint of its within stream_live_s), it owns the
        # setpoint: everyone's is judged by its stamps; once it is quiet, others get arrival order
        owned = self._owner_t is not None and self.t - self._owner_t <= self.opt.stream_live_s
        judged = n >= LATCH_MATCHES or owned
        if not judged:
            c.in_arrival_order += 1
        elif stamp_us > 1000 * (newest_ms if newest_ms is not None else self.time_ms()):
            c.from_future += 1
            self.log(f"[sitl] setpoint stamped {stamp_us} µs, after the newest sample: dropped")
            return False
        elif self.setpoint_stamp_us is not None and stamp_us <= self.setpoint_stamp_us:
            if stamp_us == self.setpoint_stamp_us and sp == self.setpoint:
                c.duplicate += 1
            else:
                c.reordered += 1
            return True
        stamp_ms = stamp_us // 1000
        self.commander.setpoint_received()
        self.pacer.setpoint(stamp_ms, newest_ms)
        self.samples.answer(stamp_ms, self.counting())
        self.setpoint = sp
        if n >= LATCH_MATCHES:          # only a trusted stamp sets the bar for the next one
            self.setpoint_stamp_us = stamp_us
            self._owner_t = self.t
        if self.commander.offboard:
            c.setpoints_applied += 1
        else:
            c.setpoints_not_offboard += 1
        return True

    def on_timesync(self, link, msg) -> None:
        """As PX4: a request (tc1 = 0) is answered with tc1 = this vehicle's time [ns] (sim
        time since boot, the clock of every stamp it sends) and the request's ts1; answers
        to requests of ours (tc1 ≠ 0) do not arise, since this SITL sends none."""
        if msg.tc1 != 0:
            return
        self.count.timesync += 1
        link.send(link.mav.timesync_encode(int(round(self.t * 1e9)), msg.ts1))

    def report_rejects(self) -> None:
        n = self.count.rejected
        last_wall, last_n = self._last_reject_report
        now = self.clock.now()
        if n > last_n and now - last_wall >= 1.0:
            c = self.count
            self.statustext(mavlink.MAV_SEVERITY_WARNING,
                            f"Rejected {n} msgs: bad {c.malformed} sig {c.bad_signature} "
                            f"unk {c.unknown_message} tgt {c.wrong_target} val {c.invalid_field}")
            self._last_reject_report = (now, n)

    # ------------------------------------------------------------------ flight
    def physics_step(self) -> None:
        self.onboard.control(self.setpoint)
        self.plant.step()
        self.commander.update(self.plant.landed)

    def _should_stop(self) -> bool:
        return self.stop or (self.opt.max_sim_time_s is not None and self.t >= self.opt.max_sim_time_s)

    def run(self) -> None:
        head = f"[sitl] {'lockstep' if self.opt.lockstep else 'real time'}, physics {self.phys_hz:.0f} Hz; "
        self.say(head + self.personality.describe(self.links, self.opt))
        if self.opt.refuse_message_interval:
            self.say("[sitl] SET_MESSAGE_INTERVAL is refused (DENIED): streams stay at their default rates")
        self.send_heartbeats()
        # a real-time loop: move what exists now out of the collector's way, collect rarely
        gc.freeze()
        gc.set_threshold(50_000, 50, 100)
        try:
            self.pacer.run(self._should_stop)
        finally:
            self.close()

    def stats(self) -> dict:
        c = self.commander
        return {"mode": "lockstep" if self.opt.lockstep else "realtime", "sim_time_s": self.t,
                **self.samples.stats(), "counters": self.count.as_dict(), "rejected": self.count.rejected,
                "lockstep_fallbacks_in_flight": self.pacer.fallbacks_in_flight,
                "armed": c.armed, "flight_mode": c.mode_name(), "failsafe": c.failsafe}

    def close(self) -> None:
        self.flush()
        if self.opt.stats_out is not None:
            Path(self.opt.stats_out).write_text(json.dumps(self.stats(), indent=2) + "\n")
        for link in self.links:
            link.close()
        self.say(f"[sitl] stopped at t={self.t:.3f} s; rejected {self.count.rejected} messages")
