"""The PX4 personality's goto (MAV_CMD_DO_REPOSITION) and orbit (MAV_CMD_DO_ORBIT), in process
(pymavlink frames, no socket, sim time): the place flown to, the speed it is flown at, what
NaN fields keep, the orbit's radius, speed, direction and ORBIT_EXECUTION_STATUS, and the
refusals PX4 gives."""
import math

import pytest

from flight_common import frames
from sitl_plant.autopilot.orbit import ACCEL_MAX_MPS2, sanitize
from sitl_plant.autopilot.px4_goto import LineTask, Speeds, line_speed
from tests.test_personality import decoded_from
from tests.test_px4_offboard import CLIENT, M, command, fly, px4, texts  # noqa: F401 (px4: a fixture)

NAN = math.nan
ACCEPTED = M.MAV_RESULT_ACCEPTED


def command_int(srv, link, cmd, p1, p2, p3, p4, lat, lon, alt, frame=M.MAV_FRAME_GLOBAL_INT):
    """The ACK's result of a COMMAND_INT (PX4 reads no frame: z is AMSL whatever it says)."""
    x = 2**31 - 1 if math.isnan(lat) else round(lat * 1e7)
    y = 2**31 - 1 if math.isnan(lon) else round(lon * 1e7)
    n = len(link.sent)
    srv.on_message(link, decoded_from(CLIENT, CLIENT.command_int_encode(1, 1, frame, cmd, 0, 0, p1, p2, p3, p4,
                                                                         x, y, alt)))
    return [m.result for m in link.sent[n:] if m.get_type() == "COMMAND_ACK"][0]


def airborne(srv, link, alt_m=5.0):
    home = srv.opt.home
    assert command(srv, link, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0) == ACCEPTED
    assert command(srv, link, M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, home[2] + alt_m) == ACCEPTED
    fly(srv, link, None, 6.0)
    assert srv.commander.mode_name() == "AUTO.LOITER"


def pos(srv):
    return srv.plant.true_state().p_ned_m


def test_a_line_has_a_trapezoid_at_the_cruise_speed_and_ends_on_the_target():
    task = LineTask((0.0, 0.0, 0.0), (30.0, 0.0, 0.0), 0.0, 0.0, Speeds(5.0, 3.0))
    # 5/3 s to speed (4.17 m), 21.67 m at 5 m/s (4.33 s), 5/3 s to stop: 7.67 s in all
    assert task.duration_s == pytest.approx(2 * 5.0 / 3.0 + (30.0 - 25.0 / 3.0) / 5.0)
    assert task.at(3.0).v_ned_mps[0] == pytest.approx(5.0) and task.at(0.5).a_ned_mps2[0] == pytest.approx(3.0)
    assert task.at(100.0).p_ned_m == (30.0, 0.0, 0.0) and task.at(100.0).v_ned_mps == (0.0, 0.0, 0.0)
    short = LineTask((0.0, 0.0, 0.0), (3.0, 0.0, 0.0), 0.0, 0.0, Speeds(5.0, 3.0))    # a triangle
    assert short.v == pytest.approx(3.0) and short.duration_s == pytest.approx(2.0)
    # a climb is limited by MPC_Z_V_AUTO_UP (3 m/s), a descent by _DN (1.5 m/s)
    assert line_speed((0.0, 0.0, -10.0), Speeds()) == pytest.approx(3.0)
    assert line_speed((4.0, 0.0, 3.0), Speeds()) == pytest.approx(min(5.0 / 0.8, 1.5 / 0.6))


def test_goto_flies_to_the_place_at_mpc_xy_cruise_and_holds_there_within_0_3_m(px4):
    srv, link = px4
    airborne(srv, link)
    target = (20.0, 10.0, -8.0)
    lat, lon, alt = frames.ned_to_global(target, srv.opt.home)
    assert command_int(srv, link, M.MAV_CMD_DO_REPOSITION, -1.0, M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0.0, NAN,
                       lat, lon, alt) == ACCEPTED
    assert srv.commander.mode_name() == "AUTO.LOITER"
    fly(srv, link, None, 2.5)                               # in the cruise (it takes 5.3 s)
    v = srv.plant.true_state().v_ned_mps
    assert math.hypot(v[0], v[1]) == pytest.approx(5.0, rel=0.05)          # MPC_XY_CRUISE
    fly(srv, link, None, 10.0)
    assert math.dist(pos(srv), target) < 0.3, pos(srv)
    # COMMAND_LONG, lat/lon NaN: the altitude changes, the place stays; param1 the ground speed
    assert command(srv, link, M.MAV_CMD_DO_REPOSITION, 2.0, 1.0, NAN, NAN, NAN, NAN, srv.opt.home[2] + 4.0) == ACCEPTED
    assert srv.commander.task.target == pytest.approx((20.0, 10.0, -4.0), abs=0.02)   # 1e-7 deg: 1 cm
    fly(srv, link, None, 8.0)
    assert math.dist(pos(srv), (20.0, 10.0, -4.0)) < 0.3
    lat, lon, _ = frames.ned_to_global((30.0, 10.0, -4.0), srv.opt.home)
    command(srv, link, M.MAV_CMD_DO_REPOSITION, 2.0, 1.0, NAN, NAN, lat, lon, NAN)
    fly(srv, link, None, 2.5)
    assert srv.plant.true_state().v_ned_mps[0] == pytest.approx(2.0, rel=0.05)      # param1


