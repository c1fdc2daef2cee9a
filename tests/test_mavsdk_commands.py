"""MAVSDK's own plugins fly the PX4 personality's goto, orbit and geofence against a real
``gvac sitl --realtime`` process (MAVSDK 4.x, the native binding, as tests/test_mavsdk.py):
Action.goto_location (MAV_CMD_DO_REPOSITION) ends within 0.3 m of the place, Action.do_orbit
(MAV_CMD_DO_ORBIT) circles within 10 % of the radius after the approach with
ORBIT_EXECUTION_STATUS on the wire, and a fence uploaded with Geofence.upload_geofence is
enforced with GF_ACTION's default (Hold) within a braking distance of the breach. Positions are
MAVSDK's (LOCAL_POSITION_NED, about home); times the SITL's."""
import asyncio
import math

import pytest

from flight_common import frames
from mavsdk.asyncio.plugins.action import OrbitYawBehavior
from mavsdk.asyncio.plugins.geofence import FenceType, GeofenceData, Point, Polygon
from mavsdk.asyncio.plugins.offboard import VelocityNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode

from mavsdk_client import assert_ordinary, session, wait
from sitl_helpers import Sitl, listen, wait_msg

HOME = (47.397742, 8.545594, 488.0)          # PX4 SITL's default home, the SITL's too
GOTO = (12.0, 6.0, -5.0)                     # NED [m] about home
CENTER, RADIUS_M, SPEED_MPS = (12.0, 16.0), 6.0, 2.0
FENCE_M, NORTH_MPS = 15.0, 2.0               # a ±15 m square; flown into at 2 m/s
BREACH = "Geofence breached: outside the inclusion area"
OUTSIDE = "Reposition is outside geofence"


def ned(pv):
    p = pv.position
    return p.north_m, p.east_m, p.down_m


async def airborne(c):
    t = c.telemetry
    await c.until(t.subscribe_health(), lambda h: h.is_armable and h.is_global_position_ok, 10)
    await wait(c.action.arm())
    await wait(c.action.takeoff())
    await c.until(t.subscribe_position_velocity_ned(), lambda pv: ned(pv)[2] < -2.3, 10)   # 2.5 m


@pytest.mark.slow
def test_mavsdk_goto_location_ends_within_0_3_m_and_do_orbit_circles_within_10_percent(tmp_path):
    async def body(c):
        t, out = c.telemetry, {}
        await airborne(c)
        lat, lon, alt = frames.ned_to_global(GOTO, HOME)
        t0 = await c.sim_time()
        await wait(c.action.goto_location(lat, lon, alt, 0.0))
        await c.until(t.subscribe_position_velocity_ned(), lambda pv: math.dist(ned(pv), GOTO) < 0.3, 15)
        out["goto_s"] = await c.sim_time() - t0
        await c.sim_sleep(2.0)
        out["goto_after"] = math.dist(ned(await wait(t.position_velocity_ned())), GOTO)
        out["mode"] = await wait(t.flight_mode())
        lat, lon, alt = frames.ned_to_global((*CENTER, GOTO[2]), HOME)
        await wait(c.action.do_orbit(RADIUS_M, SPEED_MPS, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon, alt))
        out["status"] = await asyncio.to_thread(wait_msg, c.gcs, "ORBIT_EXECUTION_STATUS", lambda m: True, 5.0)
        await c.sim_sleep(4.0)              # the approach: 4 m to the circle at ≤ 5 m/s, and settling
        out["orbit"] = []
        for _ in range(24):                 # 6 s: 2 rad of the circle at 2 m/s on 6 m
            pv = await wait(t.position_velocity_ned())
            n, e, _ = ned(pv)
            v = pv.velocity
            out["orbit"].append((math.hypot(n - CENTER[0], e - CENTER[1]), math.hypot(v.north_m_s, v.east_m_s)))
            await c.sim_sleep(0.25)
        return out

    with Sitl(tmp_path, scenario="hover") as sitl:
        gcs = listen(sitl.gcs_port)

        async def with_gcs(c):
            c.gcs = gcs
            return await body(c)
        got = session(sitl, with_gcs, 60)
        stats = sitl.stop()
    print(f"goto: within 0.3 m after {got['goto_s']:.2f} s of sim time, {got['goto_after']:.3f} m off 2 s later; "
          f"orbit radius {min(r for r, _ in got['orbit']):.2f}-{max(r for r, _ in got['orbit']):.2f} m, "
          f"speed {min(v for _, v in got['orbit']):.2f}-{max(v for _, v in got['orbit']):.2f} m/s")
    # 13.9 m at MPC_XY_CRUISE 5 m/s, accelerating at MPC_ACC_HOR 3 m/s²: 4.4 s of profile, then settling
    assert got["goto_s"] < 12.0 and got["goto_after"] < 0.3 and got["mode"] == FlightMode.HOLD
    assert any(cmd == 192 for cmd, _ in got["commands"]) and any(cmd == 34 for cmd, _ in got["commands"])
    for r, v in got["orbit"]:
        assert r == pytest.approx(RADIUS_M, rel=0.10) and v == pytest.approx(SPEED_MPS, rel=0.10)
    st = got["status"]
    lat, lon, alt = frames.ned_to_global((*CENTER, GOTO[2]), HOME)
    assert st.radius == pytest.approx(RADIUS_M) and st.frame == 0            # > 0: clockwise
    assert abs(st.x - lat * 1e7) <= 1 and abs(st.y - lon * 1e7) <= 1 and st.z == pytest.approx(alt, abs=0.01)
    assert stats["flight_mode"] == "POSCTL.ORBIT"
    assert_ordinary(stats)


