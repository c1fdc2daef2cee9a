"""One UDP endpoint of the SITL: its socket, its own MAVLink codec, its stream schedule and the
address it sends to. Outgoing messages are queued and leave as one datagram per ``flush``
(as PX4 packs a mavlink iteration's messages), so a sample's position and attitude arrive
together."""
from __future__ import annotations

import socket

from mavlink_bridge.link import codec, setup_signing

from .streams import StreamSchedule

MAX_DATAGRAM = 1200       # bytes; more queued messages go out in the next datagram


class UdpEndpoint:
    def __init__(self, name: str, local_port: int, remote, streams: dict, sysid: int, compid: int,
                 phys_hz: float, signing_key: bytes | None, link_id: int = 0,
                 stream_timestamps: dict | None = None):
        self.name = name
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)   # bursts are not lost
        self.sock.bind(("127.0.0.1" if remote and remote[0].startswith("127.") else "0.0.0.0", local_port))
        self.sock.setblocking(False)
        self.remote = remote
        self.out = bytearray()
        self.mav = codec(sysid, compid)
        self.signing = signing_key is not None
        if self.signing:
            setup_signing(self.mav, signing_key, link_id, stream_timestamps)
        self.schedule = StreamSchedule(streams, phys_hz)

    def send(self, msg) -> None:
        """Queue a message; ``flush`` sends the queue as one datagram."""
        data = msg.pack(self.mav)
        if len(self.out) + len(data) > MAX_DATAGRAM:
            self.flush()
        self.out += data

    def flush(self) -> None:
        if not self.out:
            return
        data, self.out = bytes(self.out), bytearray()
        if self.remote is None:
            return
        try:
            self.sock.sendto(data, self.remote)
        except OSError:
            pass      # nobody listening (ICMP refused): UDP, so nothing to do

    def close(self) -> None:
        self.sock.close()
