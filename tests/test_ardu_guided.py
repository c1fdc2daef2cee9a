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
    track = fly(plant, c, ob, 8.5, every=10)
    arrive = next(t for t, s in track if math.dist(s.p_ned_m, (5.0, 0.0, -2.0)) < 0.3)
    t_ideal = shaped_time(5.0, a, 0.3)
    assert t_ideal - 0.1 <= arrive <= t_ideal + 3 * (1 / a.velxy_p + 1 / a.ang_p[0]), (arrive, t_ideal)
    assert max(abs(s.p_ned_m[2] + 2.0) for _, s in track) < 0.05
    assert all(math.dist(s.p_ned_m, (5.0, 0.0, -2.0)) < 0.05 for t, s in track if t > 7.5)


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
