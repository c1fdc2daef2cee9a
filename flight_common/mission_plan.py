"""A vehicle's mission (MISSION_ITEM_INT terms) → legs in the local NED frame that a path can
be built through, as each autopilot reads its items; a mission that cannot be flown is refused
before take-off with the item named.

What is taken (and how each autopilot reads it):
- NAV_TAKEOFF: climb at the place where the vehicle is (lat/lon 0 = here, as both take it) to
  the item's altitude.
- NAV_WAYPOINT: fly to it; param1 the hold time [s]; the acceptance radius is param2 on PX4
  (0: NAV_ACC_RAD, 10 m in v1.15's navigator_params.c) and WPNAV_RADIUS on ArduCopter (200 cm
  in 4.5's AC_WPNav.cpp), which ignores param2; the vertical acceptance NAV_MC_ALT_RAD 0.8 m
  (PX4; ArduCopter's is the same sphere, decision: 0.8 m for both); param4 the yaw [deg], NaN
  or absent = keep.
- NAV_LOITER_TIME: fly to it and hold there param1 seconds (a waypoint with that hold; PX4 and
  ArduCopter on a multicopter loiter in place, the loiter radius param3 is a fixed wing's).
- DO_CHANGE_SPEED: param2 the speed [m/s] of the legs after it (≤ 0: unchanged).
- DO_LAND_START: a marker (where a landing sequence starts, for RTL_TYPE / a mission landing);
  skipped in the flight, as PX4's and ArduCopter's missions pass over it.
- NAV_LAND: fly to its place (lat/lon 0 = where the vehicle is) at the altitude it has, then
  land there; NAV_RETURN_TO_LAUNCH: fly to home at the altitude it has, then land. Either ends
  the mission: items after it are refused (neither autopilot flies past a landing).
Frames: GLOBAL(_INT) (altitude AMSL), GLOBAL_RELATIVE_ALT(_INT) (above home), MISSION (for
DO_CHANGE_SPEED). ArduCopter's item 0 is home and is skipped. Anything else is refused.
Read by both sides: ``gvac offboard --mission`` (``gvac.offboard.mission_flight``) and the SITL's
own AUTO.MISSION / AUTO (``sitl_plant.autopilot.mission_mode``): one reader, so that the items a
mission may hold mean the same to the companion computer and to the autopilot.
The speed before any DO_CHANGE_SPEED: MPC_XY_CRUISE (5 m/s, PX4 v1.15) or WPNAV_SPEED
(10 m/s, ArduCopter 4.5), capped by the caller's own limit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from flight_common import frames
from flight_common.types import MissionItem

# MAVLink ids (common.xml), kept here so that gvac.common needs no pymavlink
NAV_WAYPOINT, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 16, 20, 21, 22, 178
NAV_LOITER_TIME, DO_LAND_START = 19, 189
FRAME_GLOBAL, FRAME_GLOBAL_RELATIVE_ALT, FRAME_MISSION = 0, 3, 2
FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT = 5, 6
NAMES = {NAV_WAYPOINT: "NAV_WAYPOINT", NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH", NAV_LAND: "NAV_LAND",
         NAV_TAKEOFF: "NAV_TAKEOFF", DO_CHANGE_SPEED: "DO_CHANGE_SPEED", NAV_LOITER_TIME: "NAV_LOITER_TIME",
         DO_LAND_START: "DO_LAND_START"}


class MissionRefused(ValueError):
    """A mission this process will not fly, with the item that stops it named (``item``: that
    MissionItem, None when the mission as a whole is refused)."""

    def __init__(self, message: str, item: MissionItem | None = None):
        super().__init__(message)
        self.item = item


@dataclass(frozen=True)
class PlanRules:
    autopilot: str
    home_is_item0: bool
    default_accept_m: float          # NAV_ACC_RAD / WPNAV_RADIUS
    uses_param2: bool                # PX4 takes a waypoint's own acceptance radius
    cruise_mps: float                # MPC_XY_CRUISE / WPNAV_SPEED
    accept_alt_m: float = 0.8        # NAV_MC_ALT_RAD


PX4_PLAN = PlanRules("PX4", home_is_item0=False, default_accept_m=10.0, uses_param2=True, cruise_mps=5.0)
ARDUCOPTER_PLAN = PlanRules("ArduCopter", home_is_item0=True, default_accept_m=2.0, uses_param2=False,
                            cruise_mps=10.0)


@dataclass(frozen=True)
class Leg:
    """Fly to ``target_ned_m`` at ``speed_mps``, hold ``hold_s``; reached within ``accept_m``
    horizontally and ``accept_alt_m`` vertically. ``lands``: the mission's last leg, a landing."""
    seq: int
    command: int
    target_ned_m: tuple[float, float, float]
    speed_mps: float
    hold_s: float = 0.0
    accept_m: float = 0.0
    accept_alt_m: float = 0.0
    yaw_rad: float | None = None
    lands: bool = False


def _refuse(item: MissionItem, why: str) -> MissionRefused:
    name = NAMES.get(item.command, f"command {item.command}")
    return MissionRefused(f"mission item {item.seq} ({name}): {why}", item)


