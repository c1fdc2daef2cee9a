"""The controller and the SITL as separate processes over real UDP (issue 3 §5)."""
import json
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import gvac.common.config as config
from gvac.common.metrics import LOG_COLUMNS, read_log_csv
from gvac.sim.flight import simulate
from figures import DETERMINISTIC, PAPER_RATES, PAPER_TUNED, REAL_TIME, in_process, over
from sitl_helpers import ROOT, Sitl, fresh, gvac, listen, mavutil, wait_msg

pytestmark = pytest.mark.slow   # separate processes over loopback UDP, seconds each

m = mavutil.mavlink
COL = {n: i for i, n in enumerate(LOG_COLUMNS)}
ANGLES = ("roll", "pitch", "yaw")


def max_err(log, c, t0):
    t = log[:, COL["t"]]
    return float(np.max(np.abs(log[t >= t0, COL[f"err_{c}"]])))


def max_errs(log, t0: float = 10.0) -> dict:
    errs = {c: max_err(log, c, t0) for c in ("z", *ANGLES)}
    print(f"max |e| after {t0} s:", {c: f"{e:.3e}" for c, e in errs.items()})
    return errs


def flight_errs(met) -> dict:
    errs = {c: v["max_abs_after_settle"] for c, v in met["channels"].items()}
    print("flight, max |e| after settling:", {c: f"{e:.3e}" for c, e in errs.items()})
    return errs


@pytest.fixture(scope="module")
def lockstep_torque(tmp_path_factory):
    out = tmp_path_factory.mktemp("fly_torque")
    r = gvac("fly", "--lockstep", "--output", "torque", "--scenario", "paper", "--controller", "tuned",
             "--port", "0", "--out", str(out))
    assert r.returncode == 0, r.stdout + r.stderr
    return out


def test_lockstep_torque_flight_meets_the_core_bounds(lockstep_torque):
    log = read_log_csv(lockstep_torque / "log.csv")
    met = json.loads((lockstep_torque / "metrics.json").read_text())
    # lockstep throughout, or the flight is not the deterministic one the figures are for
    assert met["transport"]["late_or_missing_setpoints"] == 0, met["transport"]
    errs = max_errs(log)
    assert errs["z"] <= 1e-3                             # SPEC's core bounds
    for c in ANGLES:
        assert errs[c] <= 5e-3
    assert over(errs, PAPER_TUNED, DETERMINISTIC) == {}   # README: the same to 2 digits in lockstep
    for c in ("z", *ANGLES):
        assert met["channels"][c]["rmse_last_third"] <= met["channels"][c]["rmse_middle_third"]
    tr = met["transport"]
    assert tr["mode"] == "lockstep" and tr["output"] == "torque"
    assert tr["cycles"] >= 7500 and tr["late_or_missing_setpoints"] == 0
    assert 0.0 < tr["latency_ms_p50"] <= tr["latency_ms_p99"]
    assert (lockstep_torque / "tracking.png").stat().st_size > 10000


def test_lockstep_trajectory_over_udp_matches_the_in_process_run(lockstep_torque, vehicle, tuned):
    """Same law, same plant, same step order: what differs is float32 on the wire."""
    udp = read_log_csv(lockstep_torque / "log.csv")
    ref = simulate(vehicle, tuned, config.load("scenario", "paper")).log
    assert udp.shape == ref.shape
    assert np.max(np.abs(udp[:, COL["t"]] - ref[:, COL["t"]])) < 1e-9
    diff = {c: float(np.max(np.abs(udp[:, COL[f"state_{c}"]] - ref[:, COL[f"state_{c}"]]))) for c in ("z", *ANGLES)}
    print("lockstep over UDP against in process, max |Δstate|:", {c: f"{d:.2e}" for c, d in diff.items()})
    # README: "within 1e-4 m / 1e-4 rad". What differs is float32 on the wire: a state of
    # magnitude ≤ 1 rounds by at most 2^-24 ≈ 6e-8 per sample, and the closed loop does not
    # grow it (measured 4.1e-8 m, 4.7e-8–7.1e-8 rad); 1e-6 is 16 such roundings (was 1e-4)
    assert max(diff.values()) <= 1e-6


