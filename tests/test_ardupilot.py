"""Issue 10, the ArduPilot personality: SET_ATTITUDE_TARGET as ArduCopter reads it (analytic
values), a ground station's connect sequence over TCP SERIAL0, a GUIDED client written from
ArduPilot's documented behaviour over TCP SERIAL1, and gvac offboard's ArduPilot sequence."""
import json
import math
import re
import subprocess
import sys
import time

import pytest

from figures import ARDUPILOT, ARDUPILOT_RATE_P_OFF, DETERMINISTIC, over
from sitl_helpers import ROOT, fetch_param_list, gvac, mavutil
from sitl_plant.autopilot.ardupilot import ArduSettings, decode_target
from mavlink_bridge.messages import InvalidMessage

m = mavutil.mavlink
HOVER = 1.79 * 9.8 / 32.0


def target(thrust=0.5, q=(1.0, 0.0, 0.0, 0.0), mask=0, rates=(0.0, 0.0, 0.0)):
    return m.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q), *rates, thrust)


def test_thrust_is_a_climb_rate_unless_guid_options_bit_3():
    """ArduCopter: 0.5 holds, above it up to WPNAV_SPEED_UP, below down to WPNAV_SPEED_DN;
    GUID_OPTIONS bit 3 makes it a thrust (−1..1 clamped)."""
    s = ArduSettings()                                  # 2.5 m/s up, 1.5 m/s down
    assert decode_target(target(0.5), s).value == 0.0
    assert decode_target(target(0.75), s).value == pytest.approx(1.25)
    assert decode_target(target(1.0), s).value == pytest.approx(2.5)
    assert decode_target(target(0.25), s).value == pytest.approx(-0.75)
    assert decode_target(target(0.0), s).value == pytest.approx(-1.5)
    t = decode_target(target(0.61), ArduSettings(guid_options=8))
    assert t.use_thrust and t.value == pytest.approx(0.61)


def test_attitude_ignored_flies_body_rates_and_bad_targets_are_dropped():
    s = ArduSettings()
    t = decode_target(target(mask=m.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE, rates=(0.1, -0.2, 0.3)), s)
    assert t.q_ned_frd is None and t.rates_frd_radps == pytest.approx((0.1, -0.2, 0.3))
    # a rate ignored: only the yaw rate counts (ArduCopter's handle_set_attitude_target)
    t = decode_target(target(mask=m.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE, rates=(0.1, -0.2, 0.3)), s)
    assert t.rates_frd_radps == pytest.approx((0.0, 0.0, 0.3))
    with pytest.raises(InvalidMessage, match="unit length"):
        decode_target(target(q=(0.9, 0.0, 0.0, 0.0)), s)          # |q|² = 0.81
    decode_target(target(q=(math.sqrt(1 - 4e-4), 0.02, 0.0, 0.0)), s)   # unit: taken
    with pytest.raises(InvalidMessage, match="thrust ignored"):
        decode_target(target(mask=m.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE), s)
    with pytest.raises(InvalidMessage, match="not finite"):
        decode_target(target(thrust=float("nan")), s)


def ardu_vehicle(**settings):
    """The ArduPilot personality's commander and loops on the plant, in process, armed in
    GUIDED at 2 m hovering (the plant's state set there)."""
    import gvac.common.config as config
    from gvac.sim.flight import make_plant
    from sitl_plant.autopilot.ardu_loops import ArduOnboard
    from sitl_plant.autopilot.ardupilot import ArduCommander
    from sitl_plant.autopilot.commander import CommanderSettings
    from flight_common.px4_loops import Px4Gains
    v = config.load("vehicle", "default")
    plant = make_plant(v, config.load("scenario", "hover"), 1000.0)
    c = ArduCommander(CommanderSettings(), ArduSettings(**settings), now=lambda: plant.t,
                      where=plant.true_state, text=lambda *a: None, announce=lambda: None)
    ob = ArduOnboard(plant, Px4Gains(), c)
    plant.x[2] = -2.0                                          # 2 m up, at rest, hovering:
    plant.landed = False                                       # the rotors at the weight
    plant.motors = [v.mass_kg * v.gravity_mps2 / 4.0] * 4
    plant.motor_cmd = list(plant.motors)
    c.change_mode(4)
    c.arm(1.0, 21196.0, False)                                 # forced: in the air
    return v, plant, c, ob


