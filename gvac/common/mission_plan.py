"""A vehicle's mission → legs: the reader lives in ``flight_common.mission_plan`` (the SITL's
own AUTO.MISSION / AUTO reads missions with it too, and sitl_plant may not import gvac); this
module names it where gvac's code has always found it."""
from flight_common.mission_plan import (  # noqa: F401
    ARDUCOPTER_PLAN, DO_CHANGE_SPEED, DO_LAND_START, FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT,
    FRAME_GLOBAL_RELATIVE_ALT_INT, FRAME_MISSION, NAMES, NAV_LAND, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH,
    NAV_TAKEOFF, NAV_WAYPOINT, PX4_PLAN, Leg, MissionRefused, Places, PlanRules, plan_mission, reached)
