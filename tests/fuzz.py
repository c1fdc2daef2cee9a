"""A seeded MAVLink fuzzer for the SITL's intake: each datagram it builds comes with the counter
it must land in, so a test can demand exact counts (tests/test_fuzz.py).

Classes (signing off: only content that must be refused, since a valid unsigned command is
legitimate there):
- ``wrong_target``: every common-dialect message type with a target_system field (but the
  ground-station chatter the SITL takes without a target check), random fields (extreme, NaN,
  Inf), addressed to system 42;
- ``invalid_field``: setpoints and implemented commands to this vehicle with NaN, Inf or
  out-of-range values;
- ``reordered`` / ``from_future``: valid setpoints stamped before the applied one or after
  the newest sample (they would move the vehicle if applied);
- ``malformed``: random bytes, truncated frames, frames with a broken CRC, oversize length;
- ``unknown_message``: frames of an id no dialect has;
- bursts of many frames in one datagram (each counted on its own).
With signing on, every message type, unsigned or signed with another key: ``bad_signature``
(HEARTBEAT and RADIO_STATUS may come unsigned: those are left out).
"""
from __future__ import annotations

import math
import random
import struct

from mavlink_bridge.link import codec, mavlink2 as mavlink, setup_signing

IGNORED_TYPES = {"HEARTBEAT", "SYSTEM_TIME", "PARAM_REQUEST_LIST", "PING", "TIMESYNC"}
UNSIGNED_OK = {"HEARTBEAT", "RADIO_STATUS"}
INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767),
              "uint16_t": (0, 65535), "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1),
              "int64_t": (-2**63, 2**63 - 1), "uint64_t": (0, 2**64 - 1), "char": (0, 255),
              "uint8_t_mavlink_version": (0, 255)}
EXTREMES = (math.nan, math.inf, -math.inf, 3.0e38, -3.0e38, 0.0, 1e-38)


def _value(rng: random.Random, ftype: str, n: int):
    def one():
        if ftype in ("float", "double"):
            return rng.choice(EXTREMES) if rng.random() < 0.5 else rng.uniform(-1e6, 1e6)
        lo, hi = INT_RANGES[ftype]
        return rng.choice((lo, hi, 0, rng.randint(lo, hi)))
    if ftype == "char":
        return bytes(rng.randrange(32, 127) for _ in range(n or 1))
    return [one() for _ in range(n)] if n else one()


def random_message(rng: random.Random, cls, target_system: int | None = None):
    """An instance of ``cls`` with random field values (and target_system set if given)."""
    values = []
    for name, ftype, n in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths):
        if name == "target_system" and target_system is not None:
            values.append(target_system)
        else:
            values.append(_value(rng, ftype, n))
    return cls(*values)


def _packable(rng, mav, cls, target):
    try:
        return random_message(rng, cls, target).pack(mav)
    except (struct.error, TypeError, ValueError, OverflowError):
        return None