@pytest.mark.slow
def test_mavsdk_geofence_is_enforced_with_gf_actions_default_hold(tmp_path):
    corners = [(-FENCE_M, -FENCE_M), (FENCE_M, -FENCE_M), (FENCE_M, FENCE_M), (-FENCE_M, FENCE_M)]

    async def body(c):
        t, out = c.telemetry, {}
        points = [Point(*frames.ned_to_global((n, e, 0.0), HOME)[:2]) for n, e in corners]
        await wait(c.geofence.upload_geofence(GeofenceData([Polygon(points, FenceType.INCLUSION)], [])))
        await airborne(c)
        lat, lon, alt = frames.ned_to_global((2 * FENCE_M, 0.0, -5.0), HOME)
        await wait(c.action.goto_location(lat, lon, alt, 0.0))        # outside: not taken
        await c.text(OUTSIDE)
        await wait(c.offboard.set_velocity_ned(VelocityNedYaw(NORTH_MPS, 0.0, 0.0, 0.0)))
        await wait(c.offboard.start())
        await c.until(t.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD)
        await c.text(BREACH, 15)
        out["mode"] = await c.until(t.subscribe_flight_mode(), lambda m: m != FlightMode.OFFBOARD)
        await c.sim_sleep(4.0)              # MAVSDK keeps streaming its velocity setpoint
        out["held"] = ned(await wait(t.position_velocity_ned()))
        await c.sim_sleep(1.0)
        out["moved"] = math.dist(ned(await wait(t.position_velocity_ned())), out["held"])
        return out

    with Sitl(tmp_path, scenario="hover") as sitl:
        got = session(sitl, body, 60, expected_warnings=(OUTSIDE, BREACH))
        stats = sitl.stop()
    north = got["held"][0]
    print(f"geofence at {FENCE_M} m north, flown into at {NORTH_MPS} m/s: held at {north:.2f} m, "
          f"moved {got['moved']:.3f} m in the next second")
    # found within one 200 ms check past the line, then PX4's braking point v²/(2·MPC_ACC_HOR),
    # and the cascade's lag behind that stop (< 0.5 m, tests/test_geofence.py)
    assert FENCE_M < north < FENCE_M + NORTH_MPS * 0.2 + NORTH_MPS ** 2 / (2 * 3.0) + 0.5
    assert got["mode"] == FlightMode.HOLD and got["moved"] < 0.2
    assert stats["flight_mode"] == "AUTO.LOITER" and stats["armed"]
    assert_ordinary(stats)
