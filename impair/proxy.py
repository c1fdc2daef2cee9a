"""A seeded loopback UDP proxy that impairs a link: loss, delay, jitter, duplication, reordering.

Placed between an autopilot and its controller::

    autopilot ──down──▶ [listen]  proxy  [target side] ──down──▶ controller (target)
    autopilot ◀──up──── [listen]  proxy  [target side] ◀──up──── controller

The autopilot sends to ``listen``; the proxy forwards to ``target`` from a socket of its own,
so the controller answers the proxy, which forwards up to the address the autopilot last
sent from. Each direction has its own random stream (from the seed and the direction), so
the n-th datagram of a direction meets the same fate in every run with the same spec.

It runs in a thread (``start``/``stop``, or as a context manager); ``stats()`` gives the
counters and the delays actually applied (send time − receive time, wall clock).
"""
from __future__ import annotations

import heapq
import math
import random
import select
import socket
import threading
import time
from dataclasses import dataclass

from .spec import DirectionSpec, ImpairmentSpec

_SEED_SALT = {"up": 0x5550, "down": 0xD0E1}


@dataclass
class DirectionStats:
    received: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    sent: int = 0
    no_peer: int = 0               # up datagrams before the autopilot's address was known
    delay_sum_s: float = 0.0
    delay_min_s: float = math.inf
    delay_max_s: float = 0.0

    def as_dict(self) -> dict:
        n = self.sent
        return {"received": self.received, "dropped": self.dropped, "duplicated": self.duplicated,
                "reordered": self.reordered, "sent": self.sent, "no_peer": self.no_peer,
                "delay_ms_mean": 1e3 * self.delay_sum_s / n if n else None,
                "delay_ms_min": 1e3 * self.delay_min_s if n else None,
                "delay_ms_max": 1e3 * self.delay_max_s if n else None}


class DirectionModel:
    """The fate of each datagram of one direction: dropped, or the delays of its copies."""

    def __init__(self, spec: DirectionSpec, rng: random.Random):
        self.spec = spec
        self.rng = rng
        self.ge = spec.gilbert()
        self.bad = False

    def lost(self) -> bool:
        rng = self.rng
        if self.ge is None:
            return self.spec.loss > 0.0 and rng.random() < self.spec.loss
        p, r, k, h = self.ge
        # the state moves first, then the datagram meets the state's loss
        self.bad = (rng.random() >= r) if self.bad else (rng.random() < p)
        return rng.random() < (h if self.bad else k)

    def delay(self) -> float:
        s = self.spec
        return s.delay_s + (self.rng.uniform(0.0, s.jitter_s) if s.jitter_s > 0.0 else 0.0)

    def fate(self) -> tuple[list[float], bool]:
        """(delays of the copies to send, [] if lost; held back for a swap?)."""
        s, rng = self.spec, self.rng
        # draw every decision for every datagram, so that one key does not shift the others
        lost = self.lost()
        d0 = self.delay()
        dup = s.dup > 0.0 and rng.random() < s.dup
        d1 = self.delay() if dup else 0.0
        hold = s.reorder > 0.0 and rng.random() < s.reorder
        if lost:
            return [], False
        return ([d0, d1] if dup else [d0]), hold


class ImpairmentProxy:
    def __init__(self, spec: ImpairmentSpec, target: tuple[str, int], listen_port: int = 0,
                 host: str = "127.0.0.1"):
        self.spec = spec
        self.target = target
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)      # the autopilot's side
        self.a.bind((host, listen_port))
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)      # the controller's side
        self.b.bind((host, 0))
        for s in (self.a, self.b):
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            s.setblocking(False)
        self.listen_port = self.a.getsockname()[1]
        self.autopilot: tuple[str, int] | None = None
        self.models = {d: DirectionModel(getattr(spec, d), random.Random(spec.seed * 65536 + _SEED_SALT[d]))
                       for d in ("up", "down")}
        self.counters = {d: DirectionStats() for d in ("up", "down")}
        self._heap: list = []          # (due, seq, direction, received_at, data)
        self._held: dict[str, tuple | None] = {"up": None, "down": None}   # (release_at, due, rx, data)
        self._seq = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ life cycle
    def start(self) -> "ImpairmentProxy":
        self._thread = threading.Thread(target=self._run, name="impairment-proxy", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self.a.close()
        self.b.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def stats(self) -> dict:
        with self._lock:
            return {"spec": self.spec.as_dict(), **{d: c.as_dict() for d, c in self.counters.items()}}

    # ------------------------------------------------------------------ the loop
    def _push(self, due: float, direction: str, rx: float, data: bytes) -> None:
        self._seq += 1
        heapq.heappush(self._heap, (due, self._seq, direction, rx, data))

    def on_datagram(self, direction: str, data: bytes, now: float) -> None:
        """Decide the fate of one datagram that arrived at ``now`` (perf_counter)."""
        c = self.counters[direction]
        c.received += 1
        delays, hold = self.models[direction].fate()
        if not delays:
            c.dropped += 1
            return
        if len(delays) > 1:
            c.duplicated += 1
        held = self._held[direction]
        for i, d in enumerate(delays):
            due = now + d
            if i == 0 and hold and held is None:
                self._held[direction] = (due + self.spec_of(direction).reorder_hold_s, due, now, data)
                c.reordered += 1
                continue
            self._push(due, direction, now, data)
        if held is not None:            # the held one goes right after this one
            self._held[direction] = None
            self._push(max(held[1], now + delays[0]) + 1e-6, direction, held[2], held[3])

    def spec_of(self, direction: str) -> DirectionSpec:
        return getattr(self.spec, direction)

    def _send_due(self, now: float) -> None:
        for d in ("up", "down"):
            held = self._held[d]
            if held is not None and held[0] <= now:
                self._held[d] = None
                self._push(held[1], d, held[2], held[3])
        while self._heap and self._heap[0][0] <= now:
            _, _, direction, rx, data = heapq.heappop(self._heap)
            c = self.counters[direction]
            if direction == "down":
                dst, sock = self.target, self.b
            else:
                dst, sock = self.autopilot, self.a
                if dst is None:
                    c.no_peer += 1
                    continue
            try:
                sock.sendto(data, dst)
            except OSError:
                continue             # nobody listening (yet): UDP
            sent_at = time.perf_counter()
            lag = sent_at - rx
            c.sent += 1
            c.delay_sum_s += lag
            c.delay_min_s = min(c.delay_min_s, lag)
            c.delay_max_s = max(c.delay_max_s, lag)

    def _drain(self, sock: socket.socket, direction: str) -> None:
        for _ in range(256):
            try:
                data, addr = sock.recvfrom(65535)
            except OSError:
                return
            now = time.perf_counter()
            with self._lock:
                if direction == "down":
                    self.autopilot = addr
                self.on_datagram(direction, data, now)

    def _run(self) -> None:
        while not self._stop.is_set():
            now = time.perf_counter()
            with self._lock:
                wake = [h[0] for h in self._held.values() if h is not None]
                if self._heap:
                    wake.append(self._heap[0][0])
            timeout = min([0.05] + [w - now for w in wake])
            try:
                ready, _, _ = select.select([self.a, self.b], [], [], max(0.0, timeout))
            except (OSError, ValueError):
                return
            for s in ready:
                self._drain(s, "down" if s is self.a else "up")
            with self._lock:
                self._send_due(time.perf_counter())
