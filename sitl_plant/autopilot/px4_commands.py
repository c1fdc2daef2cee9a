"""The PX4 personality's commander beyond arm / take-off / land: MAV_CMD_DO_REPOSITION (goto:
Hold at a place), MAV_CMD_DO_ORBIT, and the geofence with GF_ACTION; and the onboard loops
that fly their setpoints with PX4's position control. Pure (sim time from ``now()``).

Read in PX4-Autopilot (the v1.14/v1.15 line's stored copies):
- src/modules/commander/Commander.cpp ``handle_command``: DO_REPOSITION needs param2's bit 0
  (MAV_DO_REPOSITION_FLAGS_CHANGE_MODE) and no other bit, else UNSUPPORTED; then the mode
  becomes AUTO_LOITER (Hold), ACCEPTED, armed or not. DO_ORBIT switches to the Orbit mode
  (POSCTL with sub mode ORBIT on the wire). Decision: an orbit is TEMPORARILY_REJECTED while
  disarmed (PX4's mode switch would be taken, and the vehicle would sit on the ground).
- src/modules/navigator/navigator_main.cpp (DO_REPOSITION, only while armed): param4 yaw (NaN:
  keep the heading; PX4's MPC_YAW_MODE 0 would face the target: decision, the heading is
  kept), param5/6 lat/lon with param7 altitude AMSL (NaN: the current altitude); lat/lon NaN
  but altitude or yaw given: the place of the current setpoint; all three NaN: stop at the
  braking point (``preproject_stop_point``: p + v|v|/(2·MPC_ACC_HOR)); param1 > 0 the ground
  speed, else MPC_XY_CRUISE. A target outside the geofence (GF_ACTION not 0) is not taken,
  "Reposition is outside geofence", as v1.15's navigator says.
- COMMAND_INT as src/modules/mavlink/mavlink_receiver.cpp ``handle_message_command_int`` takes
  it: x, y in 1e7 degrees (INT32_MAX both: not given, NaN; 0x7ff80000 both, a NaN sent as an
  int: DENIED, counted here as an invalid field), z as param7, the frame not read: the
  altitude is AMSL whatever the frame says (MAVSDK's do_orbit sends an AMSL altitude in
  MAV_FRAME_GLOBAL_RELATIVE_ALT, and PX4 flies it at that AMSL altitude). COMMAND_LONG:
  param5/6 degrees, param7 AMSL.
- the geofence (``geofence``): checked every 200 ms while armed and in the air, in every mode
  (OFFBOARD too, as PX4's failsafe does); a new breach says "Geofence breached: <why>" and does
  GF_ACTION: 1 says only that, 2 holds (AUTO.LOITER) at the braking point from where the breach
  was found (PX4's Loiter on a multicopter, ``preproject_stop_point``), 3 returns
  (AUTO.RTL), 5 lands (AUTO.LAND); arming is denied outside the fence (GF_ACTION ≥ 2), as
  PX4's geofence arming check.
- the mission (``mission_mode``): AUTO.MISSION by MAV_CMD_DO_SET_MODE / SET_MODE (main 4, sub 4)
  or MAV_CMD_MISSION_START, which v1.15's Commander.cpp answers by switching to AUTO.MISSION
  and arming (param1, the first item, −1 or an item of the mission, else DENIED). A mission
  this SITL cannot fly (an item it does not fly: DO_JUMP, NAV_LOITER_UNLIM, …; no mission) is
  DENIED with a STATUSTEXT naming the item, before anything moves (PX4 checks its missions'
  feasibility on upload and refuses Mission mode for an invalid one; decision: the check here
  is at the start, and PX4's skipping of DO_ items it does not act on is not followed: only
  DO_CHANGE_SPEED and DO_LAND_START are passed over). Armed, the mission starts at its current
  item (MISSION_SET_CURRENT), or at its first once finished; disarmed, the mode is taken and
  the mission flies at arming. MISSION_SET_CURRENT in flight: on from that item at once.
  Leaving the mode pauses it: back in AUTO.MISSION it starts afresh from the item that was
  current.
"""
from __future__ import annotations

import math
from dataclasses import replace