def fly_for(plant, c, ob, seconds, target=None, every=None):
    """Physics steps for ``seconds`` with ``target`` the server's latest setpoint (ArduTarget or
    None), received anew every ``every`` steps (None: not received again, held as a server
    holds the last one)."""
    for k in range(int(round(seconds * 1000))):
        if target is not None and every is not None and k % every == 0:
            c.setpoint_received()
        ob.control(target)
        plant.step()
        c.update(plant.landed)


def test_angle_boost_holds_altitude_through_a_tilt_with_thrust_as_thrust():
    """GUID_OPTIONS bit 3, an attitude target at 20° roll, throttle = the level hover fraction
    m·g/T_max, for 1 s from a hover. Without ATC_ANGLE_BOOST the vertical force falls short by
    m·g·(1 − cos 20°), 0.59 m/s², from when the tilt is reached (by 0.45 s, ArduCopter's angle
    loop) to the end: a sink between ½·0.59·0.55² = 0.089 m and ½·0.59·1² = 0.295 m (+3 cm for
    the body-frame drag of the sideways speed the tilt builds, 2.6 m/s). With it the throttle is
    divided by cos(lean) and only that drag is left: under 3 cm."""
    from sitl_plant.autopilot.ardupilot import ArduTarget
    q20 = (math.cos(math.radians(10)), math.sin(math.radians(10)), 0.0, 0.0)
    drops = {}
    for boost in (1, 0):
        v, plant, c, ob = ardu_vehicle(guid_options=8, angle_boost=boost)
        hover = v.mass_kg * v.gravity_mps2 / v.thrust_max_n
        fly_for(plant, c, ob, 1.0, ArduTarget(0.0, q20, (0.0, 0.0, 0.0), hover, True), every=4)
        drops[boost] = -plant.x[2] - 2.0
    deficit = 9.8 * (1 - math.cos(math.radians(20)))
    assert -(0.5 * deficit + 0.03) <= drops[0] <= -0.5 * deficit * 0.55 ** 2, drops
    assert abs(drops[1]) <= 0.03, drops


def test_guid_timeout_levels_the_vehicle_and_holds_its_height():
    """No attitude target for GUID_TIMEOUT (3 s) in GUIDED: the target becomes level, rates zero
    and climb rate zero (ModeGuided); the mode stays GUIDED. A 15° target, then silence: 1 s
    after the timeout the vehicle is level within 0.02 rad and its vertical speed below 5 cm/s."""
    from flight_common import frames
    from sitl_plant.autopilot.ardupilot import ArduTarget
    v, plant, c, ob = ardu_vehicle()
    q15 = (math.cos(math.radians(7.5)), 0.0, math.sin(math.radians(7.5)), 0.0)
    last = ArduTarget(0.0, q15, (0.0, 0.0, 0.0), 0.0, False)
    fly_for(plant, c, ob, 0.5, last, every=4)
    tilt = frames.quat_to_euler(plant.true_state().q_ned_frd)[1]
    assert tilt == pytest.approx(math.radians(15), abs=0.02)      # the target is flown
    fly_for(plant, c, ob, 2.4, last)                                 # silent, before the timeout
    s = plant.true_state()
    assert abs(frames.quat_to_euler(s.q_ned_frd)[1] - math.radians(15)) < 0.03
    fly_for(plant, c, ob, 1.6, last)                                 # 3 s + 1 s after the last
    s = plant.true_state()
    roll, pitch, _ = frames.quat_to_euler(s.q_ned_frd)
    assert abs(roll) < 0.02 and abs(pitch) < 0.02 and abs(s.v_ned_mps[2]) < 0.05
    assert c.mode_name() == "GUIDED" and c.armed and not c.failsafe


def test_a_dropped_target_leaves_angle_control_for_a_position_hold():
    """ArduCopter drops a SET_ATTITUDE_TARGET with a non-unit quaternion and calls
    mode_guided.init: angle control ends and GUIDED holds where the vehicle is (not the last
    target, not until GUID_TIMEOUT). In process: 0.5 s at 15° pitch (0.7 m/s forward), then the
    refusal: 2.5 s later the vehicle is back within 0.1 m of where it was refused; flying on
    the held target instead, it is more than 2 m away after the same time."""
    from sitl_plant.autopilot.ardupilot import ArduTarget
    q15 = (math.cos(math.radians(7.5)), 0.0, math.sin(math.radians(7.5)), 0.0)
    last = ArduTarget(0.0, q15, (0.0, 0.0, 0.0), 0.0, False)
    away = {}
    for refused in (True, False):
        v, plant, c, ob = ardu_vehicle()
        fly_for(plant, c, ob, 0.5, last, every=4)
        assert c.offboard
        here = plant.true_state().p_ned_m
        if refused:
            c.target_refused()
            assert not c.offboard and c.mode_name() == "GUIDED"
        fly_for(plant, c, ob, 2.5, last)               # the server still holds the old target
        away[refused] = math.dist(plant.true_state().p_ned_m, here)
    assert away[True] < 0.1 and away[False] > 2.0, away


