"""The parts of the offboard state machine that watch the link and the law (all on the
injected clock, so that they are tested without sockets or the wall clock):

- ``LinkWatch``: stale telemetry (no new state for ``stale_timeout_s``, ×3 in lockstep; or
  ``IMPLAUSIBLE_RUN`` samples in a row refused as physically implausible by the state
  assembler), a lost HEARTBEAT (none for ``heartbeat_lost_s`` while the vehicle's telemetry is
  quiet too, or for ``HEARTBEAT_FLOWING`` times that while it still flows: PX4 and ArduCopter
  send one each second; see ``LinkWatch.link_lost``), and an autopilot that rebooted
  (``RebootWatch``: its telemetry clock went back by more than ``REBOOT_BACK_MS``, confirmed by
  ``REBOOT_CONFIRM`` samples);
- ``RateMeter``: the state samples per second of telemetry time received during the pre-stream;
  ``needed_rate_hz``: what the controller needs (the rule below);
- ``LawWatch``: the law's command non-finite for ``LAW_DEAD_S`` of telemetry time.
- ``ControlWatch``: a path's position far from the path (and, if given a limit, the attitude
  far from the law's reference) for ``LOST_FOR_S``: the law has lost the vehicle (land); the
  vehicle's own rates and tilt beyond ``UNCONTROLLED_*``: beyond control (a forced disarm when
  it tumbles, is turned over or falls spinning; else land).

The rate rule: the state rate received must be at least 1/dt_max_s of the controller's
parameters (a longer gap is clamped by the law's step clock, and then the law integrates with
the wrong dt) and at least half the requested control rate (below that the law flies at a
rate it was not tuned for). The rate is (n − 1)/(last stamp − first stamp) of the n states
the pre-stream received: samples per second of the vehicle's time, which is the rate the law
sees whether the autopilot runs in real time or in lockstep.
"""
from __future__ import annotations

import math
import time

from flight_common import frames

from mavlink_bridge.link import LinkMonitor

IMPLAUSIBLE_RUN = 10        # implausible samples in a row: stale telemetry (issue's rule)
LAW_DEAD_S = 0.1            # non-finite law command this long [s of telemetry]: land
REBOOT_BACK_MS = 1000       # telemetry stamps this far back …
REBOOT_CONFIRM = 3          # … in this many samples in a row: the autopilot booted again
HEARTBEAT_LOST_S = 3.0      # three missed 1 Hz heartbeats (MAVSDK's connection timeout) …
HEARTBEAT_FLOWING = 3.0     # … or this many times as many while the vehicle's telemetry flows
LOCKSTEP_PATIENCE = 3.0     # lockstep: the plant waits for us, then falls back to real time


class LinkWatch:
    def __init__(self, stale_timeout_s: float, heartbeat_lost_s: float = HEARTBEAT_LOST_S,
                 clock=time.monotonic):
        self.stale_timeout_s = stale_timeout_s
        self.telemetry = LinkMonitor(stale_timeout_s, clock)
        self.heartbeat = LinkMonitor(heartbeat_lost_s, clock)

    def stale(self, assembler, realtime: bool) -> str | None:
        """Why the telemetry is stale, or None."""
        self.telemetry.timeout_s = self.stale_timeout_s * (1.0 if realtime else LOCKSTEP_PATIENCE)
        last = (assembler.last_stamp_ms or 0) / 1000
        if self.telemetry.lost():
            return (f"telemetry stale for {self.telemetry.silence_s():.2f} s (last stamp {last:.3f} s): "
                    "stopped commanding; the autopilot's failsafe takes over")
        return None

    @staticmethod
    def implausible(assembler) -> str | None:
        """Judged at each refused sample: ``IMPLAUSIBLE_RUN`` in a row are stale telemetry."""
        run = getattr(assembler, "implausible_run", 0)
        if run < IMPLAUSIBLE_RUN:
            return None
        last = (assembler.last_stamp_ms or 0) / 1000
        return (f"telemetry stale: {run} implausible samples in a row (last good stamp {last:.3f} s): "
                "stopped commanding; the autopilot's failsafe takes over")

    def link_lost(self) -> str | None:
        """No HEARTBEAT from the vehicle for ``heartbeat_lost_s`` (3 s, MAVSDK's rule) while its
        telemetry is as quiet; while its telemetry still flows, for ``HEARTBEAT_FLOWING`` times
        that (9 s). A link that drops one datagram in five loses three 1 Hz heartbeats in a row
        in one 3 s window of 125 (0.2³), and a real-time test flight then ended with its
        telemetry still arriving at 125 Hz; nine in a row is one window in 2·10⁶. Telemetry counts
        only from the vehicle's own source (the source lock), so a rival's stream keeps
        nothing alive, and a silent link is still judged at 3 s."""
        silent = self.heartbeat.silence_s()
        flowing = self.telemetry.silence_s() <= self.heartbeat.timeout_s
        limit = self.heartbeat.timeout_s * (HEARTBEAT_FLOWING if flowing else 1.0)
        if self.heartbeat.last_heard is not None and silent > limit:
            still = " while its telemetry still arrives" if flowing else ""
            return (f"no HEARTBEAT from the autopilot for {silent:.1f} s{still} (link lost "
                    "or the autopilot rebooting): stopped commanding; its failsafe takes over")
        return None