from flight_common import frames
from mavlink_bridge.link import mavlink2 as mavlink
from flight_common.mission_plan import PX4_PLAN, MissionRefused
from mavlink_bridge.messages import MAIN_AUTO, MAIN_POSCTL, SUB_AUTO_MISSION

from sitl_plant.autopilot.commander import LAND, LOITER, Commander, InvalidCommand
from sitl_plant.autopilot.geofence import GeofenceWatch, breach
from sitl_plant.autopilot.mission_mode import AutoRules, MissionRun, plan_stored, refusal_text
from sitl_plant.autopilot.onboard import OnboardLoops
from sitl_plant.autopilot.orbit import FRONT_TO_CENTER, UNCHANGED, OrbitTask
from sitl_plant.autopilot.params import INT32, REAL32, ParamDef, ParamError
from sitl_plant.autopilot.px4_goto import BrakeTask, LineTask, Speeds

M = mavlink
SUB_POSCTL_ORBIT = 1                    # PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT
ORBIT = (MAIN_POSCTL, SUB_POSCTL_ORBIT)
MISSION = (MAIN_AUTO, SUB_AUTO_MISSION)
# PX4 v1.15's defaults: MPC_ACC_HOR 3, MPC_Z_V_AUTO_UP 3, MPC_Z_V_AUTO_DN 1.5, MPC_TKO_SPEED 1.5 m/s
PX4_AUTO = AutoRules(PX4_PLAN, 3.0, 3.0, 1.5, 1.5, takeoff_inserted=True, rtl_leaves_mission=True)
CHANGE_MODE = M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
INT32_MAX = 2**31 - 1
NAN_AS_INT = 0x7ff80000             # a float NaN's bits sent in x and y
NAN = math.nan


def _fin(*v) -> bool:
    return all(math.isfinite(x) for x in v)


def place_of(msg, p) -> tuple[float, float, float]:
    """(lat, lon [deg], altitude AMSL [m]) of a COMMAND_INT / COMMAND_LONG, NaN where not given."""
    if msg.get_type() != "COMMAND_INT":
        lat, lon, alt = p[4], p[5], p[6]
    else:
        if msg.x == NAN_AS_INT and msg.y == NAN_AS_INT:
            raise InvalidCommand(f"command {msg.command}: x/y invalid (a NaN sent as an int)")
        given = not (msg.x == INT32_MAX and msg.y == INT32_MAX)
        lat, lon = (msg.x * 1e-7, msg.y * 1e-7) if given else (NAN, NAN)
        alt = msg.z
    if _fin(lat, lon) and not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
        raise InvalidCommand(f"command {msg.command}: lat {lat}, lon {lon} is not on the earth")
    if math.isinf(alt) or (_fin(alt) and abs(alt) > 1e5):
        raise InvalidCommand(f"command {msg.command}: altitude {alt} m is not one")
    return lat, lon, alt


