"""``gvac offboard --setpoints`` over real UDP: a planner process (pymavlink; this file run as a
script) sends a sequence of position setpoints, paced on the vehicle position the offboard
process relays to it, to ``gvac offboard --setpoints udpin:…`` flying a ``gvac sitl``; the
vehicle's LOCAL_POSITION_NED in the .tlog reaches each within 0.3 m, in order; then the
planner falls silent and the vehicle holds the last one. In lockstep, and in real time through
the impairment proxy (10 % loss, 0–10 ms jitter) on both links."""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
import time

import pytest

from sitl_helpers import ROOT, Sitl, free_port, gvac

# flight time [s] from which each setpoint is sent (NED [m]); none from SILENT_S on
SEQUENCE = ((0.5, (1.0, 0.0, -1.0)), (4.5, (1.0, 1.0, -1.5)), (8.5, (0.0, 0.5, -1.0)))
SILENT_S = 12.5
DURATION_S = 15.0
REACH_M = 0.3


def planner(url: str, deadline_s: float) -> int:
    """Send SEQUENCE as SET_POSITION_TARGET_LOCAL_NED (position only, yaw 0), one for each
    LOCAL_POSITION_NED relayed (its time_boot_ms is the flight's time); a HEARTBEAT a second."""
    from mavlink_bridge.link import mavutil
    conn = mavutil.mavlink_connection(url, source_system=42, source_component=1, dialect="common")
    mask = 0b0000_1101_1111_1000          # vx..az and yaw rate ignored
    sent, beat, end = 0, 0.0, time.monotonic() + deadline_s
    while time.monotonic() < end:
        if time.monotonic() - beat >= 1.0:
            conn.mav.heartbeat_send(18, 8, 0, 0, 4)          # MAV_TYPE_ONBOARD_CONTROLLER, INVALID
            beat = time.monotonic()
        msg = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2)
        if msg is None:
            continue
        t = msg.time_boot_ms / 1000.0
        now = [p for t0, p in SEQUENCE if t >= t0]
        if now and t < SILENT_S:
            conn.mav.set_position_target_local_ned_send(int(t * 1000), 0, 0, 1, mask, *now[-1],
                                                        0, 0, 0, 0, 0, 0, 0.0, 0.0)
            sent += 1
    print(json.dumps({"sent": sent}))
    return 0


def _vehicle_positions(tlog) -> list[tuple[float, tuple[float, float, float]]]:
    from mavlink_bridge.link import mavutil
    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        if m.get_srcSystem() == 1:
            out.append((m.time_boot_ms / 1000.0, (m.x, m.y, m.z)))
    return out


def _reached_in_order(track) -> list[float]:
    """For each setpoint, the closest the vehicle came after it reached the one before."""
    best, k = [], 0
    for _, p in SEQUENCE:
        d = [math.dist(q, p) for _, q in track[k:]]
        i = min(range(len(d)), key=d.__getitem__)
        best.append(d[i])
        k += i
    return best


def _scenario(tmp_path):
    path = tmp_path / "setpoints.yaml"
    path.write_text(f"extends: hover\nduration_s: {DURATION_S}\nsettle_after_s: 1.0\n")
    return path


def _fly(tmp_path, sitl_port: int, extra=(), setpoints_port=None, planner_url=None, timeout=240):
    sp_port = setpoints_port or free_port()
    plan = subprocess.Popen([sys.executable, __file__, planner_url or f"udpout:127.0.0.1:{sp_port}", "150"],
                            cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        r = gvac("offboard", "--connect", f"udpin:127.0.0.1:{sitl_port}", "--scenario", str(_scenario(tmp_path)),
                 "--setpoints", f"udpin:127.0.0.1:{sp_port}", "--out", str(tmp_path / "o"), *extra, timeout=timeout)
    finally:
        plan.terminate()
        out, _ = plan.communicate(timeout=10)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return r, json.loads((tmp_path / "o" / "metrics.json").read_text())


def _check(tmp_path, r, met):
    sp = met["setpoints"]
    assert sp["accepted"] > 100 and sp["refused"] == sp["invalid"] == 0, sp
    assert sp["stale"] >= 1 and "holding the position" in r.stdout     # the planner's silence (in real time a stall may add one)
    track = _vehicle_positions(tmp_path / "o" / "flight.tlog")
    best = _reached_in_order(track)
    assert max(best) < REACH_M, best
    t_start = float(re.search(r"flying the scenario from t=([0-9.]+) s", r.stdout).group(1))
    last = [q for t, q in track if SILENT_S + 1.0 < t - t_start < DURATION_S - 0.1]
    # held after the silence (flight time): where the last setpoint was, never down (altitude kept)
    assert len(last) > 200 and max(math.dist(q, SEQUENCE[-1][1]) for q in last) < REACH_M, last[-3:]
    return best


@pytest.mark.slow
def test_a_planner_flies_the_vehicle_through_its_setpoints_in_lockstep(tmp_path):
    with Sitl(tmp_path, lockstep=True, scenario=str(_scenario(tmp_path))) as sitl:
        r, met = _fly(tmp_path, sitl.port)
        sitl.stop()
    best = _check(tmp_path, r, met)
    print("closest to each setpoint [m]:", best, "setpoints:", met["setpoints"])


@pytest.mark.slow
def test_through_loss_and_jitter_in_real_time(tmp_path):
    from impair import ImpairmentProxy, parse_impairment
    spec = parse_impairment("loss=0.1,jitter=10ms,seed=5")
    offboard_port, sp_port = free_port(), free_port()
    vehicle = ImpairmentProxy(spec, ("127.0.0.1", offboard_port)).start()       # SITL → proxy → offboard
    upstream = ImpairmentProxy(spec, ("127.0.0.1", sp_port)).start()            # planner → proxy → offboard
    try:
        with Sitl(tmp_path, "--offboard", f"127.0.0.1:{vehicle.listen_port}", scenario=str(_scenario(tmp_path))) as sitl:
            r, met = _fly(tmp_path, offboard_port, setpoints_port=sp_port,
                          planner_url=f"udpout:127.0.0.1:{upstream.listen_port}")
            sitl.stop()
            lossy = vehicle.stats(), upstream.stats()
    finally:
        vehicle.stop()
        upstream.stop()
    best = _check(tmp_path, r, met)
    for st in lossy:                       # the impairment was there, both ways
        assert st["down"]["dropped"] > 0 and st["up"]["dropped"] > 0, st
    print("closest to each setpoint [m]:", best, "setpoints:", met["setpoints"])


if __name__ == "__main__":
    sys.exit(planner(sys.argv[1], float(sys.argv[2])))
