"""The geofence as PX4 v1.15 checks it: the fence uploaded with the mission protocol
(MAV_MISSION_TYPE_FENCE: inclusion and exclusion polygons and circles) and the distance limits
from home, checked against the vehicle's position. Pure: no socket, no clock.

Read in PX4-Autopilot's src/modules/navigator/geofence.cpp (``Geofence::checkPolygons``,
``insidePolygon``, ``insideCircle``; the stored copy of the v1.14/v1.15 line) and
geofence_params.yaml:
- polygons: consecutive MAV_CMD_NAV_FENCE_POLYGON_VERTEX_{INCLUSION,EXCLUSION} items, param1 the
  vertex count; circles: MAV_CMD_NAV_FENCE_CIRCLE_{INCLUSION,EXCLUSION}, param1 the radius [m];
  MAV_CMD_NAV_FENCE_RETURN_POINT is stored and not used here (PX4 uses it for RTL);
- horizontal only, as PX4's polygons and circles are: the vehicle is inside the fence if it is
  inside at least one inclusion area (when there is one) and inside no exclusion area; the
  point-in-polygon test is the crossing-number test of ``insidePolygon`` on the local
  projection about home (``frames.global_to_ned``, PX4's MapProjection);
- GF_MAX_HOR_DIST / GF_MAX_VER_DIST (0 = off): horizontal distance from home, and height
  above home, beyond which the vehicle is in breach;
- GF_ACTION: 0 none, 1 warning, 2 Hold mode (the default), 3 Return mode, 4 Terminate, 5 Land
  mode. 4 is refused here (PARAM_SET names it): terminating drops a flying vehicle, which
  nothing sent to this SITL may do.
A circle of radius 0 contains nothing (MAVSDK's geofence example uploads one as a placeholder,
and beside a polygon it changes nothing, as on PX4).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from flight_common import frames
from flight_common.types import MissionItem
from mavlink_bridge.link import mavlink2 as mavlink

M = mavlink
GF_ACTIONS = {0: "none", 1: "warning", 2: "hold", 3: "return", 4: "terminate", 5: "land"}
GF_ACTION_DEFAULT = 2
CHECK_INTERVAL_S = 0.2          # navigator's GEOFENCE_CHECK_INTERVAL_US (200 ms)
POLYGONS = {M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION: True, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False}
CIRCLES = {M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION: True, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION: False}


class FenceError(ValueError):
    """A fence list that cannot be read: the message names the item."""


@dataclass(frozen=True)
class Area:
    inclusion: bool
    vertices: tuple = ()               # ((north, east), …) [m], a polygon's
    center: tuple = (0.0, 0.0)         # a circle's (north, east) [m]
    radius_m: float = 0.0              # a circle's; 0 for a polygon

    def contains(self, n: float, e: float) -> bool:
        if not self.vertices:
            return math.hypot(n - self.center[0], e - self.center[1]) < self.radius_m
        return inside_polygon(self.vertices, n, e)


def inside_polygon(vertices, n: float, e: float) -> bool:
    """Crossing-number test (PX4's Geofence::insidePolygon, after W. Randolph Franklin)."""
    inside = False
    j = len(vertices) - 1
    for i in range(len(vertices)):
        (ni, ei), (nj, ej) = vertices[i], vertices[j]
        if (ei > e) != (ej > e) and n < (nj - ni) * (e - ei) / (ej - ei) + ni:
            inside = not inside
        j = i
    return inside


def _local(item: MissionItem, home) -> tuple[float, float]:
    n, e, _ = frames.global_to_ned(item.x * 1e-7, item.y * 1e-7, home[2], home)
    return n, e


def areas_of(items: list[MissionItem], home) -> list[Area]:
    """The fence list as areas (``home``: lat, lon [deg], alt AMSL [m] of the local origin)."""
    out, i = [], 0
    while i < len(items):
        it = items[i]
        if it.command in POLYGONS:
            n = int(it.params[0] + 0.5)
            group = items[i:i + n]
            if n < 3 or len(group) < n or any(g.command != it.command for g in group):
                raise FenceError(f"fence item {it.seq}: a polygon of {n} vertices is not followed by them")
            out.append(Area(POLYGONS[it.command], vertices=tuple(_local(g, home) for g in group)))
            i += n
            continue
        if it.command in CIRCLES:
            r = float(it.params[0])
            if not (math.isfinite(r) and r >= 0.0):
                raise FenceError(f"fence item {it.seq}: circle radius {r} is not a distance")
            out.append(Area(CIRCLES[it.command], center=_local(it, home), radius_m=r))
        i += 1
    return out


@dataclass(frozen=True)
class Limits:
    max_hor_m: float = 0.0        # GF_MAX_HOR_DIST (0: off)
    max_ver_m: float = 0.0        # GF_MAX_VER_DIST (0: off)


def breach(areas: list[Area], limits: Limits, p_ned) -> str | None:
    """Why the position ``p_ned`` [m, NED about home] is outside the fence, or None."""
    n, e, d = p_ned
    if limits.max_hor_m > 0.0 and math.hypot(n, e) > limits.max_hor_m:
        return f"{math.hypot(n, e):.1f} m from home, beyond GF_MAX_HOR_DIST {limits.max_hor_m:g} m"
    if limits.max_ver_m > 0.0 and -d > limits.max_ver_m:
        return f"{-d:.1f} m above home, beyond GF_MAX_VER_DIST {limits.max_ver_m:g} m"
    for a in areas:
        if not a.inclusion and a.contains(n, e):
            return "inside an exclusion area"
    inclusions = [a for a in areas if a.inclusion]
    if inclusions and not any(a.contains(n, e) for a in inclusions):
        return "outside the inclusion area"
    return None


class GeofenceWatch:
    """Checks every CHECK_INTERVAL_S of sim time; a breach (inside → outside) calls the
    action once, as PX4's failsafe does (cleared by a mode change or disarm: it triggers again
    only after the vehicle has been inside)."""

    def __init__(self, items, home):
        """``items``: () → the stored fence list; ``home``: (lat, lon, alt AMSL)."""
        self.items, self.home = items, home
        self.limits = Limits()
        self.action = GF_ACTION_DEFAULT
        self._source: list | None = None
        self._areas: list[Area] = []
        self._next_s = -math.inf
        self.breached: str | None = None
        self.breaches = 0
        self.error: str | None = None        # why the stored list could not be read (no fence then)

    def areas(self) -> list[Area]:
        src = self.items()
        if src is not self._source:          # a new upload: read it once
            self._source = src
            try:
                self._areas, self.error = areas_of(src, self.home), None
            except FenceError as e:
                self._areas, self.error = [], str(e)
        return self._areas

    def check(self, t_s: float, p_ned) -> str | None:
        """The reason of a new breach at ``t_s`` (None: inside, still in the same breach, or
        not time to check yet)."""
        if t_s < self._next_s or self.action == 0:
            return None
        self._next_s = t_s + CHECK_INTERVAL_S
        why = breach(self.areas(), self.limits, p_ned)
        new = why is not None and self.breached is None
        self.breached = why
        if new:
            self.breaches += 1
        return why if new else None