class Px4Commander(Commander):
    """PX4's commander with Hold-at-a-place, Orbit and the geofence (``home``: lat, lon [deg],
    alt AMSL [m] of the local origin; ``fence_items``: () → the stored fence list)."""

    def __init__(self, settings, home, fence_items=lambda: [], missions=lambda: None, **hooks):
        """``missions``: () → the mission protocol's store (``missions.MissionProtocol``) or None."""
        super().__init__(settings, **hooks)
        self.home = tuple(home)
        self.task = None                     # a LineTask (Hold at a place) or an OrbitTask
        self.speeds = Speeds()
        self.fence = GeofenceWatch(fence_items, self.home)
        self.missions = missions
        self.mission_run: MissionRun | None = None      # the mission flown in AUTO.MISSION
        self.landed_now = True                          # the land detector's last answer

    def mode_name(self) -> str:
        return "POSCTL.ORBIT" if self.mode == ORBIT else super().mode_name()

    def set_mode(self, main: int, sub: int = 0) -> None:
        if (main, sub) != self.mode:
            self.task = None
            if self.mission_run is not None and not self.mission_run.finished:
                self.missions().current = self.mission_run.current      # paused: resumed from here
            self.mission_run = None
        super().set_mode(main, sub)

    # ------------------------------------------------------------------ AUTO.MISSION
    def request_mode(self, base_mode: float, main: float, sub: float) -> int:
        if all(math.isfinite(v) for v in (base_mode, main, sub)) and (int(main), int(sub)) == MISSION \
                and int(base_mode) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return self.mission_mode()
        return super().request_mode(base_mode, main, sub)

    def _plan(self, announce: bool = True):
        """The stored mission's legs from where the vehicle is, or None (refused, said)."""
        store = self.missions()
        items = store.mission() if store is not None else []
        done = store is None or not items
        try:
            return plan_stored(items, self.home, self.where().p_ned_m, PX4_AUTO, self.speeds.xy_cruise_mps,
                               0 if done else store.current)
        except MissionRefused as e:
            if announce:
                self.text(M.MAV_SEVERITY_CRITICAL, refusal_text(e))
            return None

    def mission_mode(self) -> int:
        """AUTO.MISSION: DENIED for a mission it cannot fly; flown now if armed."""
        if self._plan() is None:
            return M.MAV_RESULT_DENIED
        self.set_mode(*MISSION)
        if self.armed and self.mission_run is None:
            self._start_run()
        return M.MAV_RESULT_ACCEPTED

    def mission_start(self, first: float, landed: bool) -> int:
        """MAV_CMD_MISSION_START: AUTO.MISSION and arm (Commander.cpp, VEHICLE_CMD_MISSION_START)."""
        store = self.missions()
        total = len(store.mission()) if store is not None else 0
        if not (math.isfinite(first) and -1 <= first < max(total, 1)):
            self.text(M.MAV_SEVERITY_CRITICAL, "Mission start denied")
            return M.MAV_RESULT_DENIED
        if first >= 0 and store is not None:
            store.current = int(first)
        if self._plan() is None:
            return M.MAV_RESULT_DENIED
        self.set_mode(*MISSION)
        if not self.armed:
            result = self.arm(1.0, 0.0, landed)
            if result != M.MAV_RESULT_ACCEPTED:
                self.text(M.MAV_SEVERITY_CRITICAL, "Mission start denied")
            return result
        if self.mission_run is None:
            self._start_run()
        return M.MAV_RESULT_ACCEPTED

    def _start_run(self) -> None:
        legs = self._plan()
        if legs is None:
            self.hold()
            return
        s = self.where()
        self.mission_run = MissionRun(legs, PX4_AUTO, s.p_ned_m, self._yaw(), self.now(), self.landed_now)
        self.mission_events(self.mission_run.events)

    def mission_events(self, events) -> None:
        store = self.missions()
        for kind, seq in events:
            if kind == "current" and store is not None:
                store.current = seq
            elif kind == "rtl":
                self.rtl()
            elif kind == "finished":
                store.current = 0
                self.text(M.MAV_SEVERITY_INFO, "Mission finished, landed" if self.landed_now
                          else "Mission finished, loitering")

    def takeoff(self, alt_amsl_m: float) -> int:
        self.task = None
        return super().takeoff(alt_amsl_m)

    def hold(self) -> None:
        """AUTO.LOITER at the braking point, whatever the vehicle flew before (PX4's Loiter on a
        multicopter: ``preproject_stop_point``)."""
        self.set_mode(*LOITER)
        s = self.where()
        self.task = BrakeTask(s.p_ned_m, s.v_ned_mps, self.now(), self._yaw(), self.speeds.acc_hor_mps2)
        self.hold_sp, self.hold_yaw = self.task.target, self.task.yaw

    def _yaw(self) -> float:
        return frames.quat_to_euler(self.where().q_ned_frd)[2]

    def _local(self, lat: float, lon: float) -> tuple[float, float]:
        n, e, _ = frames.global_to_ned(lat, lon, self.home[2], self.home)
        return n, e

    # ------------------------------------------------------------------ DO_REPOSITION
    def reposition(self, speed: float, flags: float, yaw: float, lat: float, lon: float, alt: float) -> int:
        if not _fin(flags) or int(flags) & CHANGE_MODE == 0 or int(flags) & ~CHANGE_MODE:
            return M.MAV_RESULT_UNSUPPORTED
        self.set_mode(*LOITER)
        if not self.armed:                   # navigator takes the place only when armed
            return M.MAV_RESULT_ACCEPTED
        if not (_fin(lat, lon) or _fin(alt) or _fin(yaw)):     # all NaN: pause, stop where it can
            self.hold()
            return M.MAV_RESULT_ACCEPTED
        target = self._reposition_target(yaw, lat, lon, alt)
        why = breach(self.fence.areas(), self.fence.limits, target) if self.fence.action else None
        if why is not None:
            self.text(M.MAV_SEVERITY_CRITICAL, "Reposition is outside geofence")
            return M.MAV_RESULT_ACCEPTED
        s = self.where()
        heading = yaw if _fin(yaw) else self._yaw()
        speeds = self.speeds if not (_fin(speed) and speed > 0) else \
            Speeds(speed, self.speeds.acc_hor_mps2, self.speeds.z_up_mps, self.speeds.z_dn_mps)
        self.task = LineTask(s.p_ned_m, target, self.now(), heading, speeds)
        self.hold_sp, self.hold_yaw = target, heading
        return M.MAV_RESULT_ACCEPTED

    def _reposition_target(self, yaw: float, lat: float, lon: float, alt: float):
        p = self.where().p_ned_m
        down = self.home[2] - alt if _fin(alt) else p[2]
        if _fin(lat, lon):
            return (*self._local(lat, lon), down)
        n, e = self.task.target[:2] if isinstance(self.task, (LineTask, BrakeTask)) else self.hold_sp[:2]
        return (n, e, down)                  # the place of the current setpoint

    # ------------------------------------------------------------------ DO_ORBIT
    def orbit(self, radius: float, velocity: float, yaw_behaviour: float, lat: float, lon: float,
              alt: float) -> int:
        if not self.armed:
            self.text(M.MAV_SEVERITY_CRITICAL, "Orbit denied: disarmed")
            return M.MAV_RESULT_TEMPORARILY_REJECTED
        prev = self.task if isinstance(self.task, OrbitTask) else None
        s = self.where()
        r = abs(radius) if _fin(radius) else (prev.r if prev else 1.0)
        cw = radius > 0 if _fin(radius) else (prev.v > 0 if prev else True)
        v = abs(velocity) if _fin(velocity) else (abs(prev.v) if prev else 1.0)
        keep = prev.yaw_behaviour if prev else FRONT_TO_CENTER
        yb = int(yaw_behaviour + 0.5) if _fin(yaw_behaviour) else keep
        yb = keep if yb == UNCHANGED else yb
        if not 0 <= yb <= UNCHANGED:
            raise InvalidCommand(f"DO_ORBIT param3 {yaw_behaviour} is no ORBIT_YAW_BEHAVIOUR")
        center = self._local(lat, lon) if _fin(lat, lon) else (prev.center if prev else s.p_ned_m[:2])
        down = self.home[2] - alt if _fin(alt) else (prev.down if prev else s.p_ned_m[2])
        task = OrbitTask(center, down, r, v if cw else -v, yb, s.p_ned_m, self._yaw(), self.now(), self.speeds)
        self.set_mode(*ORBIT)
        self.task = task
        return M.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ the geofence
    def arm(self, value: float, force_magic: float, landed: bool) -> int:
        if value == 1.0 and not self.armed and self.fence.action >= 2:
            why = breach(self.fence.areas(), self.fence.limits, self.where().p_ned_m)
            if why is not None:
                self.text(M.MAV_SEVERITY_CRITICAL, "Arming denied: vehicle outside geofence")
                return M.MAV_RESULT_DENIED
        if value == 1.0 and not self.armed and self.mode == MISSION and self._plan() is None:
            return M.MAV_RESULT_DENIED          # PX4: arming in Mission mode needs a valid mission
        result = super().arm(value, force_magic, landed)
        if self.armed and self.mode == MISSION and self.mission_run is None:
            self.landed_now = landed
            self._start_run()
        return result

    def update(self, landed: bool) -> None:
        self.landed_now = landed
        super().update(landed)
        run, store = self.mission_run, self.missions()
        if run is not None and self.mode == MISSION and self.armed:
            if not run.finished and store is not None and store.current != run.current:
                self._start_run()               # MISSION_SET_CURRENT: on from that item, as PX4 goes
                return
            self.mission_events(run.update(self.now(), self.where().p_ned_m, landed))
        if self.armed and not landed:
            why = self.fence.check(self.now(), self.where().p_ned_m)
            if why is not None:
                self.fence_breached(why)

    def fence_breached(self, why: str) -> None:
        action = self.fence.action
        self.text(M.MAV_SEVERITY_CRITICAL, f"Geofence breached: {why}")
        if action == 2:
            self.hold()
        elif action == 3:
            self.hold()
            self.rtl()
        elif action == 5:
            self.set_mode(*LAND)


