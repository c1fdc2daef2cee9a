"""ArduCopter's AUTO mode: the stored mission flown by AC_PosControl (``ardu_guided_control``, the
loops' ``fly_ref``), its legs read by the shared reader (``mission_mode``), as ArduCopter 4.5's
mode_auto.cpp, AP_Mission and GCS_MAVLink_Copter.cpp run it:
- item 0 is home and is not flown; the mission starts at item 1 (or the current item);
- AUTO is not a mode ArduCopter arms in ("Arm: Mode not armable"): the flows are arm in GUIDED
  (or another armable mode) then AUTO, or MAV_CMD_MISSION_START, which switches to AUTO and
  starts the mission (``handle_command_mission_start``; its first/last item params are not read
  here: decision); AUTO while disarmed is taken and nothing flies until armed (then the
  mission starts at once: a GCS arming sets auto_armed in a mode without manual throttle);
- armed on the ground, a mission whose first item is not NAV_TAKEOFF is refused: "Auto: Missing
  Takeoff Cmd" (ModeAuto::init), the mode unchanged (MAV_RESULT_FAILED, as a failed set_mode);
- WPNAV_SPEED (10 m/s), WPNAV_ACCEL (2.5 m/s²), WPNAV_SPEED_UP / _DN (2.5 / 1.5 m/s), the take-off
  at WPNAV_SPEED_UP, WPNAV_RADIUS (2 m; ArduCopter ignores a waypoint's param2), the descent at
  LAND_SPEED_HIGH (0: WPNAV_SPEED_DN) above LAND_ALT_LOW (10 m), LAND_SPEED (0.5 m/s) below;
- an item the SITL cannot fly refuses the mode ("Mission rejected: item N NAME"; decision: ArduCopter
  would fly up to it);
- MISSION_SET_CURRENT in flight: on from that item at once (AP_Mission::set_current_cmd);
- the end (``exit_mission``): landed, disarm at once; in the air, loiter at the last place in
  AUTO.
"""
from __future__ import annotations

import math
from dataclasses import replace

from flight_common import frames
from flight_common.mission_plan import ARDUCOPTER_PLAN, NAV_TAKEOFF, MissionRefused
from mavlink_bridge.link import mavlink2 as mavlink

from sitl_plant.autopilot.ardupilot import AUTO, ArduCommander
from sitl_plant.autopilot.mission_mode import AutoRules, MissionRun, plan_stored, refusal_text

M = mavlink
NAN3 = (math.nan, math.nan, math.nan)


def auto_rules(a) -> AutoRules:
    """ArduCopter's mission speeds from its settings (``ardupilot.ArduSettings``)."""
    return AutoRules(ARDUCOPTER_PLAN, a.wpnav_accel_mps2, a.speed_up_mps, a.speed_dn_mps, a.speed_up_mps,
                     takeoff_inserted=False, rtl_leaves_mission=False, land_alt1_m=10.0, land_alt2_m=10.0)


class ArduAutoCommander(ArduCommander):
    """ArduCommander with AUTO (``home``: lat, lon [deg], alt AMSL [m]; ``missions``: () → the
    mission protocol's store or None)."""

    def __init__(self, settings, ardu, home, missions, now, where, text, announce):
        super().__init__(settings, ardu, now, where, text, announce)
        self.home, self.missions = tuple(home), missions
        self.mission_run: MissionRun | None = None
        self.landed_now = True

    def _plan(self):
        store = self.missions()
        items = store.mission() if store is not None else []
        a = self.ardu
        start = store.current if store is not None and self.mission_run is None else 1
        try:
            return plan_stored(items, self.home, self.where().p_ned_m, auto_rules(a), a.wpnav_speed_mps, start)
        except MissionRefused as e:
            self.text(M.MAV_SEVERITY_CRITICAL, refusal_text(e))
            return None

    def change_mode(self, mode: int) -> int:
        if mode != AUTO or self.ardu_mode == AUTO:
            if mode != self.ardu_mode:
                self._pause()
            return super().change_mode(mode)
        legs = self._plan()
        if legs is None:
            return M.MAV_RESULT_FAILED
        if self.armed and self.landed_now and legs[0].command != NAV_TAKEOFF:
            self.text(M.MAV_SEVERITY_CRITICAL, "Auto: Missing Takeoff Cmd")
            return M.MAV_RESULT_FAILED
        result = super().change_mode(AUTO)
        if self.armed:
            self._start_run(legs)
        return result

    def _pause(self) -> None:
        run, store = self.mission_run, self.missions()
        if run is not None and not run.finished and store is not None:
            store.current = run.current
        self.mission_run = None

    def _start_run(self, legs) -> None:
        s = self.where()
        self.mission_run = MissionRun(legs, auto_rules(self.ardu), s.p_ned_m, frames.quat_to_euler(s.q_ned_frd)[2],
                                      self.now(), self.landed_now)
        self.guided_sessions += 1             # the position controller starts afresh
        self.mission_events(self.mission_run.events)

    def mission_start(self, landed: bool) -> int:
        """MAV_CMD_MISSION_START: AUTO (if not in it), the mission started."""
        self.landed_now = landed
        if self.ardu_mode != AUTO:
            return self.change_mode(AUTO)
        if self.mission_run is None or self.mission_run.finished:
            if not self.armed:
                return M.MAV_RESULT_FAILED
            legs = self._plan()
            if legs is None:
                return M.MAV_RESULT_FAILED
            self._start_run(legs)
        return M.MAV_RESULT_ACCEPTED

    def arm(self, value: float, force_magic: float, landed: bool) -> int:
        self.landed_now = landed
        return super().arm(value, force_magic, landed)

    def update(self, landed: bool) -> None:
        self.landed_now = landed
        super().update(landed)
        run, store = self.mission_run, self.missions()
        if run is not None and self.ardu_mode == AUTO and self.armed:
            if not run.finished and store is not None and store.current != run.current:
                self.mission_run = None             # MISSION_SET_CURRENT: on from that item
                legs = self._plan()
                if legs is not None:
                    self._start_run(legs)
                return
            self.mission_events(run.update(self.now(), self.where().p_ned_m, landed))

    def mission_events(self, events) -> None:
        store = self.missions()
        for kind, seq in events:
            if kind == "current" and store is not None:
                store.current = seq
            elif kind == "finished":
                if store is not None:
                    store.current = store.offset
                if self.landed_now:
                    self.disarm("Disarming motors")

    def auto_setpoint(self):
        """What AUTO flies now (a FlatReference), or None when AUTO does not fly."""
        run = self.mission_run
        if run is None or self.ardu_mode != AUTO or not self.armed:
            return None
        sp = run.setpoint(self.now(), self.ardu.land_speed_mps)
        return replace(sp, a_ned_mps2=NAN3)
