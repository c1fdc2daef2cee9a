"""The SITL's intake: every datagram parsed on its own, every message validated and counted.

A datagram that does not parse, carries an unknown message, targets another vehicle, is
unsigned on a signed link, or holds NaN/Inf or out-of-range fields is counted by kind and
dropped (``rejected``: reported in STATUSTEXT); only what passes reaches the server as a
command or a setpoint. A valid message of the common dialect that this vehicle does not
implement (a ground station's REQUEST_DATA_STREAM, RC_CHANNELS_OVERRIDE, …) is ordinary traffic, not an attack: counted as ``unsupported``, without effect and without
a warning.
"""
from __future__ import annotations

from dataclasses import dataclass

from mavlink_bridge.link import reset_parser
from mavlink_bridge.messages import (
    InvalidMessage, Limits, bad_data_kind, decode_attitude_target, decode_torque_setpoint, is_unknown_id)

from sitl_plant.autopilot.gcs import GCS_KINDS

# taken without a target check and without effect (ground-station chatter)
IGNORED = frozenset({"HEARTBEAT", "SYSTEM_TIME"})
COMMANDS = frozenset({"COMMAND_LONG", "COMMAND_INT"})


class RefusedSetpoint(ValueError):
    """A setpoint the autopilot ignores without an ACK (PX4: an unsupported frame, FORCE_SET,
    nothing set): the message says what the autopilot says."""


class IgnoredSetpoint(RefusedSetpoint):
    """A setpoint the autopilot ignores without a word (ArduCopter: a position target outside
    GUIDED): counted ``setpoints_ignored``, no STATUSTEXT."""


@dataclass
class Counters:
    rx_datagrams: int = 0
    rx_messages: int = 0
    malformed: int = 0                   # did not parse (bad CRC, truncated, garbage)
    bad_signature: int = 0               # unsigned or wrongly signed on a signed link
    unknown_message: int = 0             # an id no dialect we know has
    unsupported: int = 0                 # a valid message this vehicle does not implement
    wrong_target: int = 0
    invalid_field: int = 0               # NaN/Inf or out of range
    commands: int = 0
    setpoints_applied: int = 0
    setpoints_not_offboard: int = 0      # accepted for the stream check, not applied
    setpoints_refused: int = 0           # a setpoint the autopilot ignores (PX4: a frame it does not take)
    setpoints_ignored: int = 0           # … and ignores silently (ArduCopter: a target outside GUIDED)
    in_arrival_order: int = 0            # from a sender not stamping with our samples' time
    reordered: int = 0                   # stamped at or before the applied one: not applied
    duplicate: int = 0                   # an exact repeat of the applied one: not applied
    from_future: int = 0                 # stamped after the newest sample sent: invalid
    timesync: int = 0                    # TIMESYNC requests answered
    params_set: int = 0                  # PARAM_SETs applied
    rates_refused: int = 0               # SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM refused (option)
    peer_refused: int = 0                # unsigned HEARTBEATs on a signed link: not a new peer
    lockstep_missed: int = 0
    realtime_overruns: int = 0

    @property
    def rejected(self) -> int:
        return (self.malformed + self.bad_signature + self.unknown_message + self.wrong_target
                + self.invalid_field + self.from_future)

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in Counters.__dataclass_fields__}


class Intake:
    def __init__(self, counters: Counters, system_id: int, component_id: int, limits: Limits,
                 attitude_target=None, torque_setpoint: bool = True, position_targets=None):
        """``attitude_target``: SET_ATTITUDE_TARGET's decoder, msg → setpoint (PX4's by
        default); ``torque_setpoint``: whether SET_ACTUATOR_CONTROL_TARGET is taken (PX4 up to
        v1.13; ArduPilot never: then it is ``unsupported``); ``position_targets``: message
        type → decoder (msg → setpoint) of the position-target messages taken (none: they are
        ``unsupported``); a decoder raises ``InvalidMessage`` (counted invalid) or
        ``RefusedSetpoint`` (ignored as the autopilot ignores it, counted ``setpoints_refused``)."""
        self.count = counters
        self.system_id, self.component_id = system_id, component_id
        self.limits = limits
        self.decode_attitude = attitude_target or (lambda msg: decode_attitude_target(msg, limits))
        self.torque_setpoint = torque_setpoint
        self.position_targets = dict(position_targets or {})
        self.gcs_kinds = GCS_KINDS                # the ground-station messages answered

    def parse(self, link, data: bytes) -> list:
        """The messages of one datagram that parsed and passed the signature check."""
        c = self.count
        c.rx_datagrams += 1
        try:
            msgs = link.mav.parse_buffer(data) or []
        except Exception:      # pymavlink raises a variety of errors on hostile bytes
            msgs = []
            c.malformed += 1
        if not link.stream and reset_parser(link.mav):     # a datagram is parsed on its own
            c.malformed += 1
        good = []
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                kind = bad_data_kind(msg)
                setattr(c, kind, getattr(c, kind) + 1)
                continue
            c.rx_messages += 1
            good.append(msg)
        return good

    def targets_us(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.system_id) and tc in (0, self.component_id)

    def classify(self, msg) -> tuple[str, object]:
        """("ignored", None), ("timesync", msg), ("command", msg), ("gcs", msg) (the ground
        station's protocols, ``gcs``), ("setpoint", (setpoint,
        stamp [µs])), ("unsupported", None), ("refused", reason) or ("rejected", reason or
        None) (the last three counted). SET_ATTITUDE_TARGET's and the position targets' stamp
        is time_boot_ms, so its µs end in 000."""
        kind = msg.get_type()
        if kind in IGNORED:
            return "ignored", None
        if kind == "TIMESYNC":
            return "timesync", msg
        if not self.targets_us(msg):
            self.count.wrong_target += 1
            return "rejected", None
        if kind in COMMANDS:
            self.count.commands += 1
            return "command", msg
        if kind in self.gcs_kinds:
            return "gcs", msg
        if kind == "SET_MODE":
            return "set_mode", msg
        if kind == "SET_ACTUATOR_CONTROL_TARGET" and self.torque_setpoint:
            decode, stamp_us = (lambda m: decode_torque_setpoint(m, self.limits)), msg.time_usec
        elif kind == "SET_ATTITUDE_TARGET":
            decode, stamp_us = self.decode_attitude, msg.time_boot_ms * 1000
        elif kind in self.position_targets:
            decode, stamp_us = self.position_targets[kind], msg.time_boot_ms * 1000
        elif is_unknown_id(msg):
            self.count.unknown_message += 1
            return "rejected", None
        else:
            self.count.unsupported += 1
            return "unsupported", None
        try:
            sp = decode(msg)
        except InvalidMessage as e:
            self.count.invalid_field += 1
            return "rejected", str(e)
        except IgnoredSetpoint:
            self.count.setpoints_ignored += 1
            return "ignored", None
        except RefusedSetpoint as e:
            self.count.setpoints_refused += 1
            return "refused", str(e)
        return "setpoint", (sp, stamp_us)
