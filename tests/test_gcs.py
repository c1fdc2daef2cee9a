"""Issue 10 (PX4 personality): what a ground station's connect sequence gets from the SITL, over
real UDP with pymavlink as the client; and a PARAM_SET that takes effect in flight."""
import dataclasses
import struct
import time

import pytest

from sitl_helpers import Sitl, command, fetch_param_list, gvac, listen, mavutil, wait_msg
from sitl_plant.autopilot.params import INT32, REAL32, int_to_wire, wire_to_int

m = mavutil.mavlink


def gcs(sitl):
    c = listen(sitl.gcs_port)
    c.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    wait_msg(c, "HEARTBEAT")
    return c


def test_bytewise_int_encoding_round_trips():
    for v in (0, 1, 4001, 250, -1, 2**31 - 1):
        assert wire_to_int(int_to_wire(v)) == v
    assert struct.pack("<f", int_to_wire(1)) == struct.pack("<i", 1)


def test_a_ground_station_connect_sequence(tmp_path):
    with Sitl(tmp_path) as sitl:
        c = gcs(sitl)
        # the whole parameter list: the count matches, every index once, in under 2 s
        got = fetch_param_list(c)           # the count matches, every index once, in under 2 s
        names = {pv.param_id: pv for pv in got.values()}
        assert {"COM_OF_LOSS_T", "COM_DISARM_LAND", "MC_ROLLRATE_P", "MC_ROLL_P", "MPC_Z_P"} <= set(names)
        assert names["MC_ROLLRATE_P"].param_type == REAL32
        assert names["MC_ROLLRATE_P"].param_value == pytest.approx(0.15)
        assert names["MAV_SYS_ID"].param_type == INT32 and wire_to_int(names["MAV_SYS_ID"].param_value) == 1
        assert names["MC_ROLLRATE_MAX"].param_value == pytest.approx(220.0)      # PX4's unit: deg/s
        # read by name and by index
        c.mav.param_request_read_send(1, 1, b"MPC_Z_P", -1)
        assert wait_msg(c, "PARAM_VALUE", lambda p: p.param_id == "MPC_Z_P").param_value == pytest.approx(1.0)
        c.mav.param_request_read_send(1, 1, b"", 0)
        assert wait_msg(c, "PARAM_VALUE", lambda p: p.param_index == 0).param_id == got[0].param_id
        # a set is echoed; a bad one is refused and the value in force echoed
        c.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 2.5, REAL32)
        assert wait_msg(c, "PARAM_VALUE", lambda p: p.param_id == "COM_OF_LOSS_T").param_value == pytest.approx(2.5)
        c.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", float("nan"), REAL32)
        assert wait_msg(c, "PARAM_VALUE", lambda p: p.param_id == "COM_OF_LOSS_T").param_value == pytest.approx(2.5)
        # FTP: an immediate NAK (file not found), so the client uses the parameter protocol
        req = [7, 0, 0, 4, 0, 0, 0, 0, 0, 0, 0, 0] + list(b"@PARAM/param.pck")
        c.mav.file_transfer_protocol_send(0, 1, 1, req + [0] * (251 - len(req)))
        nak = wait_msg(c, "FILE_TRANSFER_PROTOCOL", timeout=2)
        assert list(nak.payload)[:6] == [8, 0, 0, 129, 1, 4] and nak.payload[12] == 10
        # missions: none; a 3-item upload over the socket (the vehicle asks for each), read back,
        # then cleared
        c.mav.mission_request_list_send(1, 1)
        assert wait_msg(c, "MISSION_COUNT").count == 0
        c.mav.mission_count_send(1, 1, 3)
        for seq in range(3):
            assert wait_msg(c, "MISSION_REQUEST_INT").seq == seq
            c.mav.mission_item_int_send(1, 1, seq, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_NAV_WAYPOINT,
                                        0, 1, 0, 0, 0, 0, 473977420 + 100 * seq, 85455940, 5.0)
        assert wait_msg(c, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
        c.mav.mission_request_list_send(1, 1)
        assert wait_msg(c, "MISSION_COUNT").count == 3
        c.mav.mission_request_int_send(1, 1, 2)
        assert wait_msg(c, "MISSION_ITEM_INT").x == 473977620
        c.mav.mission_clear_all_send(1, 1)
        assert wait_msg(c, "MISSION_ACK").type == m.MAV_MISSION_ACCEPTED
        c.mav.mission_request_list_send(1, 1)
        assert wait_msg(c, "MISSION_COUNT").count == 0
        # PING and capabilities
        c.mav.ping_send(123456, 42, 0, 0)
        pong = wait_msg(c, "PING")
        assert (pong.seq, pong.time_usec, pong.target_system) == (42, 123456, 245)
        assert command(c, m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1).result == m.MAV_RESULT_ACCEPTED
        av = wait_msg(c, "AUTOPILOT_VERSION")
        assert av.capabilities & m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        assert not av.capabilities & m.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        assert (av.flight_sw_version >> 24, (av.flight_sw_version >> 16) & 0xFF) == (1, 13)
        # the streams a ground station shows
        ss = wait_msg(c, "SYS_STATUS")
        need = m.MAV_SYS_STATUS_SENSOR_3D_GYRO | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL | m.MAV_SYS_STATUS_SENSOR_GPS
        assert ss.onboard_control_sensors_present & need == need
        assert ss.onboard_control_sensors_health & need == need
        for kind in ("BATTERY_STATUS", "GPS_RAW_INT", "VFR_HUD"):
            wait_msg(c, kind, timeout=5)
        st = wait_msg(c, "SYSTEM_TIME", timeout=3)                   # 1 Hz, as PX4 sends it
        assert abs(st.time_unix_usec / 1e6 - time.time()) < 5.0 and st.time_boot_ms > 0
        stats = sitl.stop()
    c = stats["counters"]
    assert stats["rejected"] == 1 and c["invalid_field"] == 1 and c["params_set"] == 1   # the NaN set


@pytest.mark.slow
def test_a_param_set_takes_effect_in_flight(tmp_path, vehicle):
    """MC_ROLLRATE_P changed by PARAM_SET before a lockstep rates flight: the flight equals the
    in-process run with that gain (the SITL's rate loop and the in-process one both read it)."""
    import gvac.common.config as config
    from gvac.sim.flight import simulate
    from gvac.common.metrics import LOG_COLUMNS, read_log_csv
    from flight_common.px4_loops import Px4Gains
    import numpy as np

    scen = tmp_path / "short.yaml"
    scen.write_text("extends: paper\nduration_s: 8.0\nsettle_after_s: 4.0\n")
    with Sitl(tmp_path, "--scenario", str(scen), lockstep=True) as sitl:
        c = gcs(sitl)
        c.mav.param_set_send(1, 1, b"MC_ROLLRATE_P", 0.18, REAL32)
        assert wait_msg(c, "PARAM_VALUE", lambda p: p.param_id == "MC_ROLLRATE_P").param_value == pytest.approx(0.18)
        r = gvac("offboard", "--connect", f"udpin:127.0.0.1:{sitl.port}", "--output", "rates",
                 "--controller", "tuned-rates", "--scenario", str(scen), "--out", str(tmp_path / "o"), timeout=120)
        sitl.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    udp = read_log_csv(tmp_path / "o" / "log.csv")
    ctrl, sc = config.load("controller", "tuned-rates"), config.load("scenario", scen)
    ref = simulate(vehicle, ctrl, sc, output="rates",
                   autopilot_gains=dataclasses.replace(Px4Gains(), rate_p=(0.18, 0.15, 0.2))).log
    default = simulate(vehicle, ctrl, sc, output="rates").log
    roll = LOG_COLUMNS.index("state_roll")
    assert udp.shape == ref.shape
    diff, changed = np.max(np.abs(udp[:, roll] - ref[:, roll])), np.max(np.abs(udp[:, roll] - default[:, roll]))
    print(f"roll: UDP against in process {diff:.2e} rad, against PX4's default gain {changed:.2e} rad")
    # lockstep: what differs is float32 on the wire (test_udp_flight: ≤ 1e-6, 16 roundings of a
    # state ≤ 1 at 2^-24); the gain's own effect is 1000× that bound's floor
    assert diff <= 1e-6
    assert changed > 1e-3                                               # the gain did change the flight


@pytest.mark.slow
def test_thirty_seconds_of_ordinary_ground_station_traffic_raise_no_warning(tmp_path):
    """What MAVProxy and QGroundControl send while connected (1 Hz HEARTBEAT, SYSTEM_TIME,
    PING, REQUEST_DATA_STREAM, TIMESYNC, the parameter list and the mission list once), for
    30 s: not one STATUSTEXT from the SITL, nothing counted as rejected."""
    with Sitl(tmp_path) as sitl:
        c = gcs(sitl)
        c.mav.param_request_list_send(1, 1)
        c.mav.mission_request_list_send(1, 1)
        texts, next_hb = [], 0.0
        end = time.monotonic() + 30.0
        while time.monotonic() < end:
            if time.monotonic() >= next_hb:
                c.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                c.mav.system_time_send(int(time.time() * 1e6), 0)
                c.mav.ping_send(int(time.time() * 1e6), 1, 0, 0)
                c.mav.request_data_stream_send(1, 1, m.MAV_DATA_STREAM_ALL, 4, 1)
                c.mav.timesync_send(0, time.monotonic_ns())
                next_hb = time.monotonic() + 1.0
            msg = c.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
            if msg is not None:
                texts.append(msg.text)
        stats = sitl.stop()
    assert texts == [] and stats["rejected"] == 0
    assert stats["counters"]["unsupported"] >= 25     # REQUEST_DATA_STREAM, 1 Hz: PX4 ignores it