class RebootWatch:
    """The autopilot booted again: ``REBOOT_CONFIRM`` ATTITUDE_QUATERNION samples in a row
    stamped more than ``REBOOT_BACK_MS`` before the newest state, each after the one before by
    at most ``max_step_ms`` (a clock running from its boot, not one lie: a single sample stamped
    in the past changes nothing, as in the state assembler)."""

    def __init__(self, max_step_ms: int = 100):
        self.max_step_ms = max_step_ms
        self.run: list[int] = []

    def check(self, assembler, msg) -> str | None:
        last = assembler.last_stamp_ms
        if msg.get_type() != "ATTITUDE_QUATERNION":
            return None
        t = msg.time_boot_ms
        if last is None or t >= last - REBOOT_BACK_MS:
            self.run = []
            return None
        if self.run and not self.run[-1] < t <= self.run[-1] + self.max_step_ms:
            self.run = []
        self.run.append(t)
        if len(self.run) < REBOOT_CONFIRM:
            return None
        return (f"the autopilot's clock went back from {last / 1000:.3f} s to {self.run[0] / 1000:.3f} s "
                f"({REBOOT_CONFIRM} samples in a row: it rebooted): stopped commanding")


class RateMeter:
    def __init__(self):
        self.reset()

    def reset(self) -> None:
        self.n, self.first, self.last = 0, math.nan, math.nan

    def add(self, stamp_s: float) -> None:
        if self.n == 0:
            self.first = stamp_s
        self.n += 1
        self.last = stamp_s

    def rate_hz(self) -> float:
        span = self.last - self.first
        return (self.n - 1) / span if self.n >= 2 and span > 0.0 else 0.0


def needed_rate_hz(controller_params, control_rate_hz: float) -> float:
    """The rule above: max(1/dt_max_s if the controller has it, control rate / 2)."""
    need = 0.5 * control_rate_hz
    dt_max = getattr(controller_params, "dt_max_s", None)
    if isinstance(dt_max, (int, float)) and dt_max > 0.0:
        need = max(need, 1.0 / dt_max)
    return need


class LawWatch:
    """``dead(finite, t)``: True once the law's command stayed non-finite for ``LAW_DEAD_S``."""

    def __init__(self, dead_s: float = LAW_DEAD_S):
        self.dead_s = dead_s
        self.since: float | None = None

    def dead(self, finite: bool, t_s: float) -> bool:
        if finite:
            self.since = None
            return False
        if self.since is None:
            self.since = t_s
        return t_s - self.since >= self.dead_s - 1e-9


# An attitude error alone does not tell a lost vehicle: on the `aggressive` scenario (0.8 rad
# swings) vehicles that recover are 0.81 (tuned), 1.3 (static), 1.8 (tuned-rates) and 2.3 rad
# (pid) from their references, up to 3 s above 0.6 rad (measured in process). So the attitude
# limit is off by default (inf; ControlWatch takes one), and a path's position judges.
LOST_ATTITUDE_RAD = float("inf")   # an attitude this far from the law's reference …
LOST_POSITION_M = 3.0       # … or (a path) a position this far from the path …
LOST_FOR_S = 0.5            # … for this long of telemetry: the law has lost the vehicle
REACH_PATH_S = 10.0         # a path not reached (within LOST_POSITION_M) in this long: lost too


# The vehicle's own state, not its error, tells one nobody can fly (a rotor off: docs/faults.md).
# Measured in process (body rates from the logged attitude, v_down from the log): legitimate
# flights stay below 5.12 rad/s of body rate, 4.75 of roll-pitch rate, 1.84 rad of tilt and
# 2.17 m/s of descent (`pid` on `aggressive`, the worst; `tuned` 2.74 rad/s, 1.08 rad, 1.33 m/s).
# Motor 1 off on `hover`: roll-pitch rates to 28.5 rad/s (`tuned`), or, where the law levels it,
# a yaw spin to 11.5 rad/s with roll-pitch rates ≤ 6.6 (`pid`, `tuned-rates`), falling at 3.4–3.9 m/s.
UNCONTROLLED_RATE_RADPS = 8.0    # a tumble: roll-pitch rate beyond this …
UNCONTROLLED_TILT_RAD = 2.1      # … or the thrust axis this far from up (120°) …
UNCONTROLLED_FALL_MPS = 2.5      # … or any body rate beyond the limit while falling faster than this …
UNCONTROLLED_FOR_S = 0.2         # … for this long of telemetry: nobody flies it (force a disarm).
# A spin beyond the limit without these (a yaw the law cannot hold, in the air or on the ground
# it fell to) asks the autopilot to land: a vehicle that still flies is not dropped.
FORCE_MAGIC = 21196.0            # MAV_CMD_COMPONENT_ARM_DISARM param2: disarm in flight (PX4, ArduPilot)


