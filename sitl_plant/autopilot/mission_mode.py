"""The autopilot flying its own stored mission (PX4's AUTO.MISSION, ArduCopter's AUTO) with its
own position control: the items read into legs by the one reader both sides share
(``flight_common.mission_plan``), each leg a line (``px4_goto.LineTask``: a trapezoid at the
leg's speed, rest to rest) that the personality's position controller tracks. Pure: time,
position and the landed flag are passed in.

Read in PX4-Autopilot v1.15 (src/modules/navigator/mission_base.cpp, mission_block.cpp,
mission.cpp; src/modules/mavlink/mavlink_mission.cpp) and ArduCopter 4.5 (mode_auto.cpp,
AP_Mission):
- a position item is reached inside its acceptance cylinder (param2 on PX4, NAV_ACC_RAD 10 m
  when 0; WPNAV_RADIUS 2 m on ArduCopter; NAV_MC_ALT_RAD 0.8 m vertically), then its hold time
  (param1) runs, and only then is it reported: MISSION_ITEM_REACHED and the next item current,
  as PX4's ``is_mission_item_reached_or_completed`` (the time inside counts) and ArduCopter's
  ``verify_nav_wp``. Decision: each line is flown rest to rest and an item counts only once the
  line's setpoint has arrived (no corner cutting: PX4's FlightTaskAuto smoothing, which turns
  before the item, is not modelled), so every item is flown to, whatever its radius;
- NAV_TAKEOFF climbs in place to its altitude; PX4 on the ground with a mission whose first item
  is not a take-off climbs in place first, to the first item's altitude (at least
  MIS_TAKEOFF_ALT 2.5 m), as v1.15's mission takes off before its first waypoint;
  ArduCopter refuses such a mission on the ground ("Auto: Missing Takeoff Cmd");
- NAV_LAND flies to its place at the altitude it has, descends (``land_speed``: PX4's
  MPC_Z_V_AUTO_DN 1.5 m/s above MPC_LAND_ALT1 10 m, MPC_LAND_SPEED 0.7 m/s below MPC_LAND_ALT2
  5 m, linear between; ArduCopter's WPNAV_SPEED_DN above LAND_ALT_LOW 10 m, LAND_SPEED below),
  and is reached when the land detector says landed; NAV_RETURN_TO_LAUNCH: PX4 leaves the mission for
  AUTO.RTL (no MISSION_ITEM_REACHED for it, as MAVSDK's mission plugin expects); ArduCopter
  flies it inside AUTO as the reader's leg: home at the altitude it has, then land (its RTL_ALT
  climb left out);
- the heading: the vehicle's when the mission started (decision: the items' yaw, param4, and
  PX4's MPC_YAW_MODE "face the waypoint" are not flown);
- the end: landed, PX4 says "Mission finished, landed" (its land detector disarms), ArduCopter
  disarms at once (``exit_mission``); in the air both hold the last item's place in the mission
  mode (PX4 "Mission finished, loitering": ``setEndOfMissionItems`` loiters in AUTO.MISSION;
  ArduCopter ``exit_mission`` loiters in AUTO);
- MISSION_CURRENT streamed (PX4 on its slow rate, ArduCopter in EXTENDED_STATUS) with the
  total and MISSION_STATE; MISSION_ITEM_REACHED for REACHED_REPEAT_S after an item is reached
  (PX4 sends it and then "another 10 times" on its slow rate; ArduCopter once: clients take
  the seq, a repeat is harmless).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from flight_common.mission_plan import (NAMES, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, Leg, MissionRefused, PlanRules,
                                        plan_mission, reached)
from flight_common.types import FlatReference
from mavlink_bridge.link import mavlink2 as mavlink

from sitl_plant.autopilot.px4_goto import LineTask, Speeds

M = mavlink
NAN3 = (math.nan, math.nan, math.nan)
ZERO3 = (0.0, 0.0, 0.0)
REACHED_REPEAT_S = 2.0           # MISSION_ITEM_REACHED sent this long after the item (PX4: 10 more times)
MIS_TAKEOFF_ALT_M = 2.5          # PX4's MIS_TAKEOFF_ALT default


@dataclass(frozen=True)
class AutoRules:
    """How a personality flies its missions."""
    plan: PlanRules
    acc_hor_mps2: float              # MPC_ACC_HOR / WPNAV_ACCEL
    up_mps: float                    # MPC_Z_V_AUTO_UP / WPNAV_SPEED_UP
    down_mps: float                  # MPC_Z_V_AUTO_DN / WPNAV_SPEED_DN
    takeoff_mps: float               # MPC_TKO_SPEED / WPNAV_SPEED_UP
    takeoff_inserted: bool           # PX4: on the ground, a climb before a first item that is no take-off
    rtl_leaves_mission: bool         # PX4: NAV_RETURN_TO_LAUNCH switches to AUTO.RTL
    land_alt1_m: float = 10.0        # MPC_LAND_ALT1 / LAND_ALT_LOW: above it, the descent at ``down_mps``
    land_alt2_m: float = 5.0         # MPC_LAND_ALT2 (ArduCopter: = ALT1): below it, the land speed


def land_speed(rules: AutoRules, height_m: float, slow_mps: float) -> float:
    """The descent's speed at ``height_m`` above the ground: ``down_mps`` above ALT1, the land
    speed below ALT2, linear between (PX4's ``math::gradual`` in FlightTaskAuto's landing;
    ArduCopter's LAND_SPEED_HIGH = WPNAV_SPEED_DN above LAND_ALT_LOW, LAND_SPEED below)."""
    lo, hi = rules.land_alt2_m, rules.land_alt1_m
    if height_m <= lo:
        return slow_mps
    if height_m >= hi:
        return max(rules.down_mps, slow_mps)
    return slow_mps + (height_m - lo) / (hi - lo) * (max(rules.down_mps, slow_mps) - slow_mps)


def command_name(command: int) -> str:
    entry = M.enums["MAV_CMD"].get(command)
    return NAMES.get(command) or (entry.name.replace("MAV_CMD_", "") if entry is not None else str(command))


def refusal_text(e: MissionRefused) -> str:
    """The STATUSTEXT (≤ 50 characters) of a refused mission, the item named."""
    if e.item is None:
        return "Mission rejected: no valid mission"
    return f"Mission rejected: item {e.item.seq} {command_name(e.item.command)}"[:50]


def plan_stored(items, home, p_ned, rules: AutoRules, cruise_mps: float, from_seq: int) -> list[Leg]:
    """The stored items (their wire seqs; ArduCopter's home is not among them) from
    ``from_seq`` on → legs; MissionRefused names the item that cannot be flown."""
    plan = replace(rules.plan, home_is_item0=False, cruise_mps=cruise_mps)
    todo = [i for i in items if i.seq >= from_seq] or list(items)
    return plan_mission(todo, home, p_ned, plan, math.inf)


class MissionRun:
    """The legs flown from ``p_ned`` at ``t_s``: ``update`` each step → events, ``setpoint``."""

    def __init__(self, legs: list[Leg], rules: AutoRules, p_ned, yaw_rad: float, t_s: float, landed: bool):
        self.legs, self.rules, self.yaw = legs, rules, yaw_rad
        self.k, self.phase, self.line, self.hold_until = 0, "fly", None, 0.0
        self.current = legs[0].seq
        self.last_reached, self.last_reached_t = -1, -math.inf
        self.reached_log: list[tuple] = []          # (seq, t_s, p_ned, horizontal distance [m])
        self.finished = False
        self.here = tuple(p_ned)                    # where the vehicle holds between lines
        self.p_last = tuple(p_ned)                  # the vehicle at the last update
        self.events: list = [("current", legs[0].seq)]     # the first ones, for the commander to take
        first = legs[0]
        if rules.takeoff_inserted and landed and first.command != NAV_TAKEOFF:
            down = min(first.target_ned_m[2], self.here[2] - MIS_TAKEOFF_ALT_M)
            self.phase = "climb"
            self.line = LineTask(self.here, (self.here[0], self.here[1], down), t_s, yaw_rad, self._speeds(first, True))
        else:
            self.events = self._start(t_s, self.here)

    def _speeds(self, leg: Leg, climb: bool = False) -> Speeds:
        r = self.rules
        up = r.takeoff_mps if climb or leg.command == NAV_TAKEOFF else r.up_mps
        return Speeds(leg.speed_mps, r.acc_hor_mps2, up, r.down_mps)

    def _start(self, t_s: float, p_ned) -> list:
        """The leg ``k`` from where the vehicle is (inside the last item's radius, not on it)."""
        leg = self.legs[self.k]
        self.current = leg.seq
        if leg.command == NAV_RETURN_TO_LAUNCH and self.rules.rtl_leaves_mission:
            self.phase = "rtl"
            return [("current", leg.seq), ("rtl", leg.seq)]
        self.phase = "fly"
        self.line = LineTask(tuple(p_ned), leg.target_ned_m, t_s, self.yaw, self._speeds(leg))
        return [("current", leg.seq)]

    def _reached(self, t_s: float, p_ned) -> list:
        leg = self.legs[self.k]
        t = leg.target_ned_m
        self.reached_log.append((leg.seq, t_s, tuple(p_ned), math.hypot(p_ned[0] - t[0], p_ned[1] - t[1])))
        self.last_reached, self.last_reached_t = leg.seq, t_s
        self.k += 1
        if self.k < len(self.legs):
            return [("reached", leg.seq)] + self._start(t_s, p_ned)
        self.phase, self.finished = "done", True
        return [("reached", leg.seq), ("finished", leg.seq)]

    def update(self, t_s: float, p_ned, landed: bool) -> list:
        """Advance on the vehicle's position; the events: ("current" | "reached" | "rtl" |
        "finished", seq)."""
        self.p_last = tuple(p_ned)
        leg = self.legs[min(self.k, len(self.legs) - 1)]
        if self.phase == "climb":
            if self.line.done(t_s) and abs(p_ned[2] - self.line.target[2]) <= leg.accept_alt_m:
                self.here = self.line.target
                return self._start(t_s, p_ned)
        elif self.phase == "fly" and self.line.done(t_s):
            t = leg.target_ned_m
            inside = math.hypot(p_ned[0] - t[0], p_ned[1] - t[1]) <= leg.accept_m if leg.lands \
                else reached(leg, p_ned)
            if inside:
                self.here = t
                self.phase, self.hold_until = ("descend" if leg.lands else "hold"), t_s + leg.hold_s
        elif self.phase == "hold" and t_s >= self.hold_until:
            return self._reached(t_s, p_ned)
        elif self.phase == "descend" and landed:
            self.here = tuple(p_ned)
            return self._reached(t_s, p_ned)
        return []

    def setpoint(self, t_s: float, land_speed_mps: float) -> FlatReference:
        if self.phase in ("climb", "fly"):
            return self.line.at(t_s)
        if self.phase == "descend" or (self.phase == "done" and self.legs[-1].lands):
            x, y = self.here[0], self.here[1]
            vz = land_speed(self.rules, -self.p_last[2], land_speed_mps)     # the ground at down = 0
            return FlatReference((x, y, math.nan), (math.nan, math.nan, vz), NAN3, yaw_rad=self.yaw)
        return FlatReference(self.here, ZERO3, ZERO3, yaw_rad=self.yaw, yaw_rate_radps=math.nan)


def mission_current_encode(mav, missions, run: MissionRun | None, active: bool):
    """MISSION_CURRENT (None without a stored mission): the item flown, the total, MISSION_STATE."""
    if missions is None or not missions.mission():
        return None
    total = missions.wire_count(M.MAV_MISSION_TYPE_MISSION)
    if run is None:
        seq, state = missions.current, M.MISSION_STATE_NOT_STARTED
    else:
        seq = run.current
        state = M.MISSION_STATE_COMPLETE if run.finished else (
            M.MISSION_STATE_ACTIVE if active else M.MISSION_STATE_PAUSED)
    return mav.mission_current_encode(seq, total, state, 0)


def item_reached_encode(mav, run: MissionRun | None, now_s: float):
    """MISSION_ITEM_REACHED for REACHED_REPEAT_S after an item was reached, else None."""
    if run is None or run.last_reached < 0 or now_s - run.last_reached_t > REACHED_REPEAT_S:
        return None
    return mav.mission_item_reached_encode(run.last_reached)