def test_gcs_failsafe_lands_when_the_heartbeats_stop():
    """FS_GCS_ENABLE 5 (LAND): heartbeats from the peer, then none; FS_GCS_TIMEOUT (5 s) later
    the vehicle is in LAND with the failsafe flagged, not before. With FS_GCS_ENABLE 0
    (ArduCopter's default) nothing happens."""
    for enable, want in ((5, "LAND"), (0, "GUIDED")):
        v, plant, c, ob = ardu_vehicle(fs_gcs_enable=enable)
        c.heartbeat_from_peer()
        fly_for(plant, c, ob, 4.9)                  # GUIDED holds position (no target yet)
        assert c.mode_name() == "GUIDED"
        fly_for(plant, c, ob, 0.2)
        assert c.mode_name() == want and c.failsafe == (enable == 5)


class ArduSitl:
    """``gvac sitl --autopilot ardupilot`` on free TCP ports, UDP ground-station link off."""

    def __init__(self, tmp, *extra):
        self.stats = tmp / "ap_stats.json"
        self.log = tmp / "ap_sitl.log"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "gvac", "sitl", "--autopilot", "ardupilot", "--serial0-port", "0",
             "--serial1-port", "0", "--gcs", "off", "--stats-out", str(self.stats), *extra],
            cwd=ROOT, stdout=open(self.log, "w"), stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            found = re.search(r"tcp 127\.0\.0\.1:(\d+) \(SERIAL1\), tcp 127\.0\.0\.1:(\d+) \(SERIAL0\)",
                              self.log.read_text())
            if found:
                self.serial1, self.serial0 = int(found.group(1)), int(found.group(2))
                return
            time.sleep(0.05)
        raise AssertionError("the SITL did not say its ports")

    def stop(self) -> dict:
        self.proc.terminate()
        self.proc.wait(timeout=10)
        return json.loads(self.stats.read_text())


def client(port):
    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255, source_component=190)
    hb = c.wait_heartbeat(timeout=5)
    assert hb is not None
    return c, hb