class ControlWatch:
    """``lost(t, attitude_err, position_err)``: why the law has lost the vehicle (an error beyond
    its limit for ``for_s``), or None. The limits are far beyond any error of a flight the law
    flies (mm on the path presets); the attitude limit is off unless given (see LOST_ATTITUDE_RAD).
    ``uncontrolled(state)``: why the vehicle itself is beyond control (its rates or tilt beyond
    UNCONTROLLED_*), or None; ``kill`` True when a land would not land it (see there)."""

    def __init__(self, attitude_rad: float = LOST_ATTITUDE_RAD, position_m: float = LOST_POSITION_M,
                 for_s: float = LOST_FOR_S, reach_s: float = REACH_PATH_S,
                 rate_radps: float = UNCONTROLLED_RATE_RADPS, tilt_rad: float = UNCONTROLLED_TILT_RAD,
                 uncontrolled_for_s: float = UNCONTROLLED_FOR_S):
        self.attitude_rad, self.position_m, self.for_s, self.reach_s = attitude_rad, position_m, for_s, reach_s
        self.rate_radps, self.tilt_rad, self.uncontrolled_for_s = rate_radps, tilt_rad, uncontrolled_for_s
        self.wild_since: float | None = None
        self.kill = False
        self.since: float | None = None
        # a path's position is judged once the vehicle has been on it (a path may start higher
        # than the ground it stands on), or ``reach_s`` after the first sample if it never was
        self.on_path, self.first_s = False, None

    def lost(self, t_s: float, attitude_err_rad: float, position_err_m: float | None) -> str | None:
        why = []
        if math.isfinite(self.attitude_rad) and not attitude_err_rad <= self.attitude_rad:   # NaN: beyond
            why.append(f"attitude {attitude_err_rad:.2f} rad from its reference (limit {self.attitude_rad:g})")
        if self.first_s is None:
            self.first_s = t_s
        if position_err_m is not None and position_err_m <= self.position_m:
            self.on_path = True
        elif position_err_m is not None and (self.on_path or t_s - self.first_s >= self.reach_s):
            why.append(f"position {position_err_m:.2f} m from the path (limit {self.position_m:g})")
        if not why:
            self.since = None
            return None
        if self.since is None:
            self.since = t_s
        if t_s - self.since < self.for_s - 1e-9:
            return None
        return "; ".join(why) + f" for {self.for_s:g} s"

    def uncontrolled(self, state) -> str | None:
        """Why the vehicle itself is beyond control for ``uncontrolled_for_s``, or None. ``kill``
        is set when it tumbles, is turned over or falls spinning (a land cannot help); a spin
        alone (no tumble, not turned over, not falling) is judged too, but leaves ``kill``
        False: land it. A sample that is not finite is not judged (the state assembler's and
        the stale watch's part)."""
        p, q, r = state.omega_frd_radps
        qw, qx, qy, qz = state.q_ned_frd
        tilt = math.acos(min(max(1.0 - 2.0 * (qx * qx + qy * qy), -1.0), 1.0))     # body z from down
        w, tumble, v_down = math.sqrt(p * p + q * q + r * r), math.hypot(p, q), state.v_ned_mps[2]
        if not all(math.isfinite(x) for x in (w, tilt, v_down)) or w <= self.rate_radps and tilt <= self.tilt_rad:
            self.wild_since = None
            return None
        t = state.time_s
        self.wild_since = t if self.wild_since is None else self.wild_since
        if t - self.wild_since < self.uncontrolled_for_s - 1e-9:
            return None
        self.kill = (tumble > self.rate_radps or tilt > self.tilt_rad
                     or (w > self.rate_radps and v_down > UNCONTROLLED_FALL_MPS))
        how = "" if self.kill else " (not tumbling, turned over or falling: a spin the law cannot stop)"
        return (f"the vehicle is beyond control{how}: body rate {w:.1f} rad/s (roll-pitch {tumble:.1f}, limit "
                f"{self.rate_radps:g}), tilt {tilt:.2f} rad (limit {self.tilt_rad:g}), descending at {v_down:.1f} m/s "
                f"for {self.uncontrolled_for_s:g} s")


def control_errors(state, ref, path_ref) -> tuple[float, float | None]:
    """The attitude error of ``state`` against the law's reference, the angle of the rotation
    between them [rad] (2·acos|⟨q, q_ref⟩|), and (a path) its position's distance from the
    path's [m]."""
    q_ref = frames.euler_to_quat(*ref.euler_rad)
    dot = abs(sum(a * b for a, b in zip(state.q_ned_frd, q_ref)))
    att = 2.0 * math.acos(min(dot, 1.0)) if math.isfinite(dot) else math.nan
    pos = None if path_ref is None else math.dist(state.p_ned_m, path_ref.p_ned_m)
    return att, pos