def test_goto_with_every_field_nan_stops_at_the_braking_point(px4):
    srv, link = px4
    airborne(srv, link)
    lat, lon, alt = frames.ned_to_global((60.0, 0.0, -5.0), srv.opt.home)
    command_int(srv, link, M.MAV_CMD_DO_REPOSITION, -1.0, 1.0, 0.0, NAN, lat, lon, alt)
    fly(srv, link, None, 4.0)
    s = srv.plant.true_state()
    stop = s.p_ned_m[0] + s.v_ned_mps[0] ** 2 / (2 * 3.0)   # p + v|v| / (2 MPC_ACC_HOR)
    assert command_int(srv, link, M.MAV_CMD_DO_REPOSITION, -1.0, 1.0, 0.0, NAN, NAN, NAN, NAN) == ACCEPTED
    assert srv.commander.task.target[0] == pytest.approx(stop)
    fly(srv, link, None, 8.0)
    assert abs(pos(srv)[0] - stop) < 0.3 and pos(srv)[0] < 40.0


def test_goto_refusals_as_px4s_commander_gives_them(px4):
    srv, link = px4
    lat, lon, alt = frames.ned_to_global((5.0, 0.0, -5.0), srv.opt.home)
    assert command_int(srv, link, M.MAV_CMD_DO_REPOSITION, -1.0, 0.0, 0.0, NAN, lat, lon, alt) \
        == M.MAV_RESULT_UNSUPPORTED                         # no CHANGE_MODE flag
    assert command_int(srv, link, M.MAV_CMD_DO_REPOSITION, -1.0, 3.0, 0.0, NAN, lat, lon, alt) \
        == M.MAV_RESULT_UNSUPPORTED                         # a bit PX4 does not know
    # disarmed: Hold is taken, the place is not (the navigator takes it only when armed)
    assert command_int(srv, link, M.MAV_CMD_DO_REPOSITION, -1.0, 1.0, 0.0, NAN, lat, lon, alt) == ACCEPTED
    assert srv.commander.task is None and srv.commander.mode_name() == "AUTO.LOITER"
    before = srv.count.invalid_field
    assert command_int(srv, link, M.MAV_CMD_DO_REPOSITION, -1.0, 1.0, 0.0, NAN, 0x7ff80000 * 1e-7,
                       0x7ff80000 * 1e-7, alt) == M.MAV_RESULT_DENIED          # a NaN sent as an int
    assert command(srv, link, M.MAV_CMD_DO_REPOSITION, -1.0, 1.0, 0.0, NAN, 123.0, 8.5, 500.0) == M.MAV_RESULT_DENIED
    assert srv.count.invalid_field == before + 2
    assert command_int(srv, link, M.MAV_CMD_DO_ORBIT, 5.0, 2.0, 0.0, NAN, lat, lon, alt) \
        == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert "Orbit denied: disarmed" in texts(srv)


def test_orbit_parameters_are_cut_as_px4s_sanitize_params_cuts_them():
    assert sanitize(10.0, 2.0) == (10.0, 2.0)
    assert sanitize(2.0, 5.0) == (2.0, pytest.approx(math.sqrt(ACCEL_MAX_MPS2 * 2.0)))   # v² < a r
    assert sanitize(0.2, -1.0) == (1.0, -1.0)               # the radius at least 1 m
    assert sanitize(5000.0, 30.0) == (1000.0, 10.0)         # MC_ORBIT_RAD_MAX, 10 m/s


def _orbit_flight(srv, link, radius, velocity, center):
    lat, lon, alt = frames.ned_to_global((*center, -8.0), srv.opt.home)
    # the frame MAVSDK's do_orbit sends with an AMSL altitude: flown at that AMSL altitude, as PX4
    assert command_int(srv, link, M.MAV_CMD_DO_ORBIT, radius, velocity, 0.0, NAN, lat, lon, alt,
                       frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT) == ACCEPTED
    assert srv.commander.mode_name() == "POSCTL.ORBIT"
    fly(srv, link, None, 8.0)                                # the approach, then settle
    assert srv.commander.task.approach is None
    samples = []
    for _ in range(24):                                      # 6 s: 2 rad at 2 m/s on 6 m
        fly(srv, link, None, 0.25)
        s = srv.plant.true_state()
        dn, de = s.p_ned_m[0] - center[0], s.p_ned_m[1] - center[1]
        samples.append((math.hypot(dn, de), math.hypot(*s.v_ned_mps[:2]), dn * s.v_ned_mps[1] - de * s.v_ned_mps[0],
                        s.p_ned_m[2], frames.quat_to_euler(s.q_ned_frd)[2], math.atan2(-de, -dn)))
    return samples


@pytest.mark.slow
def test_orbit_circles_at_the_radius_and_speed_clockwise_facing_the_centre(px4):
    srv, link = px4
    airborne(srv, link)
    samples = _orbit_flight(srv, link, 6.0, 2.0, (15.0, 5.0))
    for r, v, turn, down, yaw, to_center in samples:
        assert r == pytest.approx(6.0, rel=0.10) and v == pytest.approx(2.0, rel=0.10)
        assert turn > 0 and down == pytest.approx(-8.0, abs=0.2)      # clockwise seen from above
        assert abs(frames.wrap_pi(yaw - to_center)) < math.radians(10)   # front to the centre
    (st,) = srv.telemetry.messages(link.mav, M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS)
    lat, lon, alt = frames.ned_to_global((15.0, 5.0, -8.0), srv.opt.home)
    assert st.radius == pytest.approx(6.0) and st.frame == M.MAV_FRAME_GLOBAL
    assert (st.x, st.y) == (round(lat * 1e7), round(lon * 1e7)) and st.z == pytest.approx(alt, abs=1e-3)
    # a negative radius: counter-clockwise, the status's radius negative; a new mode ends it
    samples = _orbit_flight(srv, link, -6.0, 2.0, (15.0, 5.0))
    assert all(turn < 0 for _, _, turn, *_ in samples)
    assert srv.telemetry.messages(link.mav, M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS)[0].radius == pytest.approx(-6.0)
    command(srv, link, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4.0, 3.0)     # AUTO.LOITER
    assert srv.telemetry.messages(link.mav, M.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS) == []


def test_the_circle_setpoint_is_flowing_along_the_tangent_with_the_centripetal_acceleration():
    from sitl_plant.autopilot.orbit import FRONT_TANGENT, HOLD_INITIAL, UNCONTROLLED, OrbitTask
    on = (10.0, 0.0, -5.0)                                   # 10 m north of the centre, on the circle
    task = OrbitTask((0.0, 0.0), -5.0, 10.0, 3.0, FRONT_TANGENT, on, 0.3, 0.0)
    assert task.approach is None
    sp = task.setpoint(on, math.pi / 2, 10.0)
    assert sp.v_ned_mps == pytest.approx((0.0, 3.0, 0.0))    # clockwise: east at the north point
    assert sp.a_ned_mps2 == pytest.approx((-0.9, 0.0, 0.0))  # v²/r = 0.9 m/s² towards the centre
    assert math.isnan(sp.p_ned_m[0]) and sp.p_ned_m[2] == -5.0
    assert sp.yaw_rad == pytest.approx(math.pi / 2) and sp.yaw_rate_radps == pytest.approx(0.3)   # v/r
    out = task.setpoint((12.0, 0.0, -5.0), math.pi / 2, 10.1)   # 2 m outside: (r − d) pulls it in
    assert out.v_ned_mps == pytest.approx((-2.0, 3.0, 0.0))
    held = OrbitTask((0.0, 0.0), -5.0, 10.0, -3.0, HOLD_INITIAL, on, 0.3, 0.0).setpoint(on, 0.3, 1.0)
    assert held.v_ned_mps == pytest.approx((0.0, -3.0, 0.0)) and held.yaw_rad == pytest.approx(0.3)
    free = OrbitTask((0.0, 0.0), -5.0, 10.0, 3.0, UNCONTROLLED, on, 0.3, 0.0).setpoint(on, 0.3, 1.0)
    assert math.isnan(free.yaw_rad) and math.isnan(free.yaw_rate_radps)
    far = OrbitTask((0.0, 0.0), -5.0, 10.0, 3.0, FRONT_TANGENT, (30.0, 0.0, -5.0), 0.0, 0.0)
    assert far.approach is not None and far.approach.target == pytest.approx((10.0, 0.0, -5.0))
