"""The SITL as a PX4-like vehicle on the wire: separate process, real UDP, plain pymavlink
clients (not our controller)."""
import math
import time

import pytest

from sitl_helpers import RateStreamer, Sitl, command, fresh, listen, mavutil, wait_msg

pytestmark = pytest.mark.slow   # the SITL as a separate process over loopback UDP

m = mavutil.mavlink
OFFBOARD = (6 << 16)
HOVER = 17.542 / 32.0          # hover thrust fraction of the default vehicle


def heartbeat(conn):
    return wait_msg(conn, "HEARTBEAT", lambda h: h.autopilot == m.MAV_AUTOPILOT_PX4)


def test_heartbeat_streams_and_requests_as_px4(tmp_path):
    with Sitl(tmp_path) as sitl:
        c = listen(sitl.port)
        hb = heartbeat(c)
        assert hb.type == m.MAV_TYPE_QUADROTOR and hb.base_mode & m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == m.MAV_STATE_STANDBY
        for kind in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "HIGHRES_IMU", "SYS_STATUS",
                     "EXTENDED_SYS_STATE", "GLOBAL_POSITION_INT", "ATTITUDE_TARGET", "SERVO_OUTPUT_RAW"):
            wait_msg(c, kind, timeout=3.0)
        assert wait_msg(c, "EXTENDED_SYS_STATE").landed_state == m.MAV_LANDED_STATE_ON_GROUND
        # SET_MESSAGE_INTERVAL: 200 Hz ATTITUDE_QUATERNION, measured on sim stamps
        assert command(c, m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, 5000).result == 0
        stamps = []
        deadline = time.monotonic() + 5
        while len(stamps) < 201 and time.monotonic() < deadline:
            a = c.recv_match(type="ATTITUDE_QUATERNION", blocking=True, timeout=0.5)
            if a is not None:
                stamps.append(a.time_boot_ms)
        assert len(stamps) == 201
        assert (stamps[-1] - stamps[0]) / 200 == pytest.approx(5.0, abs=0.1)   # ms between samples
        # requested messages, and an unknown command answered, not ignored
        assert command(c, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == 0
        av = wait_msg(c, "AUTOPILOT_VERSION")
        assert av.capabilities & m.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert command(c, m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_HOME_POSITION).result == 0
        home = wait_msg(c, "HOME_POSITION")
        assert home.latitude == pytest.approx(473977420, abs=2) and home.altitude == 488000
        assert command(c, m.MAV_CMD_DO_SET_ROI_LOCATION).result == m.MAV_RESULT_UNSUPPORTED
        # OFFBOARD without a setpoint stream is refused, with a reason
        ack = command(c, m.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        assert ack.result == m.MAV_RESULT_DENIED
        assert "Offboard" in c.messages["STATUSTEXT"].text
        # the ground-station link streams too
        g = listen(sitl.gcs_port)
        heartbeat(g)
        wait_msg(g, "GLOBAL_POSITION_INT")
        stats = sitl.stop()
    assert stats["rejected"] == 0 and stats["counters"]["commands"] == 5


def armed_offboard(h):
    return h.autopilot == m.MAV_AUTOPILOT_PX4 and h.custom_mode == OFFBOARD \
        and h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED


def test_a_standard_px4_offboard_client_arms_and_flies_body_rates(tmp_path):
    with Sitl(tmp_path) as sitl:
        c = listen(sitl.port)
        heartbeat(c)
        stream = RateStreamer(c)
        stream.start()                                               # stream before OFFBOARD
        time.sleep(0.6)
        assert command(c, m.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == m.MAV_RESULT_ACCEPTED
        assert command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_ACCEPTED
        hb = wait_msg(c, "HEARTBEAT", armed_offboard, timeout=3)
        assert hb.system_status == m.MAV_STATE_ACTIVE
        stream.set(HOVER + 0.08)                                     # climb
        time.sleep(2.0)
        assert fresh(c, "LOCAL_POSITION_NED").z < -0.3
        stream.set(HOVER, (0.0, 0.0, 0.5))                           # yaw at 0.5 rad/s
        time.sleep(2.0)
        att = fresh(c, "ATTITUDE")
        assert att.yawspeed == pytest.approx(0.5, abs=0.1)
        assert abs(att.roll) < 0.1 and abs(att.pitch) < 0.1
        stream.set(HOVER, (0.3, 0.0, 0.0))                           # roll at 0.3 rad/s, briefly
        time.sleep(0.5)
        assert fresh(c, "ATTITUDE").rollspeed == pytest.approx(0.3, abs=0.1)
        stream.set(HOVER)
        # a disarm in the air is refused with a reason; land through the autopilot
        assert command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == m.MAV_RESULT_DENIED
        assert command(c, m.MAV_CMD_NAV_LAND).result == m.MAV_RESULT_ACCEPTED
        wait_msg(c, "HEARTBEAT", lambda h: h.autopilot == m.MAV_AUTOPILOT_PX4
                 and not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, timeout=20)
        stream.stop()
        assert fresh(c, "LOCAL_POSITION_NED").z == pytest.approx(0.0, abs=0.01)
        sitl.stop()


def test_arming_in_offboard_without_a_stream_is_refused_with_a_reason(tmp_path):
    with Sitl(tmp_path) as sitl:
        c = listen(sitl.port)
        heartbeat(c)
        stream = RateStreamer(c)
        stream.start()
        time.sleep(0.3)
        assert command(c, m.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == 0
        stream.stop()
        time.sleep(0.8)                                              # the stream has died
        assert command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == m.MAV_RESULT_DENIED
        assert "setpoints" in c.messages["STATUSTEXT"].text
        assert not fresh(c, "HEARTBEAT").base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
        sitl.stop()


def test_attitude_setpoints_and_the_autopilots_own_takeoff_and_land(tmp_path):
    """SET_ATTITUDE_TARGET with a quaternion (PX4's attitude path), NAV_TAKEOFF and NAV_LAND."""
    from flight_common import frames
    with Sitl(tmp_path) as sitl:
        c = listen(sitl.port)
        heartbeat(c)
        assert command(c, m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 488.0 + 1.5).result == m.MAV_RESULT_DENIED
        assert command(c, m.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == 0
        assert command(c, m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 488.0 + 1.5).result == 0
        wait_msg(c, "HEARTBEAT", lambda h: h.custom_mode == (4 << 16) | (3 << 24), timeout=10)   # LOITER
        assert fresh(c, "LOCAL_POSITION_NED").z == pytest.approx(-1.5, abs=0.15)
        # attitude setpoints in OFFBOARD: hold 0.2 rad of roll with yaw 0.3 rad
        q = frames.euler_to_quat(0.2, 0.0, 0.3)
        stop = time.monotonic() + 0.6
        while time.monotonic() < stop:
            c.mav.set_attitude_target_send(0, 1, 1, 0b11, list(q), 0, 0, 0, HOVER / math.cos(0.2))
            time.sleep(0.02)
        assert command(c, m.MAV_CMD_DO_SET_MODE, 1, 6, 0).result == 0
        stop = time.monotonic() + 6.0          # PX4's default yaw loop on this vehicle is slow
        while time.monotonic() < stop:
            c.mav.set_attitude_target_send(0, 1, 1, 0b11, list(q), 0, 0, 0, HOVER / math.cos(0.2))
            time.sleep(0.02)
        att = fresh(c, "ATTITUDE")
        assert att.roll == pytest.approx(0.2, abs=0.02) and att.yaw == pytest.approx(0.3, abs=0.03)
        tgt = fresh(c, "ATTITUDE_TARGET")
        assert list(tgt.q) == pytest.approx(list(q), abs=1e-6)
        assert command(c, m.MAV_CMD_NAV_LAND).result == 0
        wait_msg(c, "HEARTBEAT", lambda h: h.autopilot == m.MAV_AUTOPILOT_PX4
                 and not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, timeout=20)
        assert fresh(c, "EXTENDED_SYS_STATE").landed_state == m.MAV_LANDED_STATE_ON_GROUND
        sitl.stop()
