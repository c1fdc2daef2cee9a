"""The SITL flies its own stored mission, in process (pymavlink frames through the server's
handlers, sim time, no socket): PX4's AUTO.MISSION (MISSION_START, SET_MODE) and ArduCopter's
AUTO (arm in GUIDED, AUTO, MISSION_START), each item reached within its acceptance radius in
order, the speed within DO_CHANGE_SPEED's, MISSION_CURRENT / MISSION_ITEM_REACHED, landed and
disarmed at the end; and the refusals, with the item named."""
import math

import pytest

from flight_common import frames
from tests.test_personality import FakeLink, decoded_from, server
from tests.test_px4_offboard import CLIENT, M, command, px4, texts  # noqa: F401 (px4: a fixture)

ACCEPTED = M.MAV_RESULT_ACCEPTED
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
NAN = math.nan


def upload(srv, link, rows):
    """Upload (command, frame, p1, p2, north, east, up) rows through the mission protocol;
    the MISSION_ACK's result."""
    home = srv.opt.home
    msgs = []
    for seq, (cmd, frame, p1, p2, n, e, up) in enumerate(rows):
        lat, lon, _ = frames.ned_to_global((n, e, 0.0), home) if (n, e) != (0.0, 0.0) else (0.0, 0.0, 0.0)
        msgs.append(CLIENT.mission_item_int_encode(1, 1, seq, frame, cmd, 0, 1, p1, p2, 0.0, NAN,
                                                   round(lat * 1e7), round(lon * 1e7), up, 0))
    srv.on_message(link, decoded_from(CLIENT, CLIENT.mission_count_encode(1, 1, len(msgs), 0)))
    for msg in msgs:
        srv.on_message(link, decoded_from(CLIENT, msg))
    return [m for m in link.sent if m.get_type() == "MISSION_ACK"][-1].type


def fly_until(srv, link, done, limit_s: float, every_s: float = 0.1, after_s: float = 1.0):
    """Physics steps until ``after_s`` after ``done()``, or ``limit_s``; the vehicle's (t,
    position, speed) each ``every_s``, and every MISSION_ITEM_REACHED / MISSION_CURRENT seq sent
    (streams sent as the server sends them)."""
    track, reached, current = [], [], []
    every, end = int(round(every_s / srv.plant.dt)), math.inf
    for i in range(int(round(limit_s / srv.plant.dt))):
        srv.physics_step()
        for mid in link.schedule.take_due(srv.plant.steps):
            for msg in srv.telemetry.messages(link.mav, mid):
                if msg.get_type() == "MISSION_ITEM_REACHED" and (not reached or reached[-1] != msg.seq):
                    reached.append(msg.seq)
                if msg.get_type() == "MISSION_CURRENT" and (not current or current[-1] != msg.seq):
                    current.append(msg.seq)
        if i % every == 0:
            s = srv.plant.true_state()
            track.append((srv.plant.t, s.p_ned_m, math.hypot(s.v_ned_mps[0], s.v_ned_mps[1])))
        if end == math.inf and done():
            end = srv.plant.t + after_s
        if srv.plant.t >= end:
            break
    return track, reached, current


def px4_rows():
    """Take-off to 5 m, a waypoint 12 m north (radius 0.5 m, hold 1 s), speed 2 m/s, a waypoint
    12 m east of it (radius 0.5 m), a 2 s loiter back near home, land there."""
    return [(M.MAV_CMD_NAV_TAKEOFF, REL, 0.0, 0.0, 0.0, 0.0, 5.0),
            (M.MAV_CMD_NAV_WAYPOINT, REL, 1.0, 0.5, 12.0, 0.0, 5.0),
            (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_FRAME_MISSION, 1.0, 2.0, 0.0, 0.0, 0.0),
            (M.MAV_CMD_NAV_WAYPOINT, REL, 0.0, 0.5, 12.0, 12.0, 5.0),
            (M.MAV_CMD_NAV_LOITER_TIME, REL, 2.0, 0.0, 2.0, 2.0, 4.0),
            (M.MAV_CMD_NAV_LAND, REL, 0.0, 0.0, 2.0, 2.0, 0.0)]