class Fuzzer:
    def __init__(self, seed: int, key: bytes | None = None, wrong_key: bytes | None = None):
        self.rng = random.Random(seed)
        self.plain = codec(200, 190)
        self.signed = None
        if wrong_key is not None:
            self.signed = codec(200, 190)
            setup_signing(self.signed, wrong_key)
        self.signing = key is not None
        self.types = [cls for cls in mavlink.mavlink_map.values()]
        self.targeted = [c for c in self.types if "target_system" in c.fieldnames
                         and c.msgname not in IGNORED_TYPES]
        self.expected: dict[str, int] = {}
        self.messages = 0

    def _count(self, kind: str, n: int = 1) -> None:
        self.expected[kind] = self.expected.get(kind, 0) + n
        self.messages += n

    # ------------------------------------------------------------------ builders
    def _broken(self) -> bytes:
        rng, mav = self.rng, self.plain
        choice = rng.randrange(4)
        good = mav.set_actuator_control_target_encode(1000, 0, 1, 1, [0.0] * 8).pack(mav)
        if choice == 0:               # random bytes, no frame start in them
            data = bytes(b for b in rng.randbytes(rng.randint(1, 300)) if b not in (0xFD, 0xFE)) or b"\x00"
        elif choice == 1:             # truncated
            data = good[: rng.randint(1, len(good) - 1)]
        elif choice == 2:             # broken CRC
            b = bytearray(good)
            b[-1] ^= 0xFF
            data = bytes(b)
        else:                         # a header claiming a 255-byte payload
            b = bytearray(good)
            b[1] = 255
            data = bytes(b)
        self._count("malformed")
        return data

    def _unknown(self) -> bytes:
        b = bytearray(self.plain.heartbeat_encode(18, 8, 0, 0, 4).pack(self.plain))
        b[7:10] = self.rng.randint(60000, 2**24 - 1).to_bytes(3, "little")
        self._count("unknown_message")
        return bytes(b)

    def _wrong_target(self) -> bytes | None:
        data = _packable(self.rng, self.plain, self.rng.choice(self.targeted), 42)
        if data is not None:
            self._count("wrong_target")
        return data

    def _invalid(self) -> bytes:
        rng, mav = self.rng, self.plain
        bad = rng.choice((math.nan, math.inf, -math.inf))
        k = rng.randrange(6)
        if k == 0:
            data = mav.set_attitude_target_encode(1000, 1, 1, 128, [1, 0, 0, 0], bad, 0, 0, 0.5).pack(mav)
        elif k == 1:
            data = mav.set_attitude_target_encode(1000, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0,
                                                  rng.choice((bad, 1.5, -0.2))).pack(mav)
        elif k == 2:
            data = mav.set_attitude_target_encode(1000, 1, 1, 128, [1, 0, 0, 0], 0, 25.0, 0, 0.5).pack(mav)
        elif k == 3:
            c = [0.0] * 8
            c[rng.randrange(4)] = rng.choice((bad, 3.0))
            data = mav.set_actuator_control_target_encode(1000, 0, 1, 1, c).pack(mav)
        elif k == 4:
            data = mav.command_long_encode(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, bad, 0, 0, 0, 0, 0, 0).pack(mav)
        else:
            data = mav.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, bad, 0, 0, 0, 0, 0).pack(mav)
        self._count("invalid_field")
        return data

    def _stale_or_future(self) -> bytes:
        mav = self.plain
        if self.rng.random() < 0.5:    # stamped 0: before anything applied
            self._count("reordered")
            return mav.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, 0.0).pack(mav)
        self._count("from_future")
        return mav.set_attitude_target_encode(2**32 - 1, 1, 1, 128, [1, 0, 0, 0], 0, 0, 0, 1.0).pack(mav)

    def _unsigned_or_wrongly_signed(self) -> bytes | None:
        rng = self.rng
        cls = rng.choice(self.types)
        if cls.msgname in UNSIGNED_OK:
            return None
        mav = self.signed if (self.signed is not None and rng.random() < 0.5) else self.plain
        data = _packable(rng, mav, cls, None)
        if data is not None:
            self._count("bad_signature")
        return data

    def datagram(self) -> bytes:
        """One datagram; its expected counts are added to ``expected``."""
        rng = self.rng
        while True:
            r = rng.random()
            if self.signing:
                data = self._broken() if r < 0.1 else self._unsigned_or_wrongly_signed()
            elif r < 0.08:
                data = self._broken()
            elif r < 0.12:
                data = self._unknown()
            elif r < 0.55:
                data = self._wrong_target()
            elif r < 0.85:
                data = self._invalid()
            elif r < 0.95:
                data = self._stale_or_future()
            else:                      # a burst: many frames in one datagram
                parts = [self._wrong_target() for _ in range(rng.randint(5, 20))]
                data = b"".join(p for p in parts if p)
            if data:
                return data