@pytest.mark.slow
def test_a_ground_station_on_serial0_gets_arducopter(tmp_path):
    """HEARTBEAT ARDUPILOTMEGA in STABILIZE; the whole parameter list in under 2 s (count,
    every index once), ArduPilot's names, integers C-cast; AUTOPILOT_VERSION 4.5.7 with
    PARAM_ENCODE_C_CAST; a PARAM_SET echoed; over 30 s of ordinary GCS traffic no warning."""
    sitl = ArduSitl(tmp_path)
    try:
        c, hb = client(sitl.serial0)
        assert hb.autopilot == m.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.type == m.MAV_TYPE_QUADROTOR
        assert hb.custom_mode == 0                                        # STABILIZE
        got = fetch_param_list(c)           # the count matches, every index once, in under 2 s
        names = {p.param_id: p for p in got.values()}
        assert {"GUID_OPTIONS", "GUID_TIMEOUT", "ATC_ANGLE_BOOST", "ATC_RAT_RLL_P", "WPNAV_SPEED_UP"} <= set(names)
        assert names["SYSID_THISMAV"].param_value == 1.0 and names["SYSID_THISMAV"].param_type == m.MAV_PARAM_TYPE_INT16
        assert names["ATC_RAT_RLL_P"].param_value == pytest.approx(0.135)
        assert names["WPNAV_SPEED_UP"].param_value == pytest.approx(250.0)      # cm/s on the wire
        c.mav.command_long_send(1, 1, m.MAV_CMD_REQUEST_MESSAGE, 0, m.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        av = c.recv_match(type="AUTOPILOT_VERSION", blocking=True, timeout=3)
        assert av.flight_sw_version >> 8 == (4 << 16) | (5 << 8) | 7
        assert av.capabilities & m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        assert not av.capabilities & m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        c.mav.param_set_send(1, 1, b"GUID_TIMEOUT", 2.0, m.MAV_PARAM_TYPE_REAL32)
        pv = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=3,
                          condition="PARAM_VALUE.param_id == 'GUID_TIMEOUT'")
        assert pv.param_value == pytest.approx(2.0)
        # the mission: home is item 0 (ArduPilot), at the SITL's home
        c.mav.mission_request_list_send(1, 1, m.MAV_MISSION_TYPE_MISSION)
        assert c.recv_match(type="MISSION_COUNT", blocking=True, timeout=3).count == 1
        c.mav.mission_request_int_send(1, 1, 0, m.MAV_MISSION_TYPE_MISSION)
        item = c.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=3)
        assert (item.seq, item.x, item.y) == (0, 473977420, 85455940) and item.z == pytest.approx(488.0)
        # REQUEST_DATA_STREAM: EXTRA1 (ATTITUDE) at 10 Hz, POSITION stopped, on this link; judged
        # by the vehicle's stamps (what was queued before the request may still arrive)
        t_req = c.recv_match(type="ATTITUDE", blocking=True, timeout=2).time_boot_ms
        c.mav.request_data_stream_send(1, 1, m.MAV_DATA_STREAM_EXTRA1, 10, 1)
        c.mav.request_data_stream_send(1, 1, m.MAV_DATA_STREAM_POSITION, 0, 0)
        att, pos = [], []
        end = time.monotonic() + 2.5
        while time.monotonic() < end:
            msg = c.recv_match(type=["ATTITUDE", "GLOBAL_POSITION_INT"], blocking=True, timeout=0.2)
            if msg is not None and msg.time_boot_ms > t_req + 100:
                (att if msg.get_type() == "ATTITUDE" else pos).append(msg.time_boot_ms)
        steps = {b - a for a, b in zip(att[-12:], att[-11:])}
        assert len(att) >= 15 and steps == {100} and pos == [], (att, pos)    # 10 Hz of sim time
        texts = []
        end = time.monotonic() + 30.0
        next_hb = 0.0
        while time.monotonic() < end:                 # a GCS's ordinary traffic: 1 Hz heartbeats, pings
            if time.monotonic() >= next_hb:
                c.mav.request_data_stream_send(1, 1, m.MAV_DATA_STREAM_ALL, 4, 1)    # as MAVProxy
                c.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                c.mav.system_time_send(int(time.time() * 1e6), 0)
                c.mav.ping_send(int(time.time() * 1e6), 1, 0, 0)
                next_hb = time.monotonic() + 1.0
            msg = c.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
            if msg is not None:
                texts.append(msg.text)
        assert texts == []
    finally:
        stats = sitl.stop()
    assert stats["rejected"] == 0 and stats["counters"]["params_set"] == 1


@pytest.mark.slow
def test_a_guided_client_from_arducopters_documentation(tmp_path):
    """Written from ArduCopter's documented GUIDED behaviour only: SET_MODE GUIDED (ACKed as
    command 11), arm, MAV_CMD_NAV_TAKEOFF to 2 m (param 7, above home), hold with
    SET_ATTITUDE_TARGET thrust 0.5 (climb rate 0) for 5 s, LAND, disarmed after landing."""
    sitl = ArduSitl(tmp_path)
    try:
        c, hb = client(sitl.serial1)

        def ack(cmd):
            return c.recv_match(type="COMMAND_ACK", blocking=True, timeout=3,
                                condition=f"COMMAND_ACK.command == {cmd}")

        def command(cmd, *p):
            c.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p))))
            return ack(cmd).result

        c.mav.set_mode_send(1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4)
        assert ack(m.MAVLINK_MSG_ID_SET_MODE).result == m.MAV_RESULT_ACCEPTED
        assert command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1) == m.MAV_RESULT_ACCEPTED
        assert command(m.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0) == m.MAV_RESULT_ACCEPTED

        def alt():
            return c.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=1).relative_alt / 1000.0

        end = time.monotonic() + 10
        while time.monotonic() < end and abs(alt() - 2.0) > 0.05:
            pass
        assert abs(alt() - 2.0) <= 0.05                            # the take-off altitude, above home
        alts, end = [], time.monotonic() + 5.0
        while time.monotonic() < end:
            c.mav.set_attitude_target_send(0, 1, 1, 0b00000111, [1, 0, 0, 0], 0, 0, 0, 0.5)
            g = c.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.1)
            if g is not None:
                alts.append(g.relative_alt / 1000.0)
        # climb rate 0 held by the vertical velocity loop: within 5 cm of 2 m (a GPS-grade hold)
        assert len(alts) > 20 and max(abs(a - 2.0) for a in alts) <= 0.05
        c.mav.set_mode_send(1, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9)
        assert ack(m.MAVLINK_MSG_ID_SET_MODE).result == m.MAV_RESULT_ACCEPTED
        # LAND_SPEED 0.5 m/s from 2 m, the land detector, then DISARM after 2 s: < 12 s
        end, disarmed = time.monotonic() + 12, None
        while time.monotonic() < end and disarmed is None:
            h = c.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if h is not None and h.custom_mode == 9 and not h.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED:
                disarmed = alt()
        assert disarmed is not None and abs(disarmed) < 0.05
    finally:
        stats = sitl.stop()
    assert stats["rejected"] == 0 and stats["flight_mode"] == "LAND" and not stats["armed"]