@dataclass(frozen=True)
class Places:
    """home (HOME_POSITION's latitude, longitude [deg], altitude AMSL [m]) and where home is in
    the local frame (HOME_POSITION's x, y, z [m]: LOCAL_POSITION_NED is measured from the
    estimator's origin, which on a real vehicle is where the GPS first had a fix, not home)."""
    home: tuple[float, float, float]
    home_local: tuple[float, float, float]

    def ned(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> tuple[float, float, float]:
        n, e, d = frames.global_to_ned(lat_deg, lon_deg, alt_amsl_m, self.home)
        return (n + self.home_local[0], e + self.home_local[1], d + self.home_local[2])


def _place(item: MissionItem, places: Places, here) -> tuple[float, float, float]:
    """The item's position in the local NED frame; lat/lon 0 → ``here`` horizontally."""
    if item.frame in (FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT):
        amsl = places.home[2] + item.z
    elif item.frame in (FRAME_GLOBAL, FRAME_GLOBAL_INT):
        amsl = item.z
    else:
        raise _refuse(item, f"frame {item.frame} is not a global frame (GLOBAL or GLOBAL_RELATIVE_ALT, _INT)")
    lat, lon = (places.home[0], places.home[1]) if item.x == 0 and item.y == 0 else (item.x / 1e7, item.y / 1e7)
    n, e, down = places.ned(lat, lon, amsl)
    return (here[0], here[1], down) if item.x == 0 and item.y == 0 else (n, e, down)


def _yaw(item: MissionItem) -> float | None:
    y = item.params[3]
    return None if not math.isfinite(y) else frames.wrap_pi(math.radians(y))


def _waypoint(item: MissionItem, rules: PlanRules, target, speed: float) -> Leg:
    hold, radius = item.params[0], item.params[1]
    if not (math.isfinite(hold) and hold >= 0.0):
        raise _refuse(item, f"hold time param1 {hold!r} is not a time ≥ 0 s")
    accept = radius if rules.uses_param2 and math.isfinite(radius) and radius > 0.0 else rules.default_accept_m
    return Leg(item.seq, item.command, target, speed, hold, accept, rules.accept_alt_m, _yaw(item))


def plan_mission(items, home, start_ned, rules: PlanRules, max_speed_mps: float,
                 home_local=(0.0, 0.0, 0.0)) -> list[Leg]:
    """``items`` as the vehicle gave them, ``home`` and ``home_local`` as ``Places`` takes them,
    ``start_ned`` where the vehicle is (local frame) → the legs to fly."""
    if home is None:
        raise MissionRefused("no home position: the vehicle sent no HOME_POSITION, a mission in global "
                             "frames cannot be placed")
    places = Places(tuple(home), tuple(home_local))
    items = sorted(items, key=lambda i: i.seq)[1 if rules.home_is_item0 else 0:]
    if not items:
        raise MissionRefused("the vehicle has no mission (upload one first)")
    speed, here, legs = min(rules.cruise_mps, max_speed_mps), tuple(start_ned), []
    for item in items:
        if legs and legs[-1].lands:
            raise _refuse(item, f"comes after the landing at item {legs[-1].seq}")
        if item.command == DO_CHANGE_SPEED:
            if item.params[1] > 0.0:
                speed = min(item.params[1], max_speed_mps)
            continue
        if item.command == DO_LAND_START:
            continue
        leg = _leg(item, rules, places, here, speed)
        legs += leg
        here = legs[-1].target_ned_m
    return legs


def _leg(item: MissionItem, rules: PlanRules, places: Places, here, speed: float) -> list[Leg]:
    if item.command == NAV_TAKEOFF:
        down = _place(item, places, here)[2]
        return [Leg(item.seq, item.command, (here[0], here[1], down), speed, 0.0, rules.default_accept_m,
                    rules.accept_alt_m, _yaw(item))]
    if item.command == NAV_WAYPOINT:
        return [_waypoint(item, rules, _place(item, places, here), speed)]
    if item.command == NAV_LOITER_TIME:
        leg = _waypoint(item, rules, _place(item, places, here), speed)
        return [replace(leg, accept_m=rules.default_accept_m)]     # param2 is no radius here
    if item.command == NAV_LAND:
        n, e, _ = _place(item, places, here) if item.frame != FRAME_MISSION else here
        return [Leg(item.seq, item.command, (n, e, here[2]), speed, 0.0, rules.default_accept_m,
                    rules.accept_alt_m, _yaw(item), lands=True)]
    if item.command == NAV_RETURN_TO_LAUNCH:
        n, e, _ = places.home_local
        return [Leg(item.seq, item.command, (n, e, here[2]), speed, 0.0, rules.default_accept_m,
                    rules.accept_alt_m, None, lands=True)]
    raise _refuse(item, "not a command this process flies (NAV_TAKEOFF, NAV_WAYPOINT, NAV_LOITER_TIME, "
                        "DO_CHANGE_SPEED, DO_LAND_START, NAV_LAND, NAV_RETURN_TO_LAUNCH)")


def reached(leg: Leg, p_ned) -> bool:
    """Within the leg's acceptance: horizontally and vertically."""
    t = leg.target_ned_m
    return (math.hypot(p_ned[0] - t[0], p_ned[1] - t[1]) <= leg.accept_m
            and abs(p_ned[2] - t[2]) <= leg.accept_alt_m)
