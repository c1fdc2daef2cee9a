"""A peer's client flies the SITL's own mission over the wire: MAVSDK 4.x's MissionRaw uploads it,
arms and starts it (its start_mission: PX4's AUTO.MISSION) against a real ``gvac sitl
--realtime`` on free ports, and follows its progress (MISSION_CURRENT, MISSION_ITEM_REACHED) to
the end: every item in order, landed at the NAV_LAND place and disarmed. And pymavlink flies
ArduCopter's AUTO over TCP: upload (home at item 0), arm in GUIDED, MAV_CMD_MISSION_START."""
import math

import pytest

from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync

from flight_common import frames
from mavsdk_client import assert_ordinary, session, wait
from sitl_helpers import Sitl, command, mavutil, wait_msg
from test_ardupilot import ArduSitl, client

m = mavutil.mavlink
HOME = (47.397742, 8.545594, 488.0)                 # the PX4 personality's home
REL = m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
TARGET = (6.0, 0.0, -2.0)                           # the waypoint, NED from home [m]


def e7(ned, home=HOME):
    lat, lon, _ = frames.ned_to_global(ned, home)
    return round(lat * 1e7), round(lon * 1e7)


def px4_items():
    """Take-off to 2 m, a waypoint 6 m north (hold 0.5 s, radius 0.5 m), land there."""
    x, y = e7(TARGET)
    rows = [(m.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 0, 0, 2.0), (m.MAV_CMD_NAV_WAYPOINT, 0.5, 0.5, x, y, 2.0),
            (m.MAV_CMD_NAV_LAND, 0.0, 0.0, x, y, 0.0)]
    return [MissionItem(seq, REL, cmd, int(seq == 0), 1, p1, p2, 0.0, float("nan"), x, y, z, 0)
            for seq, (cmd, p1, p2, x, y, z) in enumerate(rows)]


@pytest.mark.slow
def test_mavsdk_mission_raw_flies_the_px4_personality_in_auto_mission(tmp_path):
    async def body(c):
        mission = MissionRawAsync(c.system)
        try:
            await wait(mission.upload_mission(px4_items()), 10)
            await wait(c.action.arm())
            await wait(mission.start_mission())
            mode = await c.until(c.telemetry.subscribe_flight_mode(), lambda f: f.name == "MISSION")
            progress = []

            async def to_the_end():
                async for p in mission.subscribe_mission_progress():
                    if not progress or (p.current, p.total) != progress[-1]:
                        progress.append((p.current, p.total))
                    if p.current == p.total == 3:
                        return
            await wait(to_the_end(), 40)
            await c.until(c.telemetry.subscribe_armed(), lambda a: not a, 10)
            pos = await c.until(c.telemetry.subscribe_position_velocity_ned(), lambda p: True)
            return {"mode": mode.name, "progress": progress, "finished": await mission.is_mission_finished(),
                    "ned": (pos.position.north_m, pos.position.east_m, pos.position.down_m)}
        finally:
            mission.destroy()

    with Sitl(tmp_path) as sitl:
        got = session(sitl, body, 80)
        stats = sitl.stop()
    assert got["mode"] == "MISSION" and got["finished"]
    assert [cur for cur, _ in got["progress"]] == sorted({cur for cur, _ in got["progress"]})   # in order
    assert got["progress"][-1] == (3, 3) and {1, 2} <= {cur for cur, _ in got["progress"]}
    n, e, d = got["ned"]
    assert math.hypot(n - TARGET[0], e - TARGET[1]) < 0.5 and abs(d) < 0.2          # landed at NAV_LAND's place
    assert "Mission finished, landed" in got["texts"]
    assert_ordinary(stats)


@pytest.mark.slow
def test_pymavlink_flies_arducopter_auto_over_tcp_with_mission_start(tmp_path):
    sitl = ArduSitl(tmp_path, "--realtime")
    conn = None
    try:
        conn, _ = client(sitl.serial0)
        h = wait_msg(conn, "HOME_POSITION")             # where the vehicle says home is
        home = (h.latitude * 1e-7, h.longitude * 1e-7, h.altitude * 1e-3)
        x, y = e7(TARGET, home)
        rows = [(m.MAV_CMD_NAV_WAYPOINT, m.MAV_FRAME_GLOBAL_INT, 0.0, 0, 0, 0.0),     # home, item 0
                (m.MAV_CMD_NAV_TAKEOFF, REL, 0.0, 0, 0, 2.0), (m.MAV_CMD_NAV_WAYPOINT, REL, 0.0, x, y, 2.0),
                (m.MAV_CMD_NAV_LAND, REL, 0.0, x, y, 0.0)]
        conn.mav.mission_count_send(1, 1, len(rows), 0)
        for seq, (cmd, frame, p1, x_, y_, z) in enumerate(rows):
            wait_msg(conn, "MISSION_REQUEST_INT", lambda r, s=seq: r.seq == s)
            conn.mav.mission_item_int_send(1, 1, seq, frame, cmd, 0, 1, p1, 0.0, 0.0, math.nan, x_, y_, z, 0)
        assert wait_msg(conn, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
        assert command(conn, m.MAV_CMD_DO_SET_MODE, 1.0, 4.0).result == m.MAV_RESULT_ACCEPTED   # GUIDED
        assert command(conn, m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result == m.MAV_RESULT_ACCEPTED
        assert command(conn, m.MAV_CMD_MISSION_START, 0.0, 0.0).result == m.MAV_RESULT_ACCEPTED
        assert wait_msg(conn, "HEARTBEAT", lambda h: h.custom_mode == 3).custom_mode == 3       # AUTO
        reached = []
        while 3 not in reached:
            r = wait_msg(conn, "MISSION_ITEM_REACHED", timeout=30)
            if r.seq not in reached:
                reached.append(r.seq)
                if r.seq == 2:
                    p = wait_msg(conn, "LOCAL_POSITION_NED")
                    off = math.hypot(p.x - TARGET[0], p.y - TARGET[1])
        wait_msg(conn, "HEARTBEAT", lambda h: not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED, timeout=10)
        p = wait_msg(conn, "LOCAL_POSITION_NED")
    finally:
        if conn is not None:
            conn.close()
        stats = sitl.stop()
    assert stats["rejected"] == 0, stats
    assert reached == [1, 2, 3]
    assert off <= 2.0                                              # WPNAV_RADIUS
    assert math.hypot(p.x - TARGET[0], p.y - TARGET[1]) < 0.5 and abs(p.z) < 0.2