@pytest.mark.slow
def test_px4_flies_its_mission_in_auto_mission_and_lands_disarmed(px4):
    srv, link = px4
    for mid in (M.MAVLINK_MSG_ID_MISSION_CURRENT, M.MAVLINK_MSG_ID_MISSION_ITEM_REACHED):    # as PX4's link
        link.schedule.set_rate(mid, srv.personality.offboard_streams[mid], 0)
    assert upload(srv, link, px4_rows()) == M.MAV_MISSION_ACCEPTED
    # MISSION_START: AUTO.MISSION and arm, as PX4's commander does
    assert command(srv, link, M.MAV_CMD_MISSION_START, 0.0, 0.0) == ACCEPTED
    c = srv.commander
    assert c.armed and c.mode_name() == "AUTO.MISSION"
    hb = srv.telemetry.heartbeat(link.mav)
    assert hb.custom_mode == (4 << 16) | (4 << 24)          # PX4 main mode AUTO, sub mode MISSION
    track, reached, current = fly_until(srv, link, lambda: not c.armed, 90.0)
    assert not c.armed and srv.plant.landed
    run_log = c.mission_run.reached_log
    assert [r[0] for r in run_log] == [0, 1, 3, 4, 5]                 # in order; DO_CHANGE_SPEED passed over
    assert reached == [0, 1, 3, 4, 5] and current[:4] == [0, 1, 3, 4]
    legs = {leg.seq: leg for leg in c.mission_run.legs}
    for seq, _, p, off in run_log[1:3]:
        assert off <= 0.5 and abs(p[2] - legs[seq].target_ned_m[2]) <= 0.8      # param2: 0.5 m
    # the leg after DO_CHANGE_SPEED (2 m/s; 12 m: 0.67 s to speed at 3 m/s², 5.3 s at it): in its
    # middle at 2 m/s within 5 %, at most 20 % over it (the position control's overshoot of a
    # trapezoid without PX4's jerk limit)
    t1, t3 = run_log[1][1], run_log[2][1]
    assert t3 - t1 > 6.0
    cruise = [v for t, _, v in track if t1 + 2.0 < t < t1 + 5.0]
    assert sum(cruise) / len(cruise) == pytest.approx(2.0, rel=0.05)
    assert max(v for t, _, v in track if t1 < t < t3) <= 2.0 * 1.2
    # before it, MPC_XY_CRUISE's 5 m/s on a 12 m leg (a 3 m/s² trapezoid reaches 5 m/s for 1.2 s)
    assert 5.0 * 0.9 <= max(v for t, _, v in track if run_log[0][1] < t < t1) <= 5.0 * 1.2
    p = srv.plant.true_state().p_ned_m
    assert math.hypot(p[0] - 2.0, p[1] - 2.0) < 0.5                     # landed at NAV_LAND's place
    assert "Mission finished, landed" in texts(srv) and "Disarmed by landing" in texts(srv)


