"""Issue 10, item 5: a real, independent MAVLink client from PyPI against the SITL's PX4
personality. MAVSDK's Python package (``mavsdk`` 4.x, the native binding: the C++ library is
loaded in process through ctypes, there is no mavsdk_server subprocess any more) listens where
the SITL's offboard link sends, as it listens for PX4 SITL on 14540; it reads parameters and
telemetry, flies offboard (attitude and body-rate setpoints), takes off with Action and lands.
Each test starts its own SITL on free ports, so tests can run side by side; every await has a
timeout, so a hang fails fast (tests/mavsdk_client.py)."""
import asyncio
import math
import time

import pytest

from mavsdk.asyncio.plugins.offboard import Attitude, AttitudeRate
from mavsdk.asyncio.plugins.telemetry import FixType, FlightMode, LandedState

from mavsdk_client import assert_ordinary, session, wait
from sitl_helpers import Sitl, listen, wait_msg
from sitl_plant.autopilot.params import INT32, REAL32

HOME = (47.397742, 8.545594, 488.0)          # PX4 SITL's default home, the SITL's too


def sitl_param_table(vehicle):
    """The SITL's parameter table, built here from sitl_plant.autopilot.params (not read over the wire)."""
    from flight_common.px4_loops import Px4Gains
    from sitl_plant.autopilot.commander import CommanderSettings
    from sitl_plant.autopilot.px4 import Px4Personality
    from sitl_plant.physics.plant import Plant

    plant = Plant(vehicle)
    px4 = Px4Personality()
    commander = px4.commander(CommanderSettings(), dict(now=lambda: plant.t, where=plant.true_state))
    return px4.params(commander, px4.onboard(plant, Px4Gains(), commander), 1)


@pytest.mark.slow
def test_mavsdk_reads_and_sets_the_px4_parameters(tmp_path, vehicle):
    table = sitl_param_table(vehicle)
    want_int = {d.name for d in table.defs if d.ptype == INT32}
    want_float = {d.name for d in table.defs if d.ptype == REAL32}
    # 11 INT32 (MAV_SYS_ID, MAV_TYPE, SYS_AUTOSTART, COM_OBL_RC_ACT, MPC_ACC_DECOUPLE, GF_ACTION,
    # and failure injection and detection's SYS_FAILURE_EN, CA_FAILURE_MODE, FD_FAIL_R, FD_FAIL_P,
    # CBRK_FLIGHTTERM), 48 REAL32 (33 before the MPC_* of PX4's position control and
    # COM_OBL_RC_ACT came; 41 before GF_MAX_HOR_DIST, GF_MAX_VER_DIST and MPC_XY_CRUISE; 44 before
    # FD_FAIL_R_TTRI, FD_FAIL_P_TTRI, COM_SPOOLUP_TIME and COM_LKDOWN_TKO)
    assert len(want_int) == 11 and len(want_float) == 48 and len(table) == 59

    async def body(c):
        t0 = time.monotonic()
        all_params = await wait(c.param.get_all_params(), 10)
        fetch_s = time.monotonic() - t0
        got = {
            "int": {p.name: p.value for p in all_params.int_params},
            "float": {p.name: p.value for p in all_params.float_params},
            "custom": [p.name for p in all_params.custom_params],
            "autostart": await wait(c.param.get_param_int("SYS_AUTOSTART")),
            "sys_id": await wait(c.param.get_param_int("MAV_SYS_ID")),
            "rollrate_p": await wait(c.param.get_param_float("MC_ROLLRATE_P")),
            "disarm_land": await wait(c.param.get_param_float("COM_DISARM_LAND")),
            "fetch_s": fetch_s,
        }
        await wait(c.param.set_param_float("MC_ROLLRATE_P", 0.18))
        got["rollrate_p_after"] = await wait(c.param.get_param_float("MC_ROLLRATE_P"))
        return got

    with Sitl(tmp_path) as sitl:
        got = session(sitl, body, 40)
        # the set took effect in the SITL: a ground station on the other link reads it back
        gcs = listen(sitl.gcs_port)
        wait_msg(gcs, "HEARTBEAT")                 # udpin: learn where the SITL sends from
        gcs.mav.param_request_read_send(1, 1, b"MC_ROLLRATE_P", -1)
        echoed = wait_msg(gcs, "PARAM_VALUE", lambda p: p.param_id == "MC_ROLLRATE_P").param_value
        stats = sitl.stop()
    assert set(got["int"]) == want_int and set(got["float"]) == want_float and got["custom"] == []
    assert len(got["int"]) + len(got["float"]) == len(table)
    print(f"get_all_params: {len(table)} parameters in {got['fetch_s'] * 1e3:.1f} ms")
    assert got["fetch_s"] < 2.0
    # integers decoded from PX4's bytewise encoding, floats as REAL32
    assert got["int"]["SYS_AUTOSTART"] == got["autostart"] == 4001
    assert got["int"]["MAV_SYS_ID"] == got["sys_id"] == 1
    assert got["int"]["MAV_TYPE"] == 2                                  # MAV_TYPE_QUADROTOR
    assert got["int"]["COM_OBL_RC_ACT"] == 0 and got["int"]["MPC_ACC_DECOUPLE"] == 1   # PX4 v1.15's
    assert got["int"]["GF_ACTION"] == 2 and got["float"]["MPC_XY_CRUISE"] == 5.0      # … and these
    assert got["float"]["MPC_XY_VEL_MAX"] == pytest.approx(12.0)
    assert got["float"]["MC_ROLLRATE_P"] == pytest.approx(0.15, abs=1e-6)
    assert got["rollrate_p"] == pytest.approx(0.15, abs=1e-6)
    assert got["disarm_land"] == pytest.approx(2.0)
    assert got["float"]["MIS_TAKEOFF_ALT"] == pytest.approx(2.5)
    assert got["float"]["MC_ROLLRATE_MAX"] == pytest.approx(220.0, abs=1e-4)   # deg/s, PX4's unit
    for d in table.defs:
        if d.ptype == REAL32:
            assert got["float"][d.name] == pytest.approx(d.get(), rel=1e-6, abs=1e-7), d.name
    assert got["rollrate_p_after"] == pytest.approx(0.18, abs=1e-6)
    assert echoed == pytest.approx(0.18, abs=1e-6)
    assert stats["counters"]["params_set"] == 1
    assert_ordinary(stats)


@pytest.mark.slow
def test_mavsdk_telemetry_of_the_vehicle_at_rest(tmp_path):
    async def body(c):
        t = c.telemetry
        pos = await c.until(t.subscribe_position(), lambda p: math.isfinite(p.latitude_deg))
        return {
            "position": pos,
            "home": await c.until(t.subscribe_home(), lambda h: math.isfinite(h.latitude_deg)),
            "euler": await c.until(t.subscribe_attitude_euler(), lambda a: a.timestamp_us > 0),
            "health": await c.until(t.subscribe_health(), lambda h: h.is_home_position_ok
                                    and h.is_gyrometer_calibration_ok),
            "mode": await c.until(t.subscribe_flight_mode(), lambda m: True),
            "armed": await c.until(t.subscribe_armed(), lambda a: True),
            "landed": await c.until(t.subscribe_landed_state(), lambda s: s != LandedState.UNKNOWN),
            "gps": await c.until(t.subscribe_gps_info(), lambda g: True),
            "battery": await c.until(t.subscribe_battery(), lambda b: b.voltage_v > 0),
            "vel": await c.until(t.subscribe_velocity_ned(), lambda v: True),
        }

    with Sitl(tmp_path) as sitl:
        got = session(sitl, body, 40)
        stats = sitl.stop()
    p, h, e, hl = got["position"], got["home"], got["euler"], got["health"]
    # on the ground at rest (the paper scenario: no noise): altitude 0 to GLOBAL_POSITION_INT's mm
    assert abs(p.relative_altitude_m) <= 2e-3
    assert p.absolute_altitude_m == pytest.approx(HOME[2], abs=2e-3)
    assert (p.latitude_deg, p.longitude_deg) == pytest.approx(HOME[:2], abs=2e-7)
    assert (h.latitude_deg, h.longitude_deg, h.absolute_altitude_m) == pytest.approx(HOME, abs=2e-7 + 1e-4)
    assert h.relative_altitude_m == pytest.approx(0.0, abs=1e-3)
    assert abs(e.roll_deg) < 0.1 and abs(e.pitch_deg) < 0.1 and abs(e.yaw_deg) < 0.1
    v = got["vel"]
    assert max(abs(v.north_m_s), abs(v.east_m_s), abs(v.down_m_s)) < 0.02
    assert (hl.is_gyrometer_calibration_ok, hl.is_accelerometer_calibration_ok,
            hl.is_magnetometer_calibration_ok) == (True, True, True)
    assert hl.is_local_position_ok and hl.is_global_position_ok and hl.is_home_position_ok
    assert hl.is_armable          # SYS_STATUS's pre-arm bit, as PX4's commander reports it
    assert got["mode"] == FlightMode.HOLD and stats["flight_mode"] == "AUTO.LOITER"
    assert got["armed"] is False and got["landed"] == LandedState.ON_GROUND
    assert got["gps"].fix_type == FixType.FIX_3D and got["gps"].num_satellites >= 8
    assert got["battery"].voltage_v == pytest.approx(16.2, abs=0.01)
    assert got["battery"].remaining_percent == pytest.approx(100.0)
    assert_ordinary(stats)


def climb_with_drag(vehicle, a_free: float, duration: float) -> float:
    """Height gained from rest in ``duration`` at a_free less the vertical drag (linear and
    quadratic, the vehicle's coefficients), integrated at 1 ms."""
    kl, kq, m = vehicle.drag_linear_nspm[2], vehicle.drag_quadratic_ns2pm2[2], vehicle.mass_kg
    v = z = 0.0
    for _ in range(max(int(duration / 1e-3), 0)):
        v += (a_free - (kl * v + kq * v * v) / m) * 1e-3
        z += v * 1e-3
    return z


def yaw_turn(vehicle, rate_deg_s: float, duration: float) -> float:
    """Degrees of yaw in ``duration`` after a yaw-rate step, from hover in the air: the SITL's
    plant and PX4's rate loop (default gains) run here, in process."""
    from flight_common import frames
    from flight_common.px4_loops import Px4Gains, RateLoop
    from sitl_plant.physics.plant import Plant

    p, loop = Plant(vehicle), RateLoop(Px4Gains(), vehicle)
    hover = vehicle.mass_kg * vehicle.gravity_mps2
    p.x[2], p.motors = -10.0, [hover / 4] * 4
    for _ in range(max(int(round(duration / p.dt)), 0)):
        torque, _ = loop.torque((0.0, 0.0, math.radians(rate_deg_s)), p.x[10:13], p.dt)
        p.command_wrench(hover, torque)
        p.step()
    return math.degrees(frames.quat_to_euler(tuple(p.x[6:10]))[2])


HOVER = 1.79 * 9.8 / 32.0           # this vehicle's hover thrust, normalised: 0.548
CLIMB = 0.62                         # thrust during the climb
YAW_RATE = 30.0                      # deg/s, the body-rate setpoint after it


@pytest.mark.slow
def test_mavsdk_flies_offboard_climbs_lands_and_disarms(tmp_path, vehicle):
    """Arm, OFFBOARD with an attitude setpoint at hover thrust (stays on the ground), a climb at
    a thrust above hover for ~1.5 s bounded by physics, then HOLD, LAND, and the disarm after
    COM_DISARM_LAND. Times are the SITL's own (sample stamps), so a loaded machine that slows the
    real-time SITL does not break the bounds."""
    assert HOVER == pytest.approx(0.548, abs=1e-3)

    async def body(c):
        t, off, out = c.telemetry, c.offboard, {}
        await c.until(t.subscribe_health(), lambda h: h.is_armable)
        await wait(c.action.arm())
        out["armed"] = await c.until(t.subscribe_armed(), lambda a: a)
        await wait(off.set_attitude(Attitude(0.0, 0.0, 0.0, HOVER)))
        await wait(off.start())
        out["mode"] = await c.until(t.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD)
        await asyncio.sleep(0.5)
        out["alt_hover"] = (await wait(t.position())).relative_altitude_m
        t0 = await c.sim_time()
        await wait(off.set_attitude(Attitude(0.0, 0.0, 0.0, CLIMB)))
        await asyncio.sleep(1.5)
        t1 = await c.sim_time()
        p1 = await wait(t.position())
        out["climb"] = (t1 - t0, p1.relative_altitude_m - out["alt_hover"])
        out["euler"] = await wait(t.attitude_euler())
        out["in_air"] = await wait(t.in_air())
        # body rates: yaw at YAW_RATE deg/s at hover thrust, through the SITL's rate loop
        a0 = await c.until(t.subscribe_attitude_euler(), lambda a: a.timestamp_us > 0)
        await wait(off.set_attitude_rate(AttitudeRate(0.0, 0.0, YAW_RATE, HOVER)))
        await asyncio.sleep(1.0)
        a1 = await c.until(t.subscribe_attitude_euler(), lambda a: a.timestamp_us > 0)
        out["yaw"] = ((a1.timestamp_us - a0.timestamp_us) / 1e6, (a1.yaw_deg - a0.yaw_deg) % 360.0,
                      max(abs(a1.roll_deg), abs(a1.pitch_deg)))
        out["active"] = await wait(off.is_active())
        await wait(off.stop())
        out["active_after"] = await wait(off.is_active())
        out["after_stop"] = await c.until(t.subscribe_flight_mode(), lambda m: m != FlightMode.OFFBOARD)
        await wait(c.action.land())
        out["landing"] = await c.until(t.subscribe_flight_mode(), lambda m: m == FlightMode.LAND)
        # the touch-down as PX4 says it; landed_state is too coarse to time the disarm by, since
        # MAVSDK sets EXTENDED_SYS_STATE to 1 Hz on connect (SET_MESSAGE_INTERVAL 245, 1e6 µs)
        await c.text("Landing detected", 15)
        t_landed = await c.sim_time()
        await c.until(t.subscribe_armed(), lambda a: not a, 10)
        out["disarm_after_s"] = await c.sim_time() - t_landed
        out["alt_end"] = (await wait(t.position())).relative_altitude_m
        out["landed_end"] = await c.until(t.subscribe_landed_state(), lambda s: True)
        return out

    with Sitl(tmp_path) as sitl:
        got = session(sitl, body, 50)
        stats = sitl.stop()
    assert got["armed"] and got["mode"] == FlightMode.OFFBOARD
    assert abs(got["alt_hover"]) < 2e-3           # hover thrust does not lift it off
    dt, rise = got["climb"]
    m, thrust_max = vehicle.mass_kg, 4 * vehicle.motor_thrust_max_n
    a_free = (CLIMB * thrust_max - m * vehicle.gravity_mps2) / m              # 1.28 m/s²
    lag = 0.15          # motor lag (0.02 s), the setpoint's trip, the samples' ages
    lower = climb_with_drag(vehicle, a_free, dt - lag)      # the thrust excess against drag, late
    upper = 0.5 * a_free * (dt + 0.04) ** 2                 # free acceleration, early
    print(f"climb: {rise:.3f} m in {dt:.3f} s of sim time; bounds [{lower:.3f}, {upper:.3f}]")
    # dt is the 1.5 s asyncio.sleep (wall) read as sim time: the real-time SITL skips time it
    # falls 50 ms behind (0.3 s below 1.5 s allowed for that under load), and the two reads wait
    # for an attitude sample each besides the event loop (1.0 s above); the climb's bounds are
    # then derived from dt itself, so the window only checks that the clock was sane
    assert 1.2 <= dt <= 2.5
    assert lower <= rise <= upper
    e = got["euler"]
    assert abs(e.roll_deg) < 1.0 and abs(e.pitch_deg) < 1.0 and abs(e.yaw_deg) < 1.0
    assert got["in_air"]
    yaw_dt, turned, tilt = got["yaw"]
    # PX4's default yaw-rate gains on this vehicle's yaw authority: a slow step response (about
    # half the commanded 30 deg in the first second), the same as in process
    lo, hi = yaw_turn(vehicle, YAW_RATE, yaw_dt - lag), yaw_turn(vehicle, YAW_RATE, yaw_dt + 0.04)
    print(f"yaw: {turned:.2f} deg in {yaw_dt:.3f} s at {YAW_RATE} deg/s; in process "
          f"{yaw_turn(vehicle, YAW_RATE, yaw_dt):.2f}, bounds [{lo:.2f}, {hi:.2f}]; tilt {tilt:.2f} deg")
    assert lo <= turned <= hi
    assert tilt < 2.0
    assert got["active"] is True and got["active_after"] is False
    assert got["after_stop"] == FlightMode.HOLD and got["landing"] == FlightMode.LAND
    # COM_DISARM_LAND = 2 s after the touch-down; the HEARTBEAT that says so goes out at once
    print(f"disarmed {got['disarm_after_s']:.3f} s of sim time after 'Landing detected'")
    assert 1.9 <= got["disarm_after_s"] <= 2.1
    assert abs(got["alt_end"]) < 2e-3 and got["landed_end"] == LandedState.ON_GROUND
    assert stats["armed"] is False and stats["failsafe"] is False
    assert got["texts"] == ["Armed", "Landing detected", "Disarmed by landing"]
    assert stats["counters"]["setpoints_applied"] > 0
    assert_ordinary(stats)


@pytest.mark.slow
def test_mavsdk_takes_off_to_its_takeoff_altitude_and_lands(tmp_path):
    """Action's take-off: set_takeoff_altitude (MIS_TAKEOFF_ALT, PX4's parameter) then takeoff
    climbs to that height above home and holds; land and disarm."""
    async def body(c):
        t, a, out = c.telemetry, c.action, {}
        out["default"] = await wait(a.get_takeoff_altitude())
        await wait(a.set_takeoff_altitude(TAKEOFF_M))
        out["set"] = await wait(a.get_takeoff_altitude())
        await c.until(t.subscribe_health(), lambda h: h.is_armable)
        await wait(a.arm())
        await wait(a.takeoff())
        await c.until(t.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10)
        await asyncio.sleep(1.0)
        out["held"] = [(await wait(t.position())).relative_altitude_m]
        for _ in range(5):
            await asyncio.sleep(0.1)
            out["held"].append((await wait(t.position())).relative_altitude_m)
        await wait(a.land())
        await c.until(t.subscribe_armed(), lambda x: not x, 15)
        out["alt_end"] = (await wait(t.position())).relative_altitude_m
        return out

    with Sitl(tmp_path) as sitl:
        got = session(sitl, body, 40)
        stats = sitl.stop()
    assert got["default"] == pytest.approx(2.5) and got["set"] == pytest.approx(TAKEOFF_M)
    print(f"take-off to {TAKEOFF_M} m: held at {min(got['held']):.3f}-{max(got['held']):.3f} m")
    assert all(abs(h - TAKEOFF_M) < 0.05 for h in got["held"])   # PX4 loiters at the target
    assert abs(got["alt_end"]) < 2e-3
    assert stats["counters"]["params_set"] == 1
    assert_ordinary(stats)


TAKEOFF_M = 1.5


@pytest.mark.slow
def test_mavsdk_return_to_launch(tmp_path):
    """MAVSDK's return_to_launch is ACCEPTED (it was UNSUPPORTED: the SITL had no AUTO.RTL); on
    the ground, never flown since arming, RTL lands where it is (AUTO.LAND, as PX4's RTL does
    when it is already home), the vehicle stays on the ground, and the disarm is accepted."""
    async def body(c):
        t, out = c.telemetry, {}
        await c.until(t.subscribe_health(), lambda h: h.is_armable)
        await wait(c.action.arm())
        try:
            await wait(c.action.return_to_launch())
            out["mode"] = await c.until(t.subscribe_flight_mode(), lambda m: m == FlightMode.LAND)
            out["alt"] = (await wait(t.position())).relative_altitude_m
            out["landed"] = await c.until(t.subscribe_landed_state(), lambda s: s != LandedState.UNKNOWN)
        finally:
            await wait(c.action.disarm())
        out["armed_end"] = await c.until(t.subscribe_armed(), lambda a: not a)
        return out

    with Sitl(tmp_path) as sitl:
        got = session(sitl, body, 30)
        stats = sitl.stop()
    # session() has checked that every command MAVSDK sent was ACCEPTED; RTL among them (MAVSDK
    # 4.x asks PX4 for it as DO_SET_MODE, custom main mode 4 = AUTO, sub mode AUTO.RTL)
    assert any(cmd == 176 and p[1] == 4.0 for cmd, p in got["commands"]), got["commands"]
    assert got["mode"] == FlightMode.LAND
    assert abs(got["alt"]) < 2e-3 and got["landed"] == LandedState.ON_GROUND    # did not take off
    assert got["armed_end"] is False and stats["armed"] is False and stats["failsafe"] is False
    assert_ordinary(stats)


@pytest.mark.slow
def test_command_acks_are_addressed_to_the_sender(tmp_path):
    """PX4 addresses each COMMAND_ACK to the command's sender (MavlinkReceiver::acknowledge
    (msg->sysid, msg->compid, …)); so does the SITL (it sent target 0/0 before)."""
    async def body(c):
        await c.until(c.telemetry.subscribe_health(), lambda h: h.is_armable)
        await wait(c.action.arm())
        await wait(c.action.disarm())
        return {}

    with Sitl(tmp_path) as sitl:
        got = session(sitl, body, 30)
        sitl.stop()
    assert got["sources"] == {(245, 190)}                   # MAVSDK as a ground station
    assert got["ack_targets"] and set(got["ack_targets"]) == got["sources"]


# ---------------------------------------------------------------- issue 22 item 5: MAVSDK's
# own position and velocity offboard flows (its offboard_position_ned / offboard_velocity_*
# examples' calls), flown by the PX4 personality's PX4 position control
async def _offboard_from_the_ground(c, setpoint):
    """MAVSDK's order: a setpoint first, arm, start offboard (PositionNedYaw, as its example)."""
    t, off = c.telemetry, c.offboard
    await c.until(t.subscribe_health(), lambda h: h.is_armable)
    await wait(off.set_position_ned(setpoint))
    await wait(c.action.arm())
    await wait(off.start())
    await c.until(t.subscribe_flight_mode(), lambda m: m == FlightMode.OFFBOARD)


async def _end(c):
    await wait(c.offboard.stop())
    await wait(c.action.land())


@pytest.mark.slow
def test_mavsdk_position_ned_yaw_reaches_its_point(tmp_path):
    """PositionNedYaw 2 m north, 1 m east, 2 m up: within 0.3 m (the issue's bound) within 8 s
    of sim time (PX4's cascade: MPC_XY_P 0.95/s on 2.24 m, MPC_Z_P 1/s on 2 m, a time constant
    of about 1 s, so 0.3 m is reached in about 2–3 s), and still within it 4 s later (past the
    overshoot of a raw step: PX4's cascade without a trajectory generator overshoots)."""
    from mavsdk.asyncio.plugins.offboard import PositionNedYaw
    target = (2.0, 1.0, -2.0)

    async def body(c):
        t, out = c.telemetry, {}
        await _offboard_from_the_ground(c, PositionNedYaw(0.0, 0.0, 0.0, 0.0))
        t0 = await c.sim_time()
        await wait(c.offboard.set_position_ned(PositionNedYaw(*target, 0.0)))

        def near(pv):
            p = pv.position
            return math.dist((p.north_m, p.east_m, p.down_m), target) < 0.3
        await c.until(t.subscribe_position_velocity_ned(), near, 12.0)
        out["reached_s"] = await c.sim_time() - t0
        await asyncio.sleep(4.0)
        p = (await wait(t.position_velocity_ned())).position
        out["after_4s"] = math.dist((p.north_m, p.east_m, p.down_m), target)
        await _end(c)
        return out

    with Sitl(tmp_path, scenario="hover") as sitl:
        got = session(sitl, body, 30)
        stats = sitl.stop()
    print(f"PositionNedYaw {target}: within 0.3 m after {got['reached_s']:.2f} s of sim time; "
          f"{got['after_4s']:.3f} m off 4 s later")
    assert got["reached_s"] <= 8.0 and got["after_4s"] < 0.3
    assert stats["counters"]["setpoints_refused"] == 0 and stats["counters"]["setpoints_applied"] > 0
    assert_ordinary(stats)


@pytest.mark.slow
def test_mavsdk_velocity_ned_and_body_are_flown_at_their_speed(tmp_path):
    """Up to 2 m by PositionNedYaw facing east (yaw 90°); VelocityNedYaw 1 m/s north, then
    VelocityBodyYawspeed 1 m/s forward (east, the way it faces): after 2 s each, the measured
    velocity within 20 % of 1 m/s along its direction (MPC_XY_VEL_P_ACC 1.8/s: 2 s is 3.6 time
    constants of the velocity loop)."""
    from mavsdk.asyncio.plugins.offboard import PositionNedYaw, VelocityBodyYawspeed, VelocityNedYaw

    async def body(c):
        t, off, out = c.telemetry, c.offboard, {}
        await _offboard_from_the_ground(c, PositionNedYaw(0.0, 0.0, 0.0, 90.0))
        await wait(off.set_position_ned(PositionNedYaw(0.0, 0.0, -2.0, 90.0)))
        await c.until(t.subscribe_position_velocity_ned(), lambda pv: pv.position.down_m < -1.8, 10.0)
        await wait(off.set_velocity_ned(VelocityNedYaw(1.0, 0.0, 0.0, 90.0)))
        await asyncio.sleep(2.0)
        v = (await wait(t.position_velocity_ned())).velocity
        out["ned"] = (v.north_m_s, v.east_m_s)
        await wait(off.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0)))
        await asyncio.sleep(2.0)
        v = (await wait(t.position_velocity_ned())).velocity
        out["body"] = (v.north_m_s, v.east_m_s)
        await _end(c)
        return out

    with Sitl(tmp_path, scenario="hover") as sitl:
        got = session(sitl, body, 40)
        stats = sitl.stop()
    print(f"VelocityNedYaw 1 m/s north: {got['ned']}; VelocityBodyYawspeed 1 m/s forward (east): {got['body']}")
    assert got["ned"][0] == pytest.approx(1.0, rel=0.2) and abs(got["ned"][1]) < 0.2
    assert got["body"][1] == pytest.approx(1.0, rel=0.2) and abs(got["body"][0]) < 0.2
    assert stats["counters"]["setpoints_refused"] == 0
    assert_ordinary(stats)
