"""The formation relay's sockets and loop (``formation_relay.Relay`` is the pure part).

``RelayLinks``: one UDP socket (bound on 127.0.0.1, a free port unless given) where every
vehicle's ground-station link sends — each system's address learnt from what it sends, and
the HEARTBEAT and commands sent back there, as a ground station answers — and one UDP socket
per follower, sending its setpoints to that follower's ``--setpoints udpin:`` port (or to an
impairment proxy in front of it). What a follower's controller sends back (its HEARTBEAT,
the vehicle's LOCAL_POSITION_NED) is read and counted, not used.

``run_relay(relay, links, stop)``: until ``stop`` is set, what arrives goes through the relay
and the setpoints out; once a second (``clock``: injected), a HEARTBEAT to each vehicle and,
until acknowledged, the leader's rate request. When the leader is silent nothing is sent:
the followers' setpoints go stale (gvac.offboard.setpoints). Tests inject the links and the clock.
"""
from __future__ import annotations

import select
import socket
import time

from mavlink_bridge.link import codec, mavlink2 as mavlink, reset_parser

from gvac.offboard.formation_relay import RELAY_COMPID, RELAY_SYSID, encode_setpoint

BEAT_S = 1.0


class RelayLinks:
    """The relay's UDP sockets (module docstring); ``targets``: {system id: (host, port)}."""

    def __init__(self, targets: dict, ground_port: int = 0, host: str = "127.0.0.1"):
        self.mav = codec(RELAY_SYSID, RELAY_COMPID)
        self.ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.ground.bind((host, ground_port))
        self.ground.setblocking(False)
        self.port = self.ground.getsockname()[1]
        self.out = {}
        for sysid, addr in targets.items():
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.connect(addr)
            s.setblocking(False)
            self.out[sysid] = s
        self.addr: dict[int, tuple] = {}          # each system's ground link, as heard
        self.counts = {"datagrams": 0, "bad_data": 0, "from_followers": 0, "send_failed": 0}

    def receive(self, timeout_s: float) -> list:
        """What the vehicles sent within ``timeout_s`` (parsed); the followers' links drained."""
        ready, _, _ = select.select([self.ground, *self.out.values()], [], [], max(0.0, timeout_s))
        msgs = []
        for s in ready:
            while True:
                try:
                    data, addr = s.recvfrom(65536)
                except (BlockingIOError, ConnectionRefusedError):
                    break
                if s is not self.ground:
                    self.counts["from_followers"] += 1
                    continue
                self.counts["datagrams"] += 1
                msgs.extend(self._parse(data, addr))
        return msgs

    def _parse(self, data: bytes, addr) -> list:
        try:
            got = self.mav.parse_buffer(data) or []
        except mavlink.MAVError:
            got = [None]
        reset_parser(self.mav)              # a datagram is parsed on its own
        good = [m for m in got if m is not None and m.get_type() != "BAD_DATA"]
        self.counts["bad_data"] += len(got) - len(good)
        for m in good:
            self.addr[m.get_srcSystem()] = addr
        return good

    def _send(self, sock_or_addr, msg) -> None:
        data = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        try:
            if isinstance(sock_or_addr, tuple):
                self.ground.sendto(data, sock_or_addr)
            else:
                sock_or_addr.send(data)
        except OSError:                    # a follower's controller gone: counted, never fatal
            self.counts["send_failed"] += 1

    def send_setpoint(self, sp) -> None:
        self._send(self.out[sp.target_system], encode_setpoint(self.mav, sp))

    def send_command(self, sysid: int, command: int, params) -> None:
        if sysid in self.addr:
            self._send(self.addr[sysid], self.mav.command_long_encode(sysid, 1, command, 0, *params))

    def send_heartbeats(self) -> None:
        for addr in self.addr.values():
            self._send(addr, self.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                                       0, 0, mavlink.MAV_STATE_ACTIVE))

    def close(self) -> None:
        for s in (self.ground, *self.out.values()):
            s.close()


def run_relay(relay, links, stop, clock=time.monotonic, poll_s: float = 0.02) -> None:
    """The relay's loop (module docstring); ``stop``: a ``threading.Event`` (or anything with
    ``is_set()``)."""
    next_beat = clock()
    while not stop.is_set():
        now = clock()
        if now >= next_beat:
            next_beat = now + BEAT_S
            links.send_heartbeats()
            req = relay.rate_request()
            if req is not None:
                links.send_command(req[0], mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, req[1])
        for msg in links.receive(poll_s):
            for sp in relay.take(msg):
                links.send_setpoint(sp)
