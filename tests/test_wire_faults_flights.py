"""Issue 20 item 2 over the wire: a fault set in flight the way each autopilot's simulator takes
it, against a separate `gvac offboard` process — ArduPilot's SIM_ENGINE_FAIL / SIM_ENGINE_MUL by
PARAM_SET over TCP (lockstep), PX4's MAV_CMD_INJECT_FAILURE motor off over UDP (lockstep)."""
import dataclasses
import subprocess
import sys
import time

import pytest

import gvac.common.config as config
from flight_common.environment import FaultParams
from gvac.common.fault_metrics import fault_metrics
from gvac.common.metrics import LOG_COLUMNS, read_log_csv
from gvac.sim.flight import simulate
from sitl_helpers import ROOT, Sitl, command, listen, mavutil, wait_msg
from sitl_plant.autopilot.params import int_to_wire
from test_ardupilot import ArduSitl, client

m = mavutil.mavlink
COL = {n: i for i, n in enumerate(LOG_COLUMNS)}


def offboard(*args):
    return subprocess.Popen([sys.executable, "-m", "gvac", "offboard", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


class SimClock:
    """The vehicle's time [s since boot] and its arming, from what a ground station reads."""

    def __init__(self, conn):
        self.conn, self.boot_s, self.armed_s, self.disarmed_s = conn, 0.0, None, None

    def read(self, timeout=0.2):
        msg = self.conn.recv_match(blocking=True, timeout=timeout)
        if msg is None:
            return None
        if hasattr(msg, "time_boot_ms"):
            self.boot_s = msg.time_boot_ms / 1000.0
        if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
            armed = bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
            if armed and self.armed_s is None:
                self.armed_s = self.boot_s
            if not armed and self.armed_s is not None and self.disarmed_s is None:
                self.disarmed_s = self.boot_s
        return msg

    def until(self, cond, timeout=120.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not cond():
            self.read()
        assert cond(), "the flight did not get there in time"


@pytest.mark.slow
def test_sim_engine_mul_in_flight_on_ardupilot_gives_the_in_process_figures(tmp_path, vehicle):
    """SIM_ENGINE_FAIL 0 before, SIM_ENGINE_MUL 0.65 at 5 s of a lockstep hover (GUIDED from the
    ground over SERIAL1, the ground station on SERIAL0): the peaks after the fault are within
    10 % of the in-process flight through the same ArduCopter attitude controller whose scenario
    declares motor 1 at 0.65 from the time the PARAM_SET took effect."""
    scen = tmp_path / "hover8.yaml"
    scen.write_text("extends: hover\nduration_s: 8.0\nsettle_after_s: 3.0\n")
    ctl = tmp_path / "ctl.yaml"
    ctl.write_text("extends: tuned-ardupilot\ndelay_compensation: 'off'\n")
    sitl = ArduSitl(tmp_path, "--lockstep", "--scenario", str(scen))
    try:
        c, _ = client(sitl.serial0)
        c.mav.param_set_send(1, 1, b"SIM_ENGINE_FAIL", 0.0, m.MAV_PARAM_TYPE_INT32)
        wait_msg(c, "PARAM_VALUE", lambda p: p.param_id == "SIM_ENGINE_FAIL")
        proc = offboard("--connect", f"tcp:127.0.0.1:{sitl.serial1}", "--output", "rates", "--controller", str(ctl),
                        "--scenario", str(scen), "--from-ground", "--out", str(tmp_path / "o"),
                        "--state-dir", str(tmp_path / "st"))
        clock = SimClock(c)
        clock.until(lambda: clock.armed_s is not None and clock.boot_s >= clock.armed_s + 5.0)
        c.mav.param_set_send(1, 1, b"SIM_ENGINE_MUL", 0.65, m.MAV_PARAM_TYPE_REAL32)
        clock.until(lambda: c.messages.get("PARAM_VALUE") is not None
                    and c.messages["PARAM_VALUE"].param_id == "SIM_ENGINE_MUL", timeout=10)
        t_fault = clock.boot_s - clock.armed_s
        out, err = proc.communicate(timeout=240)
    finally:
        sitl.stop()
    assert proc.returncode == 0, out[-3000:] + err[-3000:]
    fault = (FaultParams(kind="rotor_loe", start_s=t_fault, motor=1, effectiveness=0.65),)
    sc = config.load("scenario", scen)
    ref = simulate(vehicle, config.load("controller", str(ctl)), dataclasses.replace(sc, faults=fault),
                   output="rates", autopilot="ardupilot").log
    tcp = read_log_csv(tmp_path / "o" / "log.csv")
    wire, local = (fault_metrics(log, COL, fault, sc.settle_after_s)[0]["peak_abs_after"] for log in (tcp, ref))
    print(f"fault at {t_fault:.3f} s; peaks over TCP {wire}; in process {local}")
    for ch, v in local.items():
        assert wire[ch] == pytest.approx(v, rel=0.10), ch
    assert local["roll"] > 10 * fault_metrics(ref, COL, fault, sc.settle_after_s)[0]["band_before"]["roll"]


@pytest.mark.slow
def test_px4_motor_off_in_an_offboard_torque_flight_is_disarmed_by_the_offboard_process(tmp_path):
    """MAV_CMD_INJECT_FAILURE motor 1 off at 4 s of a lockstep torque hover: DENIED with
    SYS_FAILURE_EN = 0 (nothing changes), ACCEPTED with 1; PX4's failure detector is off in
    offboard torque, the offboard process notices the vehicle beyond control and forces a
    disarm within 5 s, and exits with status 3 saying why."""
    scen = tmp_path / "hover12.yaml"
    scen.write_text("extends: hover\nduration_s: 12.0\nsettle_after_s: 3.0\n")
    with Sitl(tmp_path, "--scenario", str(scen), lockstep=True) as sitl:
        c = listen(sitl.gcs_port)
        c.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        wait_msg(c, "HEARTBEAT")
        proc = offboard("--connect", f"udpin:127.0.0.1:{sitl.port}", "--output", "torque", "--controller", "tuned",
                        "--scenario", str(scen), "--out", str(tmp_path / "o"))
        clock = SimClock(c)
        clock.until(lambda: clock.armed_s is not None and clock.boot_s >= clock.armed_s + 4.0)
        motor_off = (m.MAV_CMD_INJECT_FAILURE, m.FAILURE_UNIT_SYSTEM_MOTOR, m.FAILURE_TYPE_OFF, 1.0)
        assert command(c, *motor_off).result == m.MAV_RESULT_DENIED
        t_denied = clock.boot_s
        clock.until(lambda: clock.boot_s >= t_denied + 0.5)               # denied: it flies on
        assert clock.disarmed_s is None and proc.poll() is None
        c.mav.param_set_send(1, 1, b"SYS_FAILURE_EN", int_to_wire(1), m.MAV_PARAM_TYPE_INT32)
        wait_msg(c, "PARAM_VALUE", lambda p: p.param_id == "SYS_FAILURE_EN")
        assert command(c, *motor_off).result == m.MAV_RESULT_ACCEPTED
        t_off = clock.boot_s
        clock.until(lambda: clock.disarmed_s is not None, timeout=60)
        out, err = proc.communicate(timeout=60)
        sitl.stop()
    print(f"motor off at {t_off:.2f} s, disarmed at {clock.disarmed_s:.2f} s; the process said: {err[-400:]}")
    assert clock.disarmed_s - t_off <= 5.0
    assert proc.returncode == 3 and "the vehicle is beyond control" in out + err and "forced a disarm" in out + err
