"""The geofence as PX4 v1.15 checks and enforces it: the areas read from a stored fence list
(polygons, circles, inclusion and exclusion), the breach test, and GF_ACTION in flight, in
process (pymavlink frames through the mission protocol, no socket, sim time)."""
import math

import pytest

from flight_common import frames
from flight_common.types import MissionItem
from sitl_plant.autopilot.geofence import CHECK_INTERVAL_S, Area, FenceError, Limits, areas_of, breach, inside_polygon
from tests.test_personality import FakeLink, decoded_from, server
from tests.test_px4_offboard import CLIENT, POS_YAW, VEL_YAW, M, command, fly, local, take_off_in_offboard, texts

HOME = (47.397742, 8.545594, 488.0)
SQUARE = ((-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0))
SMALL = ((-4.0, -4.0), (4.0, -4.0), (4.0, 4.0), (-4.0, 4.0))
INC, EXC = M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
CIRCLE_INC, CIRCLE_EXC = M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION


def item(seq, command, ne, p1):
    lat, lon, _ = frames.ned_to_global((ne[0], ne[1], 0.0), HOME)
    return MissionItem(seq, M.MAV_FRAME_GLOBAL_INT, command, (p1, 0.0, 0.0, 0.0), round(lat * 1e7),
                       round(lon * 1e7), 0.0)


def polygon(command, vertices, first=0):
    return [item(first + i, command, v, float(len(vertices))) for i, v in enumerate(vertices)]


def test_the_crossing_test_knows_inside_from_outside_of_a_concave_polygon():
    ell = ((0.0, 0.0), (10.0, 0.0), (10.0, 4.0), (4.0, 4.0), (4.0, 10.0), (0.0, 10.0))   # an L
    assert inside_polygon(ell, 2.0, 2.0) and inside_polygon(ell, 8.0, 2.0) and inside_polygon(ell, 2.0, 8.0)
    assert not inside_polygon(ell, 8.0, 8.0) and not inside_polygon(ell, -1.0, 2.0)


def test_inside_one_inclusion_and_no_exclusion_is_inside_as_px4s_check_polygons():
    items = polygon(INC, SQUARE) + polygon(EXC, ((0.0, 0.0), (5.0, 0.0), (5.0, 5.0), (0.0, 5.0)), 4) \
        + [item(8, CIRCLE_INC, (40.0, 0.0), 10.0), item(9, CIRCLE_INC, (0.0, 0.0), 0.0)]
    areas = areas_of(items, HOME)
    assert [a.inclusion for a in areas] == [True, False, True, True]
    assert areas[0].vertices[2] == pytest.approx((20.0, 20.0), abs=0.02)           # 1e-7 deg: 1 cm
    none = Limits()
    assert breach(areas, none, (-10.0, -10.0, -5.0)) is None
    assert breach(areas, none, (2.0, 2.0, -5.0)) == "inside an exclusion area"
    assert breach(areas, none, (45.0, 0.0, -5.0)) is None                          # in the circle
    assert breach(areas, none, (25.0, 0.0, -5.0)) == "outside the inclusion area"
    assert breach([], Limits(max_hor_m=30.0), (25.0, 20.0, -5.0)).endswith("beyond GF_MAX_HOR_DIST 30 m")
    assert breach([], Limits(max_ver_m=10.0), (0.0, 0.0, -10.5)).endswith("beyond GF_MAX_VER_DIST 10 m")
    assert breach([Area(True, center=(0.0, 0.0), radius_m=0.0)], none, (0.0, 0.0, 0.0)) is not None  # r 0: empty
    with pytest.raises(FenceError, match="fence item 0: a polygon of 4 vertices"):
        areas_of(polygon(INC, SQUARE)[:3], HOME)


def upload_fence(srv, link, items):
    """MAV_MISSION_TYPE_FENCE through the mission protocol, as MAVSDK's Geofence plugin uploads it."""
    F = M.MAV_MISSION_TYPE_FENCE
    srv.on_message(link, decoded_from(CLIENT, CLIENT.mission_count_encode(1, 1, len(items), F)))
    for it in items:
        assert link.sent[-1].get_type() == "MISSION_REQUEST_INT" and link.sent[-1].seq == it.seq
        srv.on_message(link, decoded_from(CLIENT, CLIENT.mission_item_int_encode(
            1, 1, it.seq, it.frame, it.command, 0, 1, *it.params, it.x, it.y, it.z, F)))
    assert link.sent[-1].get_type() == "MISSION_ACK" and link.sent[-1].type == M.MAV_MISSION_ACCEPTED


def set_int(srv, link, name: bytes, value: int):
    import struct
    wire = struct.unpack("<f", struct.pack("<i", value))[0]
    srv.on_message(link, decoded_from(CLIENT, CLIENT.param_set_encode(1, 1, name, wire, M.MAV_PARAM_TYPE_INT32)))


@pytest.fixture
def fenced():
    srv = server("px4")
    srv.said = []
    srv.say = srv.said.append
    link = FakeLink()
    upload_fence(srv, link, polygon(INC, SQUARE))
    yield srv, link
    srv.close()