def test_the_tlog_is_readable_by_pymavlink(lockstep_torque):
    mlog = mavutil.mavlink_connection(str(lockstep_torque / "flight.tlog"))
    kinds = set()
    n = 0
    while True:
        msg = mlog.recv_match()
        if msg is None:
            break
        kinds.add(msg.get_type())
        n += 1
    # both directions: telemetry and ACKs in, setpoints and commands out
    assert {"HEARTBEAT", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "COMMAND_ACK",
            "SET_ACTUATOR_CONTROL_TARGET", "COMMAND_LONG"} <= kinds
    assert n > 15000
    r = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types", "COMMAND_ACK",
                        str(lockstep_torque / "flight.tlog")], capture_output=True, text=True)
    assert r.returncode == 0 and "COMMAND_ACK" in r.stdout


def test_lockstep_rates_flight_through_px4_default_inner_loops(tmp_path):
    r = gvac("fly", "--lockstep", "--output", "rates", "--scenario", "paper", "--port", "0", "--out", str(tmp_path))
    assert r.returncode == 0, r.stdout + r.stderr
    met = json.loads((tmp_path / "metrics.json").read_text())
    assert met["controller"] == "tuned-rates" and met["transport"]["output"] == "rates"
    assert met["transport"]["late_or_missing_setpoints"] == 0, met["transport"]     # lockstep throughout
    # and through the landing, which PX4 flies itself: no wait there, no partner called silent
    assert met["transport"]["lockstep_fallbacks"] == 0 and "Lockstep partner silent" not in r.stdout
    log = read_log_csv(tmp_path / "log.csv")
    # README's in-process figures (6.6e-4 m, 3.2e-4–5.8e-4 rad); without the rate-loop lead's
    # inverse they were 1.34e-2, 1.12e-2, 1.28e-2 rad: 20× beyond this bound
    assert over(max_errs(log), PAPER_RATES, DETERMINISTIC) == {}