def test_px4_on_the_ground_climbs_before_a_first_waypoint(px4):
    """No NAV_TAKEOFF first: PX4 climbs in place to the first waypoint's altitude, then flies."""
    srv, link = px4
    rows = [(M.MAV_CMD_NAV_WAYPOINT, REL, 0.0, 1.0, 6.0, 0.0, 4.0),
            (M.MAV_CMD_NAV_WAYPOINT, REL, 0.0, 1.0, 6.0, 0.0, 4.0)]
    assert upload(srv, link, rows) == M.MAV_MISSION_ACCEPTED
    # DO_SET_MODE AUTO (4) / MISSION (4), as MAVSDK's start_mission sends it, taken disarmed:
    # the mission flies at arming
    assert command(srv, link, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4.0, 4.0) == ACCEPTED
    c = srv.commander
    assert c.mode_name() == "AUTO.MISSION" and c.mission_run is None
    assert command(srv, link, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == ACCEPTED
    assert c.mission_run.phase == "climb"
    track, _, _ = fly_until(srv, link, lambda: c.mission_run.phase == "fly", 10.0, after_s=0.0)
    p = srv.plant.true_state().p_ned_m
    assert abs(p[2] + 4.0) <= 0.8 and math.hypot(p[0], p[1]) < 0.2        # straight up, then
    fly_until(srv, link, lambda: c.mission_run.finished, 15.0)
    assert c.mission_run.finished and c.mode_name() == "AUTO.MISSION"     # loiters there
    assert "Mission finished, loitering" in texts(srv)
    assert math.dist(srv.plant.true_state().p_ned_m, (6.0, 0.0, -4.0)) < 1.0


@pytest.mark.parametrize("cmd, frame, name", [(M.MAV_CMD_DO_JUMP, M.MAV_FRAME_MISSION, "DO_JUMP"),
                                              (M.MAV_CMD_NAV_LOITER_UNLIM, REL, "NAV_LOITER_UNLIM")])
def test_px4_refuses_a_mission_it_cannot_fly_naming_the_item(px4, cmd, frame, name):
    srv, link = px4
    rows = [(M.MAV_CMD_NAV_TAKEOFF, REL, 0.0, 0.0, 0.0, 0.0, 5.0), (cmd, frame, 0.0, 0.0, 3.0, 0.0, 5.0)]
    assert upload(srv, link, rows) == M.MAV_MISSION_ACCEPTED
    assert command(srv, link, M.MAV_CMD_MISSION_START, 0.0, 0.0) == M.MAV_RESULT_DENIED
    assert f"Mission rejected: item 1 {name}" in texts(srv)
    assert not srv.commander.armed and srv.commander.mode_name() == "AUTO.LOITER"


def test_px4_mission_start_without_a_mission_is_denied(px4):
    srv, link = px4
    assert command(srv, link, M.MAV_CMD_MISSION_START, 0.0, 0.0) == M.MAV_RESULT_DENIED
    assert command(srv, link, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4.0, 4.0) \
        == M.MAV_RESULT_DENIED
    assert "Mission rejected: no valid mission" in texts(srv) and not srv.commander.armed


# ------------------------------------------------------------------ ArduCopter's AUTO
@pytest.fixture
def ardu():
    srv = server("ardupilot")
    srv.said = []
    srv.say = srv.said.append
    yield srv, FakeLink()
    srv.close()


def ardu_rows():
    """Home (item 0, as ArduPilot keeps it), take-off to 4 m, speed 3 m/s, a waypoint 10 m north
    (param2 0.3 m: ignored, WPNAV_RADIUS 2 m), one 10 m east of it (hold 1 s), land at home."""
    return [(M.MAV_CMD_NAV_WAYPOINT, M.MAV_FRAME_GLOBAL_INT, 0.0, 0.0, 0.0, 0.0, 0.0),
            (M.MAV_CMD_NAV_TAKEOFF, REL, 0.0, 0.0, 0.0, 0.0, 4.0),
            (M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_FRAME_MISSION, 1.0, 3.0, 0.0, 0.0, 0.0),
            (M.MAV_CMD_NAV_WAYPOINT, REL, 0.0, 0.3, 10.0, 0.0, 4.0),
            (M.MAV_CMD_NAV_WAYPOINT, REL, 1.0, 0.3, 10.0, 10.0, 4.0),
            (M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_FRAME_MISSION, 0.0, 0.0, 0.0, 0.0, 0.0)]


def ardu_mode(srv, link, mode: int):
    return command(srv, link, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(mode))


@pytest.mark.slow
def test_arducopter_flies_its_mission_in_auto_and_disarms_landed(ardu):
    """Arm in GUIDED, then AUTO (MAV_CMD_MISSION_START: tests/test_mavsdk_auto_mission.py)."""
    srv, link = ardu
    for mid in (M.MAVLINK_MSG_ID_MISSION_CURRENT, M.MAVLINK_MSG_ID_MISSION_ITEM_REACHED):
        link.schedule.set_rate(mid, 5.0, 0)
    assert upload(srv, link, ardu_rows()) == M.MAV_MISSION_ACCEPTED
    assert ardu_mode(srv, link, 3) == ACCEPTED                  # AUTO while disarmed: taken
    assert command(srv, link, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == M.MAV_RESULT_FAILED
    assert "Arm: Mode not armable" in texts(srv)
    assert ardu_mode(srv, link, 4) == ACCEPTED                  # GUIDED, arm, then AUTO / MISSION_START
    assert command(srv, link, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == ACCEPTED
    assert ardu_mode(srv, link, 3) == ACCEPTED
    c = srv.commander
    assert c.mode_name() == "AUTO" and srv.telemetry.heartbeat(link.mav).custom_mode == 3
    track, reached, current = fly_until(srv, link, lambda: not c.armed, 90.0)
    assert not c.armed and srv.plant.landed
    log = c.mission_run.reached_log
    assert [r[0] for r in log] == [1, 3, 4, 5] and reached == [1, 3, 4, 5] and current[:3] == [1, 3, 4]
    for _, _, p, off in log[1:3]:
        assert off <= 2.0 and abs(p[2] + 4.0) <= 0.8                   # WPNAV_RADIUS, not param2
    t3, t4 = log[1][1], log[2][1]
    cruise = [v for t, _, v in track if t3 + 1.8 < t < t3 + 3.3]        # 10 m at 3 m/s, 2.5 m/s²
    assert sum(cruise) / len(cruise) == pytest.approx(3.0, rel=0.05)
    assert max(v for t, _, v in track if t3 < t < t4) <= 3.0 * 1.2
    p = srv.plant.true_state().p_ned_m
    assert math.hypot(p[0], p[1]) < 0.5                                 # RTL: landed at home
    assert "Disarming motors" in texts(srv)


def test_arducopter_refuses_auto_on_the_ground_without_a_takeoff(ardu):
    srv, link = ardu
    rows = ardu_rows()[:1] + [(M.MAV_CMD_NAV_WAYPOINT, REL, 0.0, 0.0, 5.0, 0.0, 4.0)]
    assert upload(srv, link, rows) == M.MAV_MISSION_ACCEPTED
    assert ardu_mode(srv, link, 4) == ACCEPTED
    assert command(srv, link, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == ACCEPTED
    assert ardu_mode(srv, link, 3) == M.MAV_RESULT_FAILED
    assert "Auto: Missing Takeoff Cmd" in texts(srv) and srv.commander.mode_name() == "GUIDED"
    rows = ardu_rows()[:2] + [(M.MAV_CMD_DO_JUMP, M.MAV_FRAME_MISSION, 1.0, 2.0, 0.0, 0.0, 0.0)]
    assert upload(srv, link, rows) == M.MAV_MISSION_ACCEPTED
    assert command(srv, link, M.MAV_CMD_MISSION_START, 0.0, 0.0) == M.MAV_RESULT_FAILED
    assert "Mission rejected: item 2 DO_JUMP" in texts(srv) and srv.commander.mode_name() == "GUIDED"


def test_the_landing_descends_fast_high_and_at_the_land_speed_low():
    from sitl_plant.autopilot.ardu_auto import auto_rules
    from sitl_plant.autopilot.ardupilot import ArduSettings
    from sitl_plant.autopilot.mission_mode import land_speed
    from sitl_plant.autopilot.px4_commands import PX4_AUTO
    # PX4: MPC_Z_V_AUTO_DN 1.5 above MPC_LAND_ALT1 10 m, MPC_LAND_SPEED 0.7 below ALT2 5 m, linear
    assert [land_speed(PX4_AUTO, h, 0.7) for h in (20.0, 10.0, 7.5, 5.0, 1.0)] == \
        pytest.approx([1.5, 1.5, 1.1, 0.7, 0.7])
    # ArduCopter: WPNAV_SPEED_DN 1.5 above LAND_ALT_LOW 10 m, LAND_SPEED 0.5 below
    ardu = auto_rules(ArduSettings())
    assert [land_speed(ardu, h, 0.5) for h in (10.5, 9.5)] == [1.5, 0.5]


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_mission_set_current_in_flight_goes_on_from_that_item(autopilot):
    srv, link = server(autopilot), FakeLink()
    try:
        head = [] if autopilot == "px4" else ardu_rows()[:1]        # ArduCopter's home, item 0
        rows = head + [(M.MAV_CMD_NAV_TAKEOFF, REL, 0.0, 0.0, 0.0, 0.0, 3.0),
                       (M.MAV_CMD_NAV_WAYPOINT, REL, 0.0, 0.0, 8.0, 0.0, 3.0),
                       (M.MAV_CMD_NAV_WAYPOINT, REL, 0.0, 0.0, 0.0, 8.0, 3.0)]
        assert upload(srv, link, rows) == M.MAV_MISSION_ACCEPTED
        if autopilot == "ardupilot":
            assert ardu_mode(srv, link, 4) == ACCEPTED
            assert command(srv, link, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == ACCEPTED
        assert command(srv, link, M.MAV_CMD_MISSION_START, 0.0, 0.0) == ACCEPTED
        c, first = srv.commander, len(head)
        fly_until(srv, link, lambda: c.mission_run.current == first + 1, 15.0, after_s=0.0)
        last = first + 2
        srv.on_message(link, decoded_from(CLIENT, CLIENT.mission_set_current_encode(1, 1, last)))
        srv.physics_step()
        assert c.mission_run.current == last
        assert c.mission_run.line.target == pytest.approx((0.0, 8.0, -3.0), abs=0.02)   # 1e-7 deg: 1 cm
    finally:
        srv.close()


def test_px4_mission_mode_with_a_nan_field_is_counted_and_denied(px4):
    srv, link = px4
    assert upload(srv, link, px4_rows()) == M.MAV_MISSION_ACCEPTED
    assert command(srv, link, M.MAV_CMD_DO_SET_MODE, NAN, 4.0, 4.0) == M.MAV_RESULT_DENIED
    assert command(srv, link, M.MAV_CMD_MISSION_START, NAN, 0.0) == M.MAV_RESULT_DENIED
    assert srv.count.invalid_field == 1 and not srv.commander.armed
    assert srv.commander.mode_name() == "AUTO.LOITER"


def test_px4_leaves_the_mission_for_auto_rtl_at_a_return_item(px4):
    srv, link = px4
    rows = [(M.MAV_CMD_NAV_TAKEOFF, REL, 0.0, 0.0, 0.0, 0.0, 2.0),
            (M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_FRAME_MISSION, 0.0, 0.0, 0.0, 0.0, 0.0)]
    assert upload(srv, link, rows) == M.MAV_MISSION_ACCEPTED
    assert command(srv, link, M.MAV_CMD_MISSION_START, 0.0, 0.0) == ACCEPTED
    c = srv.commander
    run = c.mission_run
    fly_until(srv, link, lambda: c.mode_name() != "AUTO.MISSION", 10.0, after_s=0.0)
    assert c.mode_name() == "AUTO.RTL" and c.armed
    assert [r[0] for r in run.reached_log] == [0] and run.current == 1       # the RTL item: current, not reached