def fly_north_until_breach(srv, link, speed=3.0, climb_s=5.0):
    """OFFBOARD at ``speed`` north from the centre after ``climb_s`` towards 5 m up; back: where
    the breach was met."""
    hover = local(M.MAV_FRAME_LOCAL_NED, POS_YAW, p=(0.0, 0.0, -5.0))
    take_off_in_offboard(srv, link, hover)
    fly(srv, link, hover, climb_s)
    go = local(M.MAV_FRAME_LOCAL_NED, VEL_YAW, v=(speed, 0.0, 0.0), yaw=0.0)
    while srv.commander.fence.breached is None and srv.t < 30.0:
        fly(srv, link, go, 0.01, every=1)
    return srv.plant.true_state().p_ned_m


def test_a_breach_in_offboard_brakes_and_holds_within_a_braking_distance_of_the_fence_gf_action_2(fenced):
    srv, link = fenced
    assert srv.params.wire_value(srv.params.find("GF_ACTION")) != 0     # PX4's default, 2: Hold
    at = fly_north_until_breach(srv, link)
    c = srv.commander
    # checked every 200 ms: found at most 3 m/s × 0.2 s (+ a step) past the line
    assert 20.0 < at[0] < 20.0 + 3.0 * CHECK_INTERVAL_S + 0.05
    assert c.mode_name() == "AUTO.LOITER" and "Geofence breached: outside the inclusion area" in texts(srv)
    # Hold brakes at MPC_ACC_HOR (3 m/s²) to the braking point: v²/(2a) = 1.5 m on
    v = srv.plant.true_state().v_ned_mps[0]
    assert c.hold_sp[0] - at[0] == pytest.approx(v * v / (2 * 3.0), abs=0.05)    # at, v: up to 10 ms late
    # still streaming velocity: no effect; the cascade lags the 3 m/s² stop (0.35 m measured
    # past the braking point, 1.45 m when Hold stepped the position setpoint instead)
    far = 0.0
    for _ in range(12):
        fly(srv, link, local(M.MAV_FRAME_LOCAL_NED, VEL_YAW, v=(3.0, 0.0, 0.0)), 0.5)
        far = max(far, srv.plant.true_state().p_ned_m[0] - c.hold_sp[0])
    assert far < 0.5
    assert math.dist(srv.plant.true_state().p_ned_m, c.hold_sp) < 0.2
    assert c.fence.breaches == 1 and c.mode_name() == "AUTO.LOITER"      # one breach, one action


def small_fence(link, action: int):
    """A SITL with a ±4 m square and GF_ACTION ``action``, set over the parameter protocol."""
    srv = server("px4")
    srv.said = []
    srv.say = srv.said.append
    upload_fence(srv, link, polygon(INC, SMALL))
    set_int(srv, link, b"GF_ACTION", action)
    return srv


def test_gf_action_1_only_warns_3_returns_5_lands_and_4_is_refused():
    link = FakeLink()
    srv = small_fence(link, 4)                            # terminate: refused, named, the default kept
    assert srv.commander.fence.action == 2 and srv.count.invalid_field == 1
    srv.close()
    for action, mode in ((1, "OFFBOARD"), (3, "AUTO.RTL"), (5, "AUTO.LAND")):
        srv = small_fence(link, action)
        assert srv.commander.fence.action == action
        fly_north_until_breach(srv, link, climb_s=2.0)
        assert srv.commander.mode_name() == mode and "Geofence breached: outside the inclusion area" in texts(srv)
        if action == 5:                                   # ~4 m at MPC_LAND_SPEED 0.7 m/s, then COM_DISARM_LAND 2 s
            fly(srv, link, None, 11.0)
            assert srv.plant.landed and not srv.commander.armed
        srv.close()


def test_outside_the_fence_arming_is_denied_and_a_goto_outside_is_not_taken(fenced):
    srv, link = fenced
    home = srv.opt.home
    assert command(srv, link, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_ACCEPTED
    assert command(srv, link, M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 6, home[2] + 5.0) == M.MAV_RESULT_ACCEPTED
    fly(srv, link, None, 6.0)
    lat, lon, alt = frames.ned_to_global((40.0, 0.0, -5.0), home)
    assert command(srv, link, M.MAV_CMD_DO_REPOSITION, -1.0, 1.0, 0.0, math.nan, lat, lon, alt) == M.MAV_RESULT_ACCEPTED
    assert srv.commander.task is None and "Reposition is outside geofence" in texts(srv)
    # a fence that leaves home outside: no arming there
    srv2 = server("px4")
    srv2.said = []
    srv2.say = srv2.said.append
    upload_fence(srv2, link, polygon(INC, ((30.0, 30.0), (40.0, 30.0), (40.0, 40.0), (30.0, 40.0))))
    assert command(srv2, link, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_DENIED
    assert "Arming denied: vehicle outside geofence" in texts(srv2)
    srv2.close()