def test_offboard_refuses_the_torque_path_on_ardupilot(tmp_path):
    sitl = ArduSitl(tmp_path)
    try:
        r = gvac("offboard", "--connect", f"tcp:127.0.0.1:{sitl.serial1}", "--output", "torque",
                 "--out", str(tmp_path / "o"), "--state-dir", str(tmp_path / "st"), timeout=60)
    finally:
        stats = sitl.stop()
    assert r.returncode == 2 and "ArduPilot has no torque input" in r.stderr
    assert not stats["armed"] and not (tmp_path / "st").exists()       # nothing changed


@pytest.mark.slow
def test_guid_options_left_changed_by_a_crash_is_restored(tmp_path):
    """A crash left GUID_OPTIONS = 8 with the original (0) on disk, in the file named by this
    vehicle's system id and AUTOPILOT_VERSION uid: the next start restores it first; at the
    end of the flight it is 0 again and the file is gone; another vehicle's file (another uid)
    is neither applied nor removed."""
    FILE = "ardupilot-sys1-4756414300000002-guid-options.json"
    sitl = ArduSitl(tmp_path)
    try:
        c, _ = client(sitl.serial0)
        c.mav.param_set_send(1, 1, b"GUID_OPTIONS", 8.0, m.MAV_PARAM_TYPE_INT32)
        assert c.recv_match(type="PARAM_VALUE", blocking=True, timeout=3).param_value == 8.0
        state = tmp_path / "st"
        state.mkdir()
        (state / "ardupilot-sys1-4756414300000001-guid-options.json").write_text('{"GUID_OPTIONS": 4}\n')
        (state / FILE).write_text('{"GUID_OPTIONS": 0}\n')       # this vehicle's (its uid)
        scen = tmp_path / "short.yaml"
        scen.write_text("extends: hover\nduration_s: 3.0\nsettle_after_s: 1.0\n")
        r = gvac("offboard", "--connect", f"tcp:127.0.0.1:{sitl.serial1}", "--output", "rates",
                 "--controller", "tuned-ardupilot", "--scenario", str(scen),
                 "--out", str(tmp_path / "o"), "--state-dir", str(state), timeout=120)
        c.mav.param_request_read_send(1, 1, b"GUID_OPTIONS", -1)
        final = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=3,
                             condition="PARAM_VALUE.param_id == 'GUID_OPTIONS'")
    finally:
        sitl.stop()
    out = r.stdout + r.stderr
    assert "GUID_OPTIONS restored to 0 (left changed by an earlier run" in out
    assert "GUID_OPTIONS 0 → 8" in out and r.returncode == 0, out[-3000:]
    assert final.param_value == 0.0 and not (state / FILE).exists()
    assert (state / "ardupilot-sys1-4756414300000001-guid-options.json").exists()   # another's: kept


def test_fly_refuses_the_torque_path_on_ardupilot(tmp_path):
    r = gvac("fly", "--autopilot", "ardupilot", "--out", str(tmp_path / "a"))
    assert r.returncode == 2 and "--autopilot ardupilot needs --output rates" in r.stderr
    assert not (tmp_path / "a").exists()