class Px4OnboardLoops(OnboardLoops):
    """PX4's loops, with the commander's task (Hold at a place, Orbit) flown in its modes."""

    def own_mode_setpoint(self, s):
        c = self.commander
        task = getattr(c, "task", None)
        if isinstance(task, OrbitTask) and c.mode == ORBIT:
            return task.setpoint(s.p_ned_m, frames.quat_to_euler(s.q_ned_frd)[2], c.now())
        if isinstance(task, (LineTask, BrakeTask)) and c.mode == LOITER:
            return task.at(c.now())
        run = getattr(c, "mission_run", None)
        if run is not None and c.mode == MISSION:
            return run.setpoint(c.now(), self.gains.land_speed_mps)
        return super().own_mode_setpoint(s)


def command_handlers(commander: Px4Commander, msg, landed=lambda: True) -> dict:
    """The PX4 commands of this module: MAV_CMD → handler(params) → MAV_RESULT (``landed``: ()
    → the plant on the ground, for MISSION_START's arming)."""
    return {
        M.MAV_CMD_DO_REPOSITION: lambda p: commander.reposition(p[0], p[1], p[3], *place_of(msg, p)),
        M.MAV_CMD_DO_ORBIT: lambda p: commander.orbit(p[0], p[1], p[2], *place_of(msg, p)),
        M.MAV_CMD_MISSION_START: lambda p: commander.mission_start(p[0], landed()),
    }


