"""What the offboard process receives: decoded, counted by kind, and logged to the .tlog.

The .tlog holds both directions, each message behind its 64-bit µs timestamp (as QGC
writes); pymavlink's UDP link does not log what it receives, so ``recv`` does. Frames of ids
the process does not use are not decoded: their bytes go straight into the .tlog.
"""
from __future__ import annotations

import select
import struct
import time
from collections import deque
from pathlib import Path

from mavlink_bridge.link import receive
from mavlink_bridge.messages import bad_data_kind, is_unknown_id


class Inbox:
    def __init__(self, conn, wanted: frozenset, tlog: Path | None = None, spin_s: float = 0.0):
        self.conn, self.wanted, self.spin_s = conn, wanted, spin_s
        self._queue: deque = deque()
        # decoded messages; frames of ids not used (logged, not decoded); undecodable frames
        # by kind; then what the process itself refused (another source, invalid telemetry,
        # datagrams from another address than the autopilot's once it is known)
        self.rx = {"messages": 0, "not_decoded": 0, "malformed": 0, "bad_signature": 0,
                   "unknown_message": 0, "wrong_source": 0, "invalid_telemetry": 0,
                   "stray_datagrams": 0}
        self.tlog = open(tlog, "wb") if tlog is not None else None
        if self.tlog is not None:
            conn.mav.set_send_callback(self.log)

    def log(self, msg) -> None:
        if self.tlog is not None and msg.get_type() != "BAD_DATA":
            self.tlog.write(struct.pack(">Q", int(time.time() * 1.0e6) & ~3) + msg.get_msgbuf())

    def _stray(self, addr) -> None:
        self.rx["stray_datagrams"] += 1

    def _junk(self) -> None:
        self.rx["malformed"] += 1

    def _log_raw(self, data: bytes) -> None:
        self.rx["not_decoded"] += 1
        if self.tlog is not None:
            self.tlog.write(struct.pack(">Q", int(time.time() * 1.0e6) & ~3) + data)

    def backlog(self) -> bool:
        """Messages received and not handed out yet, or datagrams waiting in the socket."""
        if self._queue:
            return True
        try:
            return bool(select.select([self.conn.port], [], [], 0.0)[0])
        except (AttributeError, OSError, ValueError):
            return False

    def recv(self, timeout: float):
        """The next decoded message (or None after ``timeout``), logged to the .tlog; frames
        that could not be decoded are counted in ``rx`` by kind and dropped."""
        while True:
            if not self._queue:
                self._queue.extend(receive(self.conn, timeout, self.wanted, self._log_raw, self.spin_s,
                                           junk=self._junk, stray=self._stray))
                if not self._queue:
                    return None
            msg = self._queue.popleft()
            if msg.get_type() == "BAD_DATA":
                self.rx[bad_data_kind(msg)] += 1
                continue
            if is_unknown_id(msg):
                self.rx["unknown_message"] += 1
                continue
            self.rx["messages"] += 1
            self.log(msg)
            return msg

    def close(self) -> None:
        if self.tlog is not None:
            self.tlog.close()
            self.tlog = None
