"""A pymavlink GUIDED client against a real ``gvac sitl --autopilot ardupilot`` process over TCP
(SERIAL1), written from ArduCopter's documented GUIDED behaviour: targets outside GUIDED
ignored, DO_REPOSITION denied outside GUIDED and accepted with its CHANGE_MODE flag, take-off,
a position target, a velocity target and GUID_TIMEOUT's brake, position + acceleration without
velocity refused, the guided MISSION_ITEM_INT goto, POSITION_TARGET_* and EKF_STATUS_REPORT,
AUTOPILOT_VERSION's bits. Real time (ArduCopter's own controller flies these targets)."""
from __future__ import annotations

import math
import time

import pytest

from flight_common import frames
from sitl_helpers import mavutil
from test_ardupilot import ArduSitl, client

m = mavutil.mavlink
POS, VEL, POS_ACC = 3576, 3527, 0x0C38
HOME = (47.397742, 8.545594, 488.0)            # the SITL's home (PX4 SITL's default)
GUIDED, LOITER, LAND = 4, 5, 9


class Guided:
    """The client's side: named waits, as ArduPilot's autotest writes them."""

    def __init__(self, conn):
        self.c = conn

    def ack(self, cmd, timeout=3.0):
        return self.c.recv_match(type="COMMAND_ACK", blocking=True, timeout=timeout,
                                 condition=f"COMMAND_ACK.command == {cmd}")

    def command(self, cmd, *p):
        self.c.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p))))
        return self.ack(cmd).result

    def mode(self, number):
        self.c.mav.set_mode_send(1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number)
        return self.ack(m.MAVLINK_MSG_ID_SET_MODE).result

    def local(self, mask, p=(0, 0, 0), v=(0, 0, 0), frame=m.MAV_FRAME_LOCAL_NED):
        self.c.mav.set_position_target_local_ned_send(0, 1, 1, frame, mask, *p, *v, 0, 0, 0, 0, 0)

    def state(self):
        """(NED position [m] from home, NED velocity [m/s]) from the next LOCAL_POSITION_NED."""
        lp = self.c.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1)
        return (lp.x, lp.y, lp.z), (lp.vx, lp.vy, lp.vz)

    def wait_at(self, target, within, timeout):
        """The seconds until the vehicle is within ``within`` of ``target`` (AssertionError if not)."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            p, _ = self.state()
            if math.dist(p, target) < within:
                return time.monotonic() - t0
        raise AssertionError(f"not within {within} m of {target} in {timeout} s: at {p}")

    def speeds(self, seconds, send=None):
        out, end = [], time.monotonic() + seconds
        while time.monotonic() < end:
            if send is not None:
                send()
            p, v = self.state()
            out.append((time.monotonic(), math.hypot(*v), v))
        return out


def _global(ned):
    lat, lon, _ = frames.ned_to_global(ned, HOME)
    return int(round(lat * 1e7)), int(round(lon * 1e7))


@pytest.mark.slow
def test_a_pymavlink_guided_client_flies_position_velocity_and_goto(tmp_path):
    sitl = ArduSitl(tmp_path)
    try:
        conn, _ = client(sitl.serial1)
        g = Guided(conn)
        # AUTOPILOT_VERSION claims exactly what is implemented: each bit is exercised below (the
        # attitude target in test_ardupilot.py, the parameters' C cast there too)
        assert g.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == m.MAV_RESULT_ACCEPTED
        av = conn.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=3)
        caps = {n[len("MAV_PROTOCOL_CAPABILITY_"):] for n in dir(m) if n.startswith("MAV_PROTOCOL_CAPABILITY_")
                and n != "MAV_PROTOCOL_CAPABILITY_ENUM_END" and av.capabilities & getattr(m, n)}
        assert caps == {"MAVLINK2", "COMMAND_INT", "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED",
                        "SET_POSITION_TARGET_GLOBAL_INT", "MISSION_INT", "PARAM_ENCODE_C_CAST"}
        # what ArduPilot clients wait for before arming: EKF_STATUS_REPORT in EXTRA3
        conn.mav.request_data_stream_send(1, 1, m.MAV_DATA_STREAM_EXTRA3, 2, 1)
        ekf = conn.recv_match(type="EKF_STATUS_REPORT", blocking=True, timeout=6)
        assert ekf is not None and ekf.flags & m.EKF_PRED_POS_HORIZ_ABS and ekf.flags == 831
        assert g.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_EKF_STATUS_REPORT) == m.MAV_RESULT_ACCEPTED
        assert conn.recv_match(type="EKF_STATUS_REPORT", blocking=True, timeout=2).flags == 831
        # STABILIZE: a target is ignored, DO_REPOSITION without its flag denied
        g.local(POS, p=(3, 0, -2))
        lat, lon = _global((4.0, 0.0, 0.0))
        assert g.command(m.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, lat * 1e-7, lon * 1e-7, 2.0) == \
            m.MAV_RESULT_DENIED
        assert g.mode(GUIDED) == m.MAV_RESULT_ACCEPTED
        assert g.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
        assert g.command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == m.MAV_RESULT_ACCEPTED
        g.wait_at((0.0, 0.0, -2.0), 0.1, 10)
        # a position target 5 m north: within 0.3 m in the shaped time (test_ardu_guided's
        # shaped_time: 3.57 s for a perfect vehicle at WPNAV_ACCEL 2.5 m/s²) + 3 × (1/PSC_VELXY_P +
        # 1/ATC_ANG_P) + 0.5 s for the client's polling; not before the shaping allows
        g.local(POS, p=(5, 0, -2))
        assert 3.57 - 0.2 <= g.wait_at((5.0, 0.0, -2.0), 0.3, 3.57 + 3 * (0.5 + 1 / 4.5) + 0.5)
        conn.mav.request_data_stream_send(1, 1, m.MAV_DATA_STREAM_EXTENDED_STATUS, 2, 1)
        ptg = conn.recv_match(type="POSITION_TARGET_GLOBAL_INT", blocking=True, timeout=3)
        assert (ptg.lat_int, ptg.lon_int) == _global((5.0, 0.0, -2.0)) and ptg.alt == pytest.approx(490.0, abs=0.01)
        assert ptg.coordinate_frame == m.MAV_FRAME_GLOBAL and ptg.type_mask == 0xFFF8
        assert g.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, m.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, 200_000) == \
            m.MAV_RESULT_ACCEPTED                                  # 5 Hz of sim time
        stamps = [conn.recv_match(type="POSITION_TARGET_GLOBAL_INT", blocking=True, timeout=2).time_boot_ms
                  for _ in range(4)]
        assert {b - a for a, b in zip(stamps[1:], stamps[2:])} == {200}
        assert g.command(m.MAV_CMD_REQUEST_MESSAGE, m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED) == m.MAV_RESULT_ACCEPTED
        ptl = conn.recv_match(type="POSITION_TARGET_LOCAL_NED", blocking=True, timeout=3)
        assert (ptl.x, ptl.y, ptl.z, ptl.type_mask) == (5.0, 0.0, -2.0, 0x0DF8)
        # a velocity target, 1.5 m/s east, sent at 10 Hz: within 20 % after 1.6 s (shaping 0.6 s + loop)
        sent = [0.0]

        def east():
            if time.monotonic() - sent[0] >= 0.1:
                g.local(VEL, v=(0, 1.5, 0))
                sent[0] = time.monotonic()
        fly = g.speeds(4.0, send=east)
        late = [v for t, s, v in fly if t > fly[0][0] + 1.6]
        assert late and all(abs(v[1] - 1.5) <= 0.3 and abs(v[0]) < 0.3 for v in late)
        # no new target: GUID_TIMEOUT 3 s zeroes it, the brake at WPNAV_ACCEL takes 0.6 s
        last = sent[0]
        coast = g.speeds(6.0)
        assert all(s > 1.2 for t, s, v in coast if t < last + 2.5)             # still flying it
        assert all(s < 0.2 for t, s, v in coast if t > last + 3.0 + 0.6 + 1.0)  # braked, hovering
        # position + acceleration without velocity: ArduCopter stops (holds), counted refused
        here, _ = g.state()
        g.local(POS_ACC, p=(0, 0, -2))
        text = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=2)
        assert text is not None and "pos+acc without vel" in text.text
        stay = g.speeds(1.5)
        assert all(s < 0.2 for _, s, _ in stay) and math.dist(g.state()[0], here) < 0.3
        # the guided goto: MISSION_ITEM_INT current = 2, 3 m east of home at 3 m
        lat, lon = _global((0.0, 3.0, 0.0))
        conn.mav.mission_item_int_send(1, 1, 0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_NAV_WAYPOINT, 2, 0,
                                       0, 0, 0, 0, lat, lon, 3.0, m.MAV_MISSION_TYPE_MISSION)
        ack = conn.recv_match(type="MISSION_ACK", blocking=True, timeout=3)
        assert ack.type == m.MAV_MISSION_ACCEPTED and ack.mission_type == m.MAV_MISSION_TYPE_MISSION
        g.wait_at((0.0, 3.0, -3.0), 0.3, 12)
        # current = 3 (altitude change): ArduCopter ACKs it and changes nothing
        conn.mav.mission_item_int_send(1, 1, 0, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_NAV_WAYPOINT, 3, 0,
                                       0, 0, 0, 0, lat, lon, 6.0, m.MAV_MISSION_TYPE_MISSION)
        assert conn.recv_match(type="MISSION_ACK", blocking=True, timeout=3).type == m.MAV_MISSION_ACCEPTED
        assert all(abs(v[2]) < 0.1 for _, _, v in g.speeds(1.0))
        # LOITER, then DO_REPOSITION with CHANGE_MODE (COMMAND_INT): GUIDED again, and there
        assert g.mode(LOITER) == m.MAV_RESULT_ACCEPTED
        lat, lon = _global((-2.0, 0.0, 0.0))
        conn.mav.command_int_send(1, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_DO_REPOSITION, 0, 0, -1,
                                  m.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, 0, lat, lon, 2.5)
        assert g.ack(m.MAV_CMD_DO_REPOSITION).result == m.MAV_RESULT_ACCEPTED
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2)
        assert hb.custom_mode == GUIDED
        g.wait_at((-2.0, 0.0, -2.5), 0.3, 12)
        # SET_POSITION_TARGET_GLOBAL_INT, altitude above home: 2 m east of there at 2 m
        lat, lon = _global((-2.0, 2.0, 0.0))
        conn.mav.set_position_target_global_int_send(0, 1, 1, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POS, lat, lon,
                                                     2.0, 0, 0, 0, 0, 0, 0, 0, 0)
        g.wait_at((-2.0, 2.0, -2.0), 0.3, 12)
        assert g.mode(LAND) == m.MAV_RESULT_ACCEPTED
    finally:
        stats = sitl.stop()
    c = stats["counters"]
    assert c["setpoints_ignored"] == 1 and c["setpoints_refused"] == 1 and stats["rejected"] == 0