def test_real_time_flight_of_ten_seconds(tmp_path):
    scen = tmp_path / "ten.yaml"
    scen.write_text("duration_s: 10.0\nsettle_after_s: 5.0\n")
    r = gvac("fly", "--realtime", "--output", "torque", "--scenario", str(scen), "--port", "0",
             "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stdout + r.stderr
    met = json.loads((tmp_path / "o" / "metrics.json").read_text())
    # the same 10 s in process is the figure (no page has this shortened flight; its t ≥ 5 s
    # still holds some of the take-off): real time within REAL_TIME× of it (tests/figures.py)
    assert over(flight_errs(met), in_process(scen), REAL_TIME) == {}
    tr = met["transport"]
    assert tr["mode"] == "realtime"
    # timing depends on how busy the machine is: printed, not asserted (README has figures)
    print(f"real time, 250 Hz, 10 s: {tr['cycles']} cycles, {tr['late_or_missing_setpoints']} late "
          f"or missing, latency p50 {tr['latency_ms_p50']:.2f} ms, p99 {tr['latency_ms_p99']:.2f} ms, "
          f"real-time factor {tr['real_time_factor']:.3f}")


def test_the_cut_rebuilt_from_the_motor_outputs_is_the_mixers_own(tmp_path, vehicle, tuned):
    """Over MAVLink the offboard process rebuilds what the mixer delivered from
    ACTUATOR_OUTPUT_STATUS and the vehicle file's mixer; in process the law reads the mixer
    itself. On the first seconds of `aggressive` (thrust and yaw cut by the mixer), the two
    independent paths flag the same steps and fly the same trajectory."""
    scen = tmp_path / "agg.yaml"
    scen.write_text("extends: aggressive\nduration_s: 6.0\nsettle_after_s: 3.0\n")
    r = gvac("fly", "--lockstep", "--output", "torque", "--scenario", str(scen), "--controller", "tuned",
             "--port", "0", "--out", str(tmp_path / "o"))
    assert r.returncode == 0, r.stdout + r.stderr
    udp = read_log_csv(tmp_path / "o" / "log.csv")
    ref = simulate(vehicle, tuned, config.load("scenario", str(scen))).log
    assert udp.shape == ref.shape
    cut = [COL[f"cut_{c}"] for c in ("z", *ANGLES)]
    assert ref[:, cut].sum() > 100                     # the mixer did cut, often
    assert np.mean(udp[:, cut] == ref[:, cut]) >= 0.999
    diff = {c: float(np.max(np.abs(udp[:, COL[f"state_{c}"]] - ref[:, COL[f"state_{c}"]]))) for c in ("z", *ANGLES)}
    print("aggressive, lockstep against in process, max |Δstate|:", {c: f"{d:.2e}" for c, d in diff.items()})
    # the mixer's cut is a threshold: a float32 rounding that moves one step across it grows on
    # this flight (measured 1.2e-7–3.4e-7 on z, roll, pitch and 1.35e-5 rad on yaw over 6 s);
    # 1e-4 is 7× the largest and 1/15 of the smallest error figure (was 1e-3)
    for c in ("z", *ANGLES):
        assert diff[c] <= 1e-4, c


def test_controller_killed_mid_flight_fails_safe(tmp_path):
    with Sitl(tmp_path) as sitl:
        gcs = listen(sitl.gcs_port)
        wait_msg(gcs, "HEARTBEAT")
        ctl = subprocess.Popen([sys.executable, "-m", "gvac", "offboard", "--connect",
                                f"udpin:127.0.0.1:{sitl.port}", "--out", str(tmp_path / "o")],
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            for line in ctl.stdout:
                if "flying the scenario" in line:
                    break
            time.sleep(4.0)      # wall clock: well into the flight (the climb is over at ~3.4 s)
            t_kill = fresh(gcs, "ATTITUDE").time_boot_ms / 1000.0
            ctl.send_signal(signal.SIGKILL)
            ctl.wait()
        finally:
            if ctl.poll() is None:
                ctl.kill()
        # the announcement: STATUSTEXT and a CRITICAL heartbeat in AUTO.LOITER (hold)
        t_text = None
        t_last = t_kill
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and t_text is None:
            msg = gcs.recv_match(blocking=True, timeout=0.1)
            if msg is None:
                continue
            if msg.get_type() == "ATTITUDE":
                t_last = msg.time_boot_ms / 1000.0
            if msg.get_type() == "STATUSTEXT" and "Failsafe" in msg.text:
                t_text = t_last
        assert t_text is not None
        # vehicle time, both sides: the loss timeout (1.0 s after the last setpoint, which came
        # before t_kill) + 0.05 s (t_kill is the first 20 Hz ATTITUDE after the kill, t_text the
        # last one before the text) + 0.2 s of scheduling margin: the controller's last
        # setpoints may have been queued, unsent, for that long on the shared 2-core machine
        # before the SIGKILL (a margin for the machine, not derived from the code)
        assert t_text - t_kill <= 1.0 + 0.2 + 0.05
        hb = wait_msg(gcs, "HEARTBEAT", lambda h: h.system_status == m.MAV_STATE_CRITICAL, timeout=2)
        assert hb.custom_mode == (4 << 16) | (3 << 24)   # AUTO.LOITER
        z_hold = fresh(gcs, "LOCAL_POSITION_NED").z
        assert z_hold < -0.5                             # still up there, holding
        # PX4 v1.15's defaults (COM_OBL_RC_ACT 0, no manual control: Hold) hold for good; until
        # a1c8949 this SITL landed 2 s later (and was on the ground 5 s after). 3 s on: still
        # holding, armed, in the air
        time.sleep(3.0)
        hb = fresh(gcs, "HEARTBEAT")
        assert hb.custom_mode == (4 << 16) | (3 << 24) and hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED
        assert fresh(gcs, "LOCAL_POSITION_NED").z < -0.5
        stats = sitl.stop()
    assert stats["armed"] and stats["flight_mode"] == "AUTO.LOITER" and stats["rejected"] == 0


def test_controller_stops_and_exits_non_zero_on_stale_telemetry(tmp_path):
    sitl = Sitl(tmp_path)
    with sitl:
        ctl = subprocess.Popen([sys.executable, "-m", "gvac", "offboard", "--connect",
                                f"udpin:127.0.0.1:{sitl.port}", "--out", str(tmp_path / "o")],
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for line in ctl.stdout:
            if "flying the scenario" in line:
                break
        time.sleep(1.0)                                  # flying (any time in the flight will do)
        sitl.proc.kill()                                 # the autopilot link dies
        out, err = ctl.communicate(timeout=10)
    assert ctl.returncode == 3
    assert "telemetry stale" in err and "stopped commanding" in err


def test_unanswered_commands_are_retried_then_fail_clearly(tmp_path):
    """A signing SITL drops the unsigned controller's commands and setpoints (heartbeats still
    pass): each stream request is retried until its deadline and given up, saying so (a stream
    request is not worth an abort: the autopilot's default streams may do); then the lockstep
    SITL, which never got a setpoint, re-sends its first sample, the vehicle's time stands still,
    and the pre-stream measures 0 states/s: the flight is refused (exit 5) naming the rate."""
    key = tmp_path / "key"
    key.write_text("ab" * 32)
    with Sitl(tmp_path, "--signing-key", str(key), lockstep=True) as sitl:
        r = gvac("offboard", "--connect", f"udpin:127.0.0.1:{sitl.port}", "--out", str(tmp_path / "o"),
                 "--command-deadline", "2", timeout=60)
        stats = sitl.stop()
    assert r.returncode == 5, r.stdout + r.stderr
    m = re.search(r"stream LOCAL_POSITION_NED: no COMMAND_ACK within 2 s \((\d+) tries\); flying with what",
                  r.stdout)
    assert m, r.stdout
    tries = int(m.group(1))
    # wall clock. A resend goes more than 0.3 s after the previous try and none after the
    # 2 s deadline, so at most 1 + ⌊2 / 0.3⌋ = 7 (strict: was ≤ 8); the loop checks at least
    # every 0.05 s (its receive timeout), so 6 tries take intervals of 0.4 s at most: 6 allows
    # the process 0.05 s of scheduling delay per resend beyond its own timeout
    assert 6 <= tries <= 7
    assert "stream ATTITUDE_QUATERNION: no COMMAND_ACK within 2 s" in r.stdout
    assert "telemetry rate 0.0 states/s measured in the pre-stream" in r.stderr
    # every try reached the SITL and was refused there (TIMESYNC is unsigned too)
    assert stats["counters"]["bad_signature"] >= tries and stats["counters"]["commands"] == 0


def test_a_signed_flight_over_udp(tmp_path):
    key = tmp_path / "key"
    key.write_text("a shared passphrase")
    scen = tmp_path / "short.yaml"
    scen.write_text("duration_s: 12.0\n")
    with Sitl(tmp_path, "--signing-key", str(key), lockstep=True) as sitl:
        r = gvac("offboard", "--connect", f"udpin:127.0.0.1:{sitl.port}", "--signing-key", str(key),
                 "--scenario", str(scen), "--out", str(tmp_path / "o"), timeout=120)
        stats = sitl.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    met = json.loads((tmp_path / "o" / "metrics.json").read_text())
    # signing changes what is on the wire, not the flight: lockstep, so the in-process flight of
    # the same scenario is its figure within DETERMINISTIC (tests/figures.py)
    assert over(flight_errs(met), in_process(scen), DETERMINISTIC) == {}
    assert stats["rejected"] == 0 and stats["counters"]["setpoints_applied"] > 2500
