"""``gvac offboard --setpoints URL``: a second MAVLink link on which an upstream planner sends
SET_POSITION_TARGET_LOCAL_NED, flown by GVAC's position loop as PX4's offboard mode flies them.

- Decoded by the one decoder, ``flight_common.position_targets`` (PX4 v1.15's
  ``mavlink_receiver.cpp``: the type_mask bits say ignore; MAV_FRAME_LOCAL_NED and
  MAV_FRAME_BODY_NED, the body frame rotated by the attitude of the sample being flown;
  FORCE_SET with an acceleration refused as PX4 multicopters refuse it), then held to the
  inputs PX4's offboard page lists (``position_targets.combination``: position, velocity,
  acceleration, position+velocity, position+velocity+acceleration, each with yaw and/or yaw
  rate). A message refused, invalid (not finite, out of range), of another kind, or for
  another system is counted and dropped, never flown; each reason is said the first time.
  Accepted: any ``target_system`` of 0, this process's own id, or the vehicle's.
- The setpoint becomes the reference through ``setpoints_path.SetpointPath`` (joined, never a
  step: why, there): position and the velocity and acceleration as feed-forward.
- Time is the flight's (the telemetry stamps, as for everything the law does): a setpoint is
  stamped with the sample at which it is read. Stale (PX4's COM_OF_LOSS_T meaning, measured
  on the vehicle's clock as PX4 measures it on its own): no accepted setpoint for
  ``timeout_s`` (``--setpoints-timeout``, 0.5 s as PX4's default). Decision: before the first
  setpoint the scenario's path is flown (with the article's ``hover``, the default: a hover
  over the local origin at its altitude, or where the vehicle is when the law joins it in
  the air: a take-over, ArduPilot's take-off hand-over); when stale, the vehicle holds the reference's
  position and yaw at that moment, at rest (it never drops; PX4 would leave offboard for
  its offboard-loss failsafe, COM_OBL_ACT); a new setpoint is flown again from where the
  hold is. Each going stale is counted and said.
- The planner gets this process's HEARTBEAT (1 Hz) and the vehicle's position as
  LOCAL_POSITION_NED at ``RELAY_HZ`` of flight time (time_boot_ms: the flight's time; the
  state the law acts on, so with delay compensation the one predicted), so that
  it can pace itself on the vehicle and not on its own clock (lockstep runs at its own pace).
"""
from __future__ import annotations

import math
import time

from flight_common import position_targets as targets
from mavlink_bridge.link import HeartbeatSender

from gvac.offboard.setpoints_path import SetpointPath

RELAY_HZ = 20.0
SAID_MAX = 3                     # each refusal reason said this many times, then counted only
KIND = "SET_POSITION_TARGET_LOCAL_NED"


def check_timeout(timeout_s: float) -> None:
    if not (isinstance(timeout_s, (int, float)) and math.isfinite(timeout_s) and timeout_s > 0.0):
        raise ValueError(f"--setpoints-timeout {timeout_s}: expected a duration > 0 s")