def orbit_status_encode(mav, t_us: int, commander):
    """ORBIT_EXECUTION_STATUS while an orbit is flown (None otherwise: PX4 sends it only then)."""
    task = getattr(commander, "task", None)
    if not isinstance(task, OrbitTask) or commander.mode != ORBIT:
        return None
    r, lat, lon, alt = task.status(commander.home)
    return mav.orbit_execution_status_encode(t_us, r, M.MAV_FRAME_GLOBAL, lat, lon, alt)


def _gf_action(commander: Px4Commander):
    def set_(value: float) -> None:
        if int(value) == 4:
            raise ParamError("GF_ACTION = 4 (terminate: the vehicle falls) is not taken here")
        commander.fence.action = int(value)
    return (lambda: commander.fence.action), set_


def _fence_limit(commander: Px4Commander, field: str):
    return (lambda: getattr(commander.fence.limits, field),
            lambda v: setattr(commander.fence, "limits", replace(commander.fence.limits, **{field: v})))


def _cruise(commander: Px4Commander):
    return (lambda: commander.speeds.xy_cruise_mps,
            lambda v: setattr(commander, "speeds", replace(commander.speeds, xy_cruise_mps=v)))


def command_params(commander: Px4Commander) -> list[ParamDef]:
    """GF_ACTION, GF_MAX_HOR_DIST, GF_MAX_VER_DIST (geofence_params.yaml) and MPC_XY_CRUISE
    (3–20 m/s, default 5: the speed of a reposition and of an orbit's approach)."""
    return [ParamDef("GF_ACTION", INT32, 0, 5, *_gf_action(commander)),
            ParamDef("GF_MAX_HOR_DIST", REAL32, 0.0, 10000.0, *_fence_limit(commander, "max_hor_m")),
            ParamDef("GF_MAX_VER_DIST", REAL32, 0.0, 10000.0, *_fence_limit(commander, "max_ver_m")),
            ParamDef("MPC_XY_CRUISE", REAL32, 3.0, 20.0, *_cruise(commander))]