@pytest.mark.slow
def test_fly_the_article_scenario_on_ardupilot_in_lockstep(tmp_path):
    """Issue 10: `gvac fly --autopilot ardupilot --output rates --scenario paper --lockstep`
    (the controller by default tuned-ardupilot, whose lead inverts ArduCopter's attitude
    controller): z ≤ 5e-3 m and angles ≤ 3e-2 rad after 10 s; every one of the 7 501 samples
    of the 30 s at 250 Hz answered in lockstep, none late."""
    r = gvac("fly", "--autopilot", "ardupilot", "--output", "rates", "--scenario", "paper", "--lockstep",
             "--port", "0", "--out", str(tmp_path), timeout=400)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    met = json.loads((tmp_path / "metrics.json").read_text())
    assert met["controller"] == "tuned-ardupilot"
    errs = {c: v["max_abs_after_settle"] for c, v in met["channels"].items()}
    print("ArduPilot, lockstep over TCP, max |e| after 10 s:", errs, "transport:", met["transport"])
    t = met["transport"]
    # first that it was lockstep throughout (a partner silent for --lockstep-wait sends the SITL back to
    # real-time pacing: seen at load average 10, 101 late, 0.3× real time, roll 2.5e-2 rad)
    assert t["lockstep_fallbacks"] == 0
    assert t["cycles"] == 7501 and t["late_or_missing_setpoints"] == 0 and t["rejected_messages"] == 0
    # then within 1.5× of docs/ardupilot.md's figures (9.5e-4 m; 6.4e-3, 6.8e-3, 2.1e-3 rad): the
    # lockstep flight is deterministic (tests/figures.py); issue 10's bounds were 5e-3 / 3e-2
    assert over(errs, ARDUPILOT, DETERMINISTIC) == {}
    assert "GUID_OPTIONS restored to 0" in r.stdout


@pytest.mark.slow
def test_a_param_set_on_ardupilot_takes_effect_in_flight(tmp_path, vehicle):
    """ATC_RAT_RLL_P changed by PARAM_SET (ground station, SERIAL0) before a lockstep flight
    from the ground (SERIAL1, `--from-ground`): the flight equals the in-process run through
    the same ArduCopter attitude controller with that gain (`simulate(autopilot="ardupilot")`),
    and differs from the run with ArduCopter's default."""
    import dataclasses

    import numpy as np

    import gvac.common.config as config
    from gvac.common.metrics import LOG_COLUMNS, read_log_csv
    from gvac.sim.flight import simulate

    scen = tmp_path / "short.yaml"
    scen.write_text("extends: paper\nduration_s: 8.0\nsettle_after_s: 4.0\n")
    sitl = ArduSitl(tmp_path, "--lockstep", "--scenario", str(scen))
    try:
        c, _ = client(sitl.serial0)
        c.mav.param_set_send(1, 1, b"ATC_RAT_RLL_P", 0.16, m.MAV_PARAM_TYPE_REAL32)
        pv = c.recv_match(type="PARAM_VALUE", blocking=True, timeout=3,
                          condition="PARAM_VALUE.param_id == 'ATC_RAT_RLL_P'")
        assert pv.param_value == pytest.approx(0.16)
        # the delay predictor off: its horizon comes from TIMESYNC on the wall clock, which a
        # lockstep link can be judged by only after a few exchanges (a sample or two flown with a
        # horizon of a few µs changes the law's clock: not this test's subject)
        ctl = tmp_path / "ctl.yaml"
        ctl.write_text("extends: tuned-ardupilot\ndelay_compensation: 'off'\n")
        r = gvac("offboard", "--connect", f"tcp:127.0.0.1:{sitl.serial1}", "--output", "rates",
                 "--controller", str(ctl), "--scenario", str(scen), "--from-ground",
                 "--out", str(tmp_path / "o"), "--state-dir", str(tmp_path / "st"), timeout=180)
    finally:
        sitl.stop()
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    tcp = read_log_csv(tmp_path / "o" / "log.csv")
    ctrl, sc = config.load("controller", str(ctl)), config.load("scenario", scen)
    gain = ArduSettings(rat_p=(0.16, 0.135, 0.18))
    ref = simulate(vehicle, ctrl, sc, output="rates", autopilot="ardupilot", ardupilot_settings=gain).log
    default = simulate(vehicle, ctrl, sc, output="rates", autopilot="ardupilot").log
    roll = LOG_COLUMNS.index("state_roll")
    assert tcp.shape == ref.shape
    diff, changed = np.max(np.abs(tcp[:, roll] - ref[:, roll])), np.max(np.abs(tcp[:, roll] - default[:, roll]))
    print(f"roll: TCP against in process {diff:.2e} rad, against ArduCopter's default gain {changed:.2e} rad")
    # the flight is its twin: measured 1.05e-7 rad in each of five runs (float32 on the wire;
    # the default-gain twin 2.34e-2 away). The bound is PX4's lockstep twins' (1e-6,
    # tests/test_udp_flight.py), ~10x the measured. A first target flown a physics step after
    # its sample (the ArduCopter SITL ran in real time until the first target: fixed with
    # awaiting_target, tested on a fake clock below) measured 1.05e-3 rad; three steps, 5.2e-2
    assert diff <= 1e-6
    assert changed > 1e-2                                               # the gain did change the flight
    assert dataclasses.replace(gain, rat_p=ArduSettings().rat_p) == ArduSettings()