class SetpointStream:
    """The upstream link's setpoints into a ``SetpointPath`` (``attach``), one ``poll`` a sample."""

    def __init__(self, link, timeout_s: float = 0.5, say=print, vehicle=lambda: None, clock=time.monotonic):
        """``link``: ``mav`` (sends to the planner), ``recv_all()`` (what waits, never blocking),
        ``close()`` (``SocketUpstream`` in use; tests inject a fake). ``vehicle()``: the flown
        vehicle's (system, component), or None; ``clock``: for the heartbeat only."""
        check_timeout(timeout_s)
        self.link, self.timeout_s, self.say, self.vehicle = link, timeout_s, say, vehicle
        self.heartbeat = HeartbeatSender(link, clock=clock)
        self.path: SetpointPath | None = None
        self.last_t: float | None = None      # flight time of the last accepted setpoint
        self.holding = False
        self.next_relay = 0.0
        self.counts = {"received": 0, "accepted": 0, "refused": 0, "invalid": 0, "other_kind": 0,
                       "other_target": 0, "malformed": 0, "stale": 0, "send_failed": 0}
        self.kinds: dict[str, int] = {}       # accepted, by PX4's input name
        self.reasons: dict[str, int] = {}     # refused or invalid, by the text

    def attach(self, base) -> SetpointPath:
        """The law starts: ``base`` flown until the first setpoint; the path flown from now on."""
        self.path = SetpointPath(base)
        self.last_t, self.holding, self.next_relay = None, False, 0.0
        return self.path

    def poll(self, t_s: float, state) -> None:
        """Read what waits, at flight time ``t_s`` with the state flown (its attitude for
        MAV_FRAME_BODY_NED); then judge staleness; relay the position."""
        try:
            self.heartbeat.tick()
        except OSError:
            self.counts["send_failed"] += 1
        for msg in self.link.recv_all():
            self._take(msg, t_s, state.q_ned_frd)
        if self.last_t is not None and not self.holding and t_s - self.last_t > self.timeout_s:
            self.holding = True
            self.counts["stale"] += 1
            self.path.hold(t_s)
            self.say(f"[offboard] setpoints: none for {t_s - self.last_t:.2f} s (> {self.timeout_s:g} s) at "
                     f"t={t_s:.2f} s: holding the position")
        if t_s >= self.next_relay:
            self.next_relay += 1.0 / RELAY_HZ            # the cadence kept, not the sample's
            if self.next_relay <= t_s:
                self.next_relay = t_s + 1.0 / RELAY_HZ
            try:                                         # a planner gone (TCP closed) costs nothing
                self.link.mav.local_position_ned_send(int(max(t_s, 0.0) * 1000), *state.p_ned_m, *state.v_ned_mps)
            except OSError:
                self.counts["send_failed"] += 1

    def _take(self, msg, t_s: float, q) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.counts["malformed"] += 1
            return
        if kind != KIND:
            if kind != "HEARTBEAT":
                self.counts["other_kind"] += 1
            return
        self.counts["received"] += 1
        vehicle = self.vehicle()
        ours = {0, self.link.mav.srcSystem} | ({vehicle[0]} if vehicle else set())
        if msg.target_system not in ours:
            self.counts["other_target"] += 1
            self._said(f"target_system {msg.target_system} is neither this process nor the vehicle")
            return
        try:
            name = targets.combination(msg)
            sp = targets.decode_local_ned(msg, q)
        except targets.Invalid as e:
            self.counts["invalid"] += 1
            self._said(str(e))
            return
        except targets.Refused as e:
            self.counts["refused"] += 1
            self._said(str(e))
            return
        self.counts["accepted"] += 1
        self.kinds[name] = self.kinds.get(name, 0) + 1
        if self.holding:
            self.say(f"[offboard] setpoints: again at t={t_s:.2f} s")
        self.last_t, self.holding = t_s, False
        self.path.take(t_s, sp)

    def _said(self, why: str) -> None:
        n = self.reasons[why] = self.reasons.get(why, 0) + 1
        if n <= SAID_MAX:
            self.say(f"[offboard] setpoint dropped: {why}")

    def report(self) -> dict:
        """metrics.json's ``"setpoints"``."""
        return {**self.counts, "accepted_by_input": dict(self.kinds), "dropped_by_reason": dict(self.reasons),
                "timeout_s": self.timeout_s, "joins": len(self.path.joins) if self.path else 0}

    def close(self) -> None:
        self.link.close()


def summary_line(report: dict) -> str:
    """``gvac offboard``'s line about the planner's setpoints (metrics.json ``"setpoints"``)."""
    dropped = ", ".join(f"{report[k]} {k.replace('_', ' ')}" for k in ("refused", "invalid", "other_target",
                                                                        "other_kind", "malformed") if report[k])
    return (f"setpoints: {report['accepted']} of {report['received']} flown"
            + (f" ({', '.join(f'{n} {k}' for k, n in report['accepted_by_input'].items())})"
               if report["accepted_by_input"] else "")
            + f"; dropped: {dropped or 'none'}; stale {report['stale']} time(s), the position held")


class SocketUpstream:
    """The planner's link over a real transport (any URL ``--connect`` takes)."""

    def __init__(self, url: str, source_system: int = 255, source_component: int = 191, signing_key=None):
        from mavlink_bridge.link import connect, mavutil, receive
        self.conn = connect(url, source_system=source_system, source_component=source_component,
                            signing_key=signing_key)
        self.mav, self._receive = self.conn.mav, receive
        self.udp = isinstance(self.conn, mavutil.mavudp)

    def recv_all(self) -> list:
        """What waits, never blocking: at most 16 reads a sample, so that a flood cannot stall the
        law. UDP is read as the autopilot's link is (``mavlink_bridge.link.receive``); TCP and
        serial by pymavlink's own non-blocking read (its ``recv_match`` with a timeout of 0
        returns before it reads)."""
        out = []
        for _ in range(16):
            got = self._receive(self.conn, 0.0) if self.udp else [m for m in (self.conn.recv_msg(),) if m]
            if not got:
                break
            out.extend(got)
        return out

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass

