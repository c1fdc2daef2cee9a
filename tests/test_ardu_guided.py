"""ArduCopter's GUIDED targets without sockets: SET_POSITION_TARGET_* decoded as ArduCopter
4.5's GCS_Mavlink.cpp decodes them, AC_PosControl's cascade flown in process on the plant
(numbers from the parameters: WPNAV_ACCEL, PSC_*, GUID_TIMEOUT), EKF_STATUS_REPORT read back
by pymavlink's own ardupilotmega dialect."""
from __future__ import annotations

import math

import pytest

from flight_common import frames
from flight_common.types import FlatReference
from mavlink_bridge.link import mavlink2 as m
from mavlink_bridge.messages import InvalidMessage
from sitl_plant.autopilot.ardu_guided import GuidedStop, decode_global_int, decode_local_ned, hold_at, kind_of
from sitl_plant.autopilot.ardu_guided_control import sqrt_controller
from sitl_plant.autopilot.ardupilot import ArduSettings
from sitl_plant.autopilot.intake import RefusedSetpoint
from test_ardupilot import ardu_vehicle

POS, VEL, ACC = 3576, 3527, 3135          # the wiki's "Use Position / Velocity / Acceleration"
POS_VEL, POS_VEL_ACC = 3520, 3072
POS_ACC = 0x0C38                           # velocity ignored, position and acceleration used
HOME = (47.397742, 8.545594, 488.0)
NAN3 = (math.nan,) * 3


def local(mask, frame=m.MAV_FRAME_LOCAL_NED, p=(0, 0, 0), v=(0, 0, 0), a=(0, 0, 0), yaw=0.0, rate=0.0):
    return m.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, *p, *v, *a, yaw, rate)


def glob(mask, frame, lat, lon, alt, v=(0, 0, 0)):
    return m.MAVLink_set_position_target_global_int_message(0, 1, 1, frame, mask, lat, lon, alt, *v, 0, 0, 0, 0, 0)


@pytest.mark.parametrize("mask, kind", [(POS, "pos"), (VEL, "velaccel"), (POS_VEL, "posvelaccel"),
                                        (POS_VEL_ACC, "posvelaccel"), (ACC, "accel")])
def test_the_combinations_arducopter_takes(mask, kind):
    ref = decode_local_ned(local(mask, p=(1, 2, -3), v=(0.5, 0, 0), a=(0.1, 0, 0)), (0, 0, 0), 0.0)
    assert kind_of(ref) == kind
    assert math.isfinite(ref.p_ned_m[0]) == (kind in ("pos", "posvelaccel"))


def test_position_and_acceleration_without_velocity_stops_and_any_ignored_axis_ignores_the_group():
    with pytest.raises(GuidedStop, match="without vel"):
        decode_local_ned(local(POS_ACC), (0, 0, 0), 0.0)
    with pytest.raises(GuidedStop, match="no pos"):
        decode_local_ned(local(0x0DFF), (0, 0, 0), 0.0)             # yaw alone
    # only x ignored: ArduCopter's `type_mask & POS_IGNORE` ignores the whole position → velocity only
    ref = decode_local_ned(local(VEL & ~0b110, v=(1, 0, 0)), (0, 0, 0), 0.0)
    assert kind_of(ref) == "velaccel" and ref.v_ned_mps == (1.0, 0.0, 0.0)
    with pytest.raises(RefusedSetpoint) as e:                       # FORCE with acceleration: ignored, no stop
        decode_local_ned(local(ACC | m.POSITION_TARGET_TYPEMASK_FORCE_SET), (0, 0, 0), 0.0)
    assert not isinstance(e.value, GuidedStop)
    with pytest.raises(GuidedStop, match="frame 12"):
        decode_local_ned(local(POS, frame=12), (0, 0, 0), 0.0)
    with pytest.raises(InvalidMessage):
        decode_local_ned(local(VEL, v=(math.nan, 0, 0)), (0, 0, 0), 0.0)


def test_offset_and_body_frames_from_the_vehicle_and_its_heading():
    here, east = (10.0, -4.0, -2.0), math.pi / 2               # the vehicle faces east
    ref = decode_local_ned(local(POS, m.MAV_FRAME_LOCAL_OFFSET_NED, p=(1, 2, 3)), here, east)
    assert ref.p_ned_m == pytest.approx((11.0, -2.0, 1.0), abs=1e-12)
    ref = decode_local_ned(local(POS & ~m.POSITION_TARGET_TYPEMASK_YAW_IGNORE, m.MAV_FRAME_BODY_OFFSET_NED,
                                 p=(1, 0, 0), yaw=0.5), here, east)
    assert ref.p_ned_m == pytest.approx((10.0, -3.0, -2.0), abs=1e-12)      # 1 m forward = 1 m east
    assert ref.yaw_rad == pytest.approx(east + 0.5)                          # yaw relative to the heading
    ref = decode_local_ned(local(VEL, m.MAV_FRAME_BODY_NED, v=(2, 1, -0.5)), here, east)
    assert ref.v_ned_mps == pytest.approx((-1.0, 2.0, -0.5), abs=1e-12)     # forward → east, right → south
    ref = decode_local_ned(local(VEL, m.MAV_FRAME_LOCAL_OFFSET_NED, v=(2, 1, 0)), here, east)
    assert ref.v_ned_mps == (2.0, 1.0, 0.0)                                  # OFFSET: velocity not rotated


def test_global_int_in_its_altitude_frames_and_the_flat_earth_difference():
    lat, lon, _ = frames.ned_to_global((100.0, 50.0, 0.0), HOME)              # the inverse projection
    li, lo = int(round(lat * 1e7)), int(round(lon * 1e7))
    rel = decode_global_int(glob(POS, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, li, lo, 10.0), HOME)
    amsl = decode_global_int(glob(POS, m.MAV_FRAME_GLOBAL_INT, li, lo, 498.0), HOME)
    assert rel.p_ned_m == pytest.approx((100.0, 50.0, -10.0), abs=0.01)       # 1e-7 deg ≈ 1.1 cm
    assert amsl.p_ned_m == pytest.approx(rel.p_ned_m, abs=1e-9)
    assert decode_global_int(glob(POS, m.MAV_FRAME_GLOBAL, li, lo, 498.0), HOME).p_ned_m == amsl.p_ned_m
    for frame in (m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, m.MAV_FRAME_LOCAL_NED):
        with pytest.raises(GuidedStop):
            decode_global_int(glob(POS, frame, li, lo, 10.0), HOME)
    with pytest.raises(GuidedStop, match="out of range"):
        decode_global_int(glob(POS, m.MAV_FRAME_GLOBAL_INT, 910_000_000, lo, 10.0), HOME)
    # ArduPilot's Location offsets: 1e-7 deg = 0.011131884502145034 m (LOCATION_SCALING_FACTOR,
    # an Earth radius of 6378100 m), east scaled by cos(lat); the projection here (PX4's, radius
    # 6371000 m) puts the same point nearer by about the ratio of the radii: 0.11 % of the
    # distance (1.1 cm at 10 m, 1.1 m at 1 km), whatever the direction
    scale, ratio = 0.011131884502145034, 6378100.0 / 6371000.0
    for n, e in ((10.0, 0.0), (0.0, 10.0), (0.0, 1000.0), (700.0, -700.0)):
        la, lo2, _ = frames.ned_to_global((n, e, 0.0), HOME)
        dn = (la - HOME[0]) * 1e7 * scale
        de = (lo2 - HOME[1]) * 1e7 * scale * math.cos(math.radians((la + HOME[0]) / 2))
        assert math.hypot(dn - n, de - e) == pytest.approx(math.hypot(n, e) * (ratio - 1.0), rel=0.01)


def test_sqrt_controller_is_linear_near_and_a_square_root_far():
    assert sqrt_controller(1.0, 1.0, 2.5, 0.0) == pytest.approx(1.0)             # within a/P² = 2.5 m
    assert sqrt_controller(5.0, 1.0, 2.5, 0.0) == pytest.approx(math.sqrt(2 * 2.5 * (5.0 - 1.25)))
    assert sqrt_controller(-5.0, 1.0, 2.5, 0.0) == pytest.approx(-math.sqrt(18.75))
    assert sqrt_controller(0.001, 1.0, 2.5, 0.001) == pytest.approx(0.001)      # ≤ error/dt


def fly(plant, c, ob, seconds, every=None):
    """Physics steps, the state every ``every`` steps."""
    out = []
    for k in range(int(round(seconds * 1000))):
        ob.control(None)
        plant.step()
        c.update(plant.landed)
        if every and k % every == 0:
            out.append((plant.t, plant.true_state()))
    return out


def airborne(**settings):
    v, plant, c, ob = ardu_vehicle(**settings)
    c.airborne_since_arm = True                  # in the air since arming (the land detector's)
    return v, plant, c, ob


def shaped_time(distance: float, a: ArduSettings, within: float, dt: float = 0.001) -> float:
    """When the velocity demand alone (sqrt_controller at WPNAV_ACCEL, slewed at WPNAV_ACCEL)
    brings a point ``distance`` away to within ``within`` of the target: the outer loop with a
    perfect vehicle."""
    x, vd, t = 0.0, 0.0, 0.0
    while distance - x > within:
        want = min(sqrt_controller(distance - x, a.posxy_p, a.wpnav_accel_mps2, dt), a.wpnav_speed_mps)
        vd += min(max(want - vd, -a.wpnav_accel_mps2 * dt), a.wpnav_accel_mps2 * dt)
        x, t = x + vd * dt, t + dt
    return t


def test_a_position_target_is_reached_in_the_time_the_shaping_allows():
    """5 m north at 2 m: within 0.3 m no sooner than the shaped outer loop allows, and no later
    than that plus three time constants of the velocity loop (1/PSC_VELXY_P) and of the
    attitude loop (1/ATC_ANG_P); then held within 5 cm, the altitude within 5 cm throughout."""
    v, plant, c, ob = airborne()
    a = c.ardu
    c.set_guided_target(hold_at((5.0, 0.0, -2.0), 0.0))
    track = fly(plant, c, ob, 7.5, every=10)
    arrive = next(t for t, s in track if math.dist(s.p_ned_m, (5.0, 0.0, -2.0)) < 0.3)
    t_ideal = shaped_time(5.0, a, 0.3)
    assert t_ideal - 0.1 <= arrive <= t_ideal + 3 * (1 / a.velxy_p + 1 / a.ang_p[0]), (arrive, t_ideal)
    assert max(abs(s.p_ned_m[2] + 2.0) for _, s in track) < 0.05
    assert all(math.dist(s.p_ned_m, (5.0, 0.0, -2.0)) < 0.05 for t, s in track if t > 6.5)


def test_a_velocity_target_then_guid_timeout_brakes_to_a_hover():
    """1.5 m/s east, renewed for 4 s: within 20 % after the shaped acceleration (1.5 / WPNAV_ACCEL
    = 0.6 s) plus the velocity loop; not renewed, GUID_TIMEOUT (3 s) zeroes it: braking at
    WPNAV_ACCEL from 1.5 m/s takes 0.6 s, so below 0.2 m/s within 3 s + 0.6 s + 1 s."""
    v, plant, c, ob = airborne()
    vel = FlatReference(NAN3, (0.0, 1.5, 0.0), NAN3, yaw_rad=math.nan, yaw_rate_radps=math.nan)
    track = []
    for _ in range(4):
        c.set_guided_target(vel)
        track += fly(plant, c, ob, 1.0, every=10)
    assert all(abs(s.v_ned_mps[1] - 1.5) <= 0.3 for t, s in track if t > 0.6 + 1.0)
    assert kind_of(c.guided_target) == "velaccel"
    last = plant.t                                             # the last target came at 3 s
    after = fly(plant, c, ob, 6.0, every=10)
    moving = [t for t, s in after if math.hypot(*s.v_ned_mps[:2]) >= 0.2]
    assert max(moving) - (last - 1.0) <= 3.0 + 0.6 + 1.0
    assert all(math.hypot(*s.v_ned_mps) < 0.2 for t, s in after if t > last - 1.0 + 4.6)


def test_position_targets_never_time_out_and_need_guided():
    v, plant, c, ob = airborne(guid_timeout_s=0.5)
    c.set_guided_target(hold_at((2.0, 0.0, -2.0), 0.0))
    fly(plant, c, ob, 8.0)                                    # 16 × GUID_TIMEOUT
    assert math.dist(plant.true_state().p_ned_m, (2.0, 0.0, -2.0)) < 0.05
    c.change_mode(5)                                          # LOITER: the target is GUIDED's
    assert c.guided_target is None and not c.set_guided_target(hold_at((0, 0, -2), 0.0))


def test_ekf_status_report_reads_back_in_pymavlink_ardupilotmega():
    from pymavlink.dialects.v20 import ardupilotmega
    from sitl_plant.autopilot.ardu_guided_wire import ekf_status_report
    from mavlink_bridge.link import codec
    data = ekf_status_report(None).pack(codec(1, 1))
    got = ardupilotmega.MAVLink(None).parse_char(bytearray(data))
    assert got.get_type() == "EKF_STATUS_REPORT" and got.flags == 831
    assert got.flags & ardupilotmega.EKF_PRED_POS_HORIZ_ABS and not got.flags & ardupilotmega.EKF_CONST_POS_MODE
    assert not got.flags & ardupilotmega.EKF_UNINITIALIZED and got.pos_horiz_variance == pytest.approx(0.01)


def _long(lat_deg, lon_deg, alt, flags=0.0):
    p = [-1.0, flags, 0.0, math.nan, lat_deg, lon_deg, alt]
    return m.MAVLink_command_long_message(1, 1, m.MAV_CMD_DO_REPOSITION, 0, *p), p


def _int(lat, lon, alt, frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, flags=0.0):
    msg = m.MAVLink_command_int_message(1, 1, frame, m.MAV_CMD_DO_REPOSITION, 0, 0, -1.0, flags, 0.0, 0.0,
                                        lat, lon, alt)
    return msg, [-1.0, flags, 0.0, 0.0, float(lat), float(lon), alt]


def test_do_reposition_as_arducopter_answers_it():
    from sitl_plant.autopilot.ardu_guided_wire import reposition
    v, plant, c, ob = airborne()
    lat, lon, _ = frames.ned_to_global((3.0, 4.0, 0.0), HOME)
    li, lo = int(round(lat * 1e7)), int(round(lon * 1e7))
    assert reposition(c, *_long(lat, lon, 5.0), HOME) == m.MAV_RESULT_ACCEPTED         # in GUIDED
    assert c.guided_target.p_ned_m == pytest.approx((3.0, 4.0, -5.0), abs=0.02)       # above home
    assert reposition(c, *_int(li, lo, 493.0, m.MAV_FRAME_GLOBAL_INT), HOME) == m.MAV_RESULT_ACCEPTED
    assert c.guided_target.p_ned_m[2] == pytest.approx(-5.0)                           # AMSL 493 m
    assert reposition(c, *_int(0, 0, 5.0), HOME) == m.MAV_RESULT_DENIED                 # not "sane"
    target = c.guided_target
    for alt in (0.0, 0.009, -0.009):                                                   # 0 cm above home
        assert reposition(c, *_long(lat, lon, alt), HOME) == m.MAV_RESULT_DENIED
        assert reposition(c, *_int(li, lo, alt, m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT), HOME) == m.MAV_RESULT_DENIED
    assert c.guided_target is target                                                   # nothing changed
    assert reposition(c, *_int(li, lo, 0.0, m.MAV_FRAME_GLOBAL_INT), HOME) == m.MAV_RESULT_ACCEPTED   # AMSL 0 m
    assert c.guided_target.p_ned_m[2] == pytest.approx(488.0)                          # home at 488 m AMSL
    assert reposition(c, *_int(li, lo, 0.01), HOME) == m.MAV_RESULT_ACCEPTED           # 1 cm above home
    assert c.guided_target.p_ned_m[2] == pytest.approx(-0.01, abs=1e-6)
    assert reposition(c, *_int(li, lo, 5.0, m.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT), HOME) == m.MAV_RESULT_FAILED
    assert reposition(c, *_int(li, lo, 5.0, m.MAV_FRAME_LOCAL_NED), HOME) == m.MAV_RESULT_DENIED
    c.change_mode(5)                                                                   # LOITER
    assert reposition(c, *_long(lat, lon, 5.0), HOME) == m.MAV_RESULT_DENIED and c.ardu_mode == 5
    assert reposition(c, *_long(lat, lon, 5.0, flags=1.0), HOME) == m.MAV_RESULT_ACCEPTED
    assert c.ardu_mode == 4 and c.flies_target
    from sitl_plant.autopilot.commander import InvalidCommand
    with pytest.raises(InvalidCommand):
        reposition(c, *_long(math.nan, lon, 5.0), HOME)


def _item(current, frame=m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, command=m.MAV_CMD_NAV_WAYPOINT, lat=473977690,
          lon=85456340, alt=4.0, as_int=True):
    if as_int:
        return m.MAVLink_mission_item_int_message(1, 1, 0, frame, command, current, 0, 0, 0, 0, 0, lat, lon, alt, 0)
    return m.MAVLink_mission_item_message(1, 1, 0, frame, command, current, 0, 0, 0, 0, 0, lat * 1e-7, lon * 1e-7,
                                          alt, 0)


def test_the_guided_mission_item_goto_and_altitude_change():
    from sitl_plant.autopilot.ardu_guided_wire import guided_item
    v, plant, c, ob = airborne()
    want = frames.global_to_ned(47.3977690, 8.5456340, HOME[2], HOME)[:2] + (-4.0,)
    assert guided_item(c, _item(2), HOME) == m.MAV_MISSION_ACCEPTED
    assert c.guided_target.p_ned_m == pytest.approx(want, abs=1e-9)
    assert guided_item(c, _item(2, as_int=False), HOME) == m.MAV_MISSION_ACCEPTED      # MISSION_ITEM: degrees
    assert c.guided_target.p_ned_m == pytest.approx(want, abs=0.02)
    before = c.guided_target
    assert guided_item(c, _item(3, alt=9.0), HOME) == m.MAV_MISSION_ACCEPTED           # Copter: a To-Do
    assert c.guided_target is before
    assert guided_item(c, _item(2, command=m.MAV_CMD_NAV_LOITER_UNLIM), HOME) == m.MAV_MISSION_ERROR
    assert guided_item(c, _item(2, frame=m.MAV_FRAME_LOCAL_NED), HOME) == m.MAV_MISSION_UNSUPPORTED_FRAME
    assert guided_item(c, _item(2, lat=950_000_000), HOME) == m.MAV_MISSION_INVALID_PARAM5_X
    with pytest.raises(InvalidMessage):
        guided_item(c, _item(2, alt=math.nan), HOME)
    c.change_mode(5)
    assert guided_item(c, _item(2), HOME) == m.MAV_MISSION_ERROR and c.guided_target is None


def test_position_target_local_ned_reports_the_sub_modes_target():
    from sitl_plant.autopilot.ardu_guided_wire import position_target_local_ned
    from mavlink_bridge.link import codec
    v, plant, c, ob = airborne()
    mav = codec(1, 1)
    cases = [(FlatReference((1.0, 2.0, -3.0), NAN3, NAN3, yaw_rad=math.nan, yaw_rate_radps=math.nan), 0x0DF8),
             (FlatReference((1.0, 2.0, -3.0), (0.5, 0, 0), (0.1, 0, 0), yaw_rad=0.0, yaw_rate_radps=0.0), 0x0C00),
             (FlatReference(NAN3, (0.5, 0, 0), (0.1, 0, 0), yaw_rad=0.0, yaw_rate_radps=0.0), 0x0C07),
             (FlatReference(NAN3, NAN3, (0.1, 0, 0), yaw_rad=0.0, yaw_rate_radps=0.0), 0x0C3F)]
    for ref, mask in cases:
        c.set_guided_target(ref)
        ob.guided_ref = None
        msg = position_target_local_ned(mav, 0, c, ob)
        assert msg.type_mask == mask and msg.coordinate_frame == m.MAV_FRAME_LOCAL_NED
        assert (msg.x, msg.vx, msg.afx) == tuple(x if math.isfinite(x) else 0.0 for x in
                                                 (ref.p_ned_m[0], ref.v_ned_mps[0], ref.a_ned_mps2[0]))
    c.setpoint_received()                                    # an attitude target: angle control
    assert c.angle_mode and position_target_local_ned(mav, 0, c, ob) is None


def test_a_yaw_target_is_slewed_at_sixty_degrees_per_second_and_a_yaw_rate_followed():
    """90° of yaw with the position held: the heading target slews at AUTO_YAW_SLEW_RATE
    (60°/s), so the heading is within 0.1 rad no sooner than (π/2 − 0.1)/(π/3) s and within
    0.05 rad for good by 1.5 s + 3 × (1/ATC_ANG_YAW_P + the yaw rate loop's 1/(P·τ_max/J));
    then 0.3 rad/s of yaw rate for 2 s turns 0.6 rad ± 10 %. With ATC_RAT_YAW_P 0.9, as
    this vehicle's weak yaw authority needs ("The attitude controller (reduced)")."""
    from sitl_plant.autopilot.ardu_guided_control import AUTO_YAW_SLEW_RADPS
    v, plant, c, ob = airborne(rat_p=(0.135, 0.135, 0.9))
    c.set_guided_target(FlatReference((0.0, 0.0, -2.0), NAN3, NAN3, yaw_rad=math.pi / 2, yaw_rate_radps=math.nan))
    ys = [(t, frames.quat_to_euler(s.q_ned_frd)[2], s) for t, s in fly(plant, c, ob, 3.5, every=5)]
    first = next(t for t, y, _ in ys if abs(y - math.pi / 2) < 0.1)
    loop = 1 / c.ardu.ang_p[2] + 1 / (c.ardu.rat_p[2] * v.torque_max_nm[2] / v.inertia_kgm2[2])
    assert first >= (math.pi / 2 - 0.1) / AUTO_YAW_SLEW_RADPS - 0.01
    assert max(t for t, y, _ in ys if abs(y - math.pi / 2) >= 0.05) <= 1.5 + 3 * loop
    assert max(math.dist(s.p_ned_m, (0.0, 0.0, -2.0)) for *_, s in ys) < 0.02
    c.set_guided_target(FlatReference((0.0, 0.0, -2.0), NAN3, NAN3, yaw_rad=math.nan, yaw_rate_radps=0.3))
    fly(plant, c, ob, 0.5)
    y0 = frames.quat_to_euler(plant.true_state().q_ned_frd)[2]
    fly(plant, c, ob, 2.0)
    turned = frames.wrap_pi(frames.quat_to_euler(plant.true_state().q_ned_frd)[2] - y0)
    assert turned == pytest.approx(0.6, rel=0.1)