@pytest.mark.slow
def test_tuned_ardupilot_survives_rate_gains_twenty_percent_off(vehicle):
    """The lead is derived for ArduCopter's default ATC_RAT_*_P; a vehicle tuned otherwise must
    still fly: in process through the same attitude controller, `paper` with every rate P 20 %
    below or above (the I and D kept) stays within 1.5× of the documented figures after 10 s:
    z of the nominal gains' (9.5e-4 m; measured 6.78e-4 and 6.68e-4), the angles of README's
    "with every ATC_RAT_*_P 20 % off: ≤ 1.1e-2" (measured 9.8e-3 / 9.1e-3 / 1.10e-2 rad at
    0.8, 5.4e-3 / 5.4e-3 / 5.8e-3 at 1.2; issue 10's bounds were 5e-3 m, 3e-2 rad). (With
    tuned-rates' k0 of 20 /s the vehicle fell at 18 % off.)"""
    import gvac.common.config as config
    from gvac.sim.flight import simulate
    ctrl, scen = config.load("controller", "tuned-ardupilot"), config.load("scenario", "paper")
    base = ArduSettings().rat_p
    for scale in (0.8, 1.2):
        s = ArduSettings(rat_p=tuple(p * scale for p in base))
        ch = simulate(vehicle, ctrl, scen, output="rates", autopilot="ardupilot", ardupilot_settings=s).metrics["channels"]
        assert ch["z"]["max_abs_after_settle"] <= DETERMINISTIC * ARDUPILOT["z"], scale
        for c in ("roll", "pitch", "yaw"):
            assert ch[c]["max_abs_after_settle"] <= DETERMINISTIC * ARDUPILOT_RATE_P_OFF, (scale, c)


class _Clock:
    def __init__(self):
        self.t = 100.0

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += max(0.0, dt)


def _from_ground_start(answer_delay_s: float, stall_s: float) -> tuple[dict, list]:
    """The ArduCopter personality in lockstep on a fake clock, in GUIDED on the ground; a
    scripted partner arms at 20 ms of clock time and, from the first sample after the arm's
    ACK, answers every sample (the first ``answer_delay_s`` after it, the others 0.1 ms after),
    as ``gvac offboard --from-ground`` does. ``stall_s``: the process loses that long once just
    before the arm arrives (as if descheduled), so the arm is read in the middle of the steps
    real time then catches up. Returns {physics step: the stamp [ms] of the target flown in it}."""
    from flight_common.vehicle import VehicleParams
    from mavlink_bridge.link import codec
    from sitl_plant.autopilot.ardupilot import GUIDED
    from sitl_plant.autopilot.server import SitlOptions, SitlServer
    from sitl_plant.autopilot.streams import SAMPLE_ID
    from sitl_plant.physics.plant import Plant

    clock, mav = _Clock(), codec(255, 190)
    opts = SitlOptions(gcs_remote=None, autopilot="ardupilot", serial0_port=0, serial1_port=0, lockstep=True)
    srv = SitlServer(Plant(VehicleParams()), opts, log=lambda *a, **k: None, clock=clock)
    srv.links[0].schedule.set_rate(SAMPLE_ID, 250.0, 0)
    srv.commander.change_mode(GUIDED)
    t_arm = clock.t + 0.020
    arm = mav.command_long_encode(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    pending = [(t_arm, arm)]                      # (clock time due, message)
    stall = [t_arm - 0.0012, stall_s] if stall_s > 0.0 else None     # at the poll before the arm
    flown: dict = {}
    answered: list = []                           # the samples answered, in order
    send_streams, physics_step = srv.send_streams, srv.physics_step

    def on_sample() -> bool:
        sampled = send_streams()
        if sampled and srv.commander.armed:
            stamp = srv.samples.last_sample_ms
            sp = mav.set_attitude_target_encode(stamp, 1, 1, m.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
                                                [1, 0, 0, 0], 0.1, 0.0, 0.0, 0.6)
            pending.append((clock.t + (1e-4 if answered else answer_delay_s), sp))
            answered.append(stamp)
        return sampled

    def step() -> None:
        if srv.setpoint is not None:
            flown[srv.plant.steps] = round(srv.setpoint.time_s * 1000.0)
        physics_step()

    def poll(timeout: float) -> None:
        nonlocal stall
        if stall is not None and timeout > 0.0 and clock.t >= stall[0]:
            clock.t += stall[1]                   # descheduled in the wait: back late, nothing read
            stall = None
            return
        end = clock.t + max(0.0, timeout)
        for due, msg in sorted(pending, key=lambda p: p[0]):
            if due <= end:
                clock.t = max(clock.t, due)
                pending.remove((due, msg))
                srv.on_datagram(srv.links[0], msg.pack(mav), ("127.0.0.1", 9))
                return                            # input ends the select, as on a socket
            break
        clock.t = end

    srv.send_streams, srv.physics_step, srv.poll = on_sample, step, poll
    try:
        srv.pacer.run(lambda: srv.plant.steps >= 200)
    finally:
        srv.close()
    assert srv.commander.armed and srv.commander.offboard
    return flown, answered


@pytest.mark.parametrize("stall_s", [0.0, 0.010])
@pytest.mark.parametrize("answer_delay_s", [0.0005, 0.0025, 0.0061])
def test_a_from_ground_start_flies_each_target_from_its_sample(answer_delay_s, stall_s):
    """Lockstep from the arming in GUIDED on: however late the first target comes on the wall
    clock (0.5, 2.5, 6.1 ms: at 1 kHz 0, 2 and 6 steps of real time), and with the arm read in
    the middle of a real-time catch-up (a 10 ms stall), every target is flown from the physics
    step of the sample it answers to the next sample (steps = ms at 1 kHz, a sample every 4),
    as `simulate(autopilot="ardupilot")` flies it."""
    flown, answered = _from_ground_start(answer_delay_s, stall_s)
    first = min(flown)
    assert flown[first] == first == answered[0]   # the first target, from its sample's step
    assert first % 4 == 0 and len(flown) == 200 - first
    assert all(stamp == step - step % 4 for step, stamp in flown.items())


def test_lockstep_waits_at_ground_idle_in_guided_and_not_in_arducopters_own_modes():
    """The personality's lockstep: not disarmed, waiting armed in GUIDED on the ground for the
    first target, then while targets fly; not once a take-off was asked (the climb and the
    hover until the hand-over are ArduCopter's own, no setpoint answers their samples), nor in
    LAND; after a re-arm in GUIDED it waits again."""
    from sitl_plant.autopilot.arducopter import ArduCopterPersonality
    from sitl_plant.autopilot.ardupilot import GUIDED, LAND_MODE

    v, plant, c, _ = ardu_vehicle()
    pers = ArduCopterPersonality()
    c.disarm("test")
    c.change_mode(GUIDED)
    assert not pers.lockstep_now(c)                     # disarmed
    plant.x[2], plant.landed = 0.0, True
    assert c.arm(1.0, 0.0, True) == m.MAV_RESULT_ACCEPTED
    assert c.awaiting_target and pers.lockstep_now(c)  # ground idle: the partner's turn
    assert c.takeoff(2.0) == m.MAV_RESULT_ACCEPTED
    assert not c.awaiting_target and not pers.lockstep_now(c)
    c.takeoff_done()                                    # GUIDED holds at the altitude
    assert not pers.lockstep_now(c)
    c.setpoint_received()                               # the hand-over's first target
    assert c.offboard and pers.lockstep_now(c)
    c.change_mode(LAND_MODE)
    assert not pers.lockstep_now(c)
    c.disarm("test")
    c.change_mode(GUIDED)
    assert c.arm(1.0, 0.0, True) == m.MAV_RESULT_ACCEPTED and pers.lockstep_now(c)
