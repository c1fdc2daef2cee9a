"""Several vehicles on the wire, each on its instance's ports (issue 21, items 1–2; docs/fleet.md):
``gvac sitl --instance I`` and ``gvac offboard --instance I`` as separate processes over real UDP.

Instances 3 and 4 stand for "two instances ≤ 9", not 0 and 1: instance 0's ports are PX4's
defaults, which a SITL or PX4 left running on a shared machine holds (seen while this was
written: 14540, 14580 and 18570 bound by another session's process); 3 and 4 number the same way.
"""
import json
import re
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from flight_common.frames import global_to_ned
from figures import REAL_TIME
from gvac.common.metrics import LOG_COLUMNS, read_log_csv
from mavlink_bridge.link import receive
from sitl_helpers import ROOT, listen, mavutil, wait_msg

pytestmark = pytest.mark.slow      # separate processes over loopback UDP, seconds each

A, B = 3, 4                        # two instances ≤ 9: each its own offboard port 14540 + I
SHARED = (10, 11)                  # two instances ≥ 10: both send to 14549
SHORT = "duration_s: 4.0\nsettle_after_s: 2.0\n"     # the article's scenario, 4 s of it


class Vehicle:
    """``gvac sitl --instance I`` in its own process (lockstep unless told)."""

    def __init__(self, tmp, instance: int, *extra: str, lockstep: bool = True, scenario=None):
        self.instance, self.stats_path = instance, tmp / f"sitl_{instance}.json"
        self.log_path = tmp / f"sitl_{instance}.log"
        cmd = [sys.executable, "-m", "gvac", "sitl", "--instance", str(instance), "--no-realtime-priority",
               "--lockstep" if lockstep else "--realtime", "--stats-out", str(self.stats_path), *extra]
        if scenario is not None:
            cmd += ["--scenario", str(scenario)]
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=self.log, stderr=subprocess.STDOUT)

    def stop(self) -> dict:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            self.proc.wait(timeout=10)
        self.log.close()
        assert self.proc.returncode == 0, self.log_path.read_text()
        return json.loads(self.stats_path.read_text())

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.log.close()


def offboard(out, instance: int, scenario, *extra: str) -> subprocess.Popen:
    """``gvac offboard --instance I`` flying ``scenario`` (output in ``out``)."""
    return subprocess.Popen([sys.executable, "-m", "gvac", "offboard", "--instance", str(instance),
                             "--scenario", str(scenario), "--out", str(out), "--no-realtime-priority", *extra],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def wait_line(proc, text: str) -> list[str]:
    """The offboard process's lines up to the first that contains ``text``."""
    seen = []
    for line in proc.stdout:
        seen.append(line)
        if text in line:
            return seen
    raise AssertionError(f"no {text!r} in:\n{''.join(seen)}")


def finish(proc, timeout: float = 120.0) -> str:
    out, _ = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, out
    return out


def systems_heard(conn, seconds: float) -> dict[int, set]:
    """System id → the addresses it was heard from, over ``seconds`` of wall time."""
    heard: dict[int, set] = {}
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        for msg in receive(conn, 0.1):
            if msg.get_type() != "BAD_DATA":
                heard.setdefault(msg.get_srcSystem(), set()).add(msg._rx_addr)
    return heard


def bytewise_int(value: float) -> int:
    """PX4's PARAM_ENCODE_BYTEWISE: an INT32 parameter's bytes in the float field."""
    return struct.unpack("<i", struct.pack("<f", value))[0]


def param_of(gcs, addr, system: int, name: bytes, timeout: float = 5.0):
    """PARAM_REQUEST_READ to ``system`` sent to the vehicle at ``addr`` (as QGC sends on each
    vehicle's link); the PARAM_VALUE that comes back, and the systems that answered."""
    gcs.port.sendto(gcs.mav.param_request_read_encode(system, 1, name, -1).pack(gcs.mav), addr)
    answered, got = set(), None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and got is None:
        m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
        if m is not None and m.param_id == name.decode():
            answered.add(m.get_srcSystem())
            if m.get_srcSystem() == system:
                got = m
    return got, answered


@pytest.mark.parametrize("shape", ["processes", "fleet"])
def test_each_instance_on_its_own_port_and_one_ground_station_sees_them_all(tmp_path, shape):
    """A pymavlink client on 14540 + I hears system I + 1 only; a ground station on 14550 hears
    both from their own ports (18570 + I), reads each one's MAV_SYS_ID by target_system, and
    each one's HOME_POSITION is its spawn point, 2 m east per instance. The same whether the two
    vehicles are two ``gvac sitl --instance I`` processes or one ``gvac sitl --vehicles 2
    --instance 3`` (whose world reports them 2 m apart, no collision)."""
    clients = {i: listen(14540 + i) for i in (A, B)}
    gcs = listen(14550)
    if shape == "fleet":
        vehicles = [Vehicle(tmp_path, A, "--vehicles", "2", lockstep=False)]
    else:
        vehicles = [Vehicle(tmp_path, i, lockstep=False) for i in (A, B)]
    try:
        for i in (A, B):
            wait_msg(clients[i], "HEARTBEAT", timeout=30)           # started (imports take seconds)
        heard = {i: systems_heard(clients[i], 1.0) for i in (A, B)}
        assert heard == {A: {A + 1: {("127.0.0.1", 14580 + A)}}, B: {B + 1: {("127.0.0.1", 14580 + B)}}}, heard
        ground = systems_heard(gcs, 1.2)
        # another session's vehicle may send to 14550 too: ours are there, each from its own port
        assert ground[A + 1] == {("127.0.0.1", 18570 + A)} and ground[B + 1] == {("127.0.0.1", 18570 + B)}
        for i in (A, B):
            got, answered = param_of(gcs, ("127.0.0.1", 18570 + i), i + 1, b"MAV_SYS_ID")
            assert got is not None and bytewise_int(got.param_value) == i + 1 and answered == {i + 1}
            # sent to the other vehicle's link, a request for system i + 1 is not answered there
            other = B if i == A else A
            got, answered = param_of(gcs, ("127.0.0.1", 18570 + other), i + 1, b"MAV_SYS_ID", timeout=0.5)
            assert got is None and answered == set()
        homes = {i: wait_msg(gcs, "HOME_POSITION", lambda m, s=i + 1: m.get_srcSystem() == s) for i in (A, B)}
        north, east, _ = global_to_ned(homes[B].latitude * 1e-7, homes[B].longitude * 1e-7,
                                       homes[B].altitude * 1e-3, (homes[A].latitude * 1e-7, homes[A].longitude * 1e-7,
                                                                  homes[A].altitude * 1e-3))
        # 2 m east, to the global messages' resolution (1e-7°: 1.1 cm north, 0.75 cm east here)
        assert abs(north) <= 0.011 and abs(east - 2.0) <= 0.011, (north, east)
        stats = [v.stop() for v in vehicles]
    finally:
        for v in vehicles:
            v.kill()
        for c in (*clients.values(), gcs):
            c.close()
    if shape == "fleet":
        (world,) = [s["world"] for s in stats]
        assert world["collisions"] == [] and world["min_separation_pair"] == [A + 1, B + 1]
        assert abs(world["min_separation_m"] - 2.0) < 1e-6
        stats = [stats[0]["vehicles"][str(i + 1)] for i in (A, B)]
    # the request sent to the wrong vehicle: counted there as for another target, never applied
    assert [s["counters"]["wrong_target"] for s in stats] == [1, 1]


def flown(out):
    log = read_log_csv(out / "log.csv")
    assert len(log) > 900, len(log)          # 4 s at 250 Hz
    return log


def max_diff(a, b) -> float:
    """The largest difference of two logs (a column logged as NaN, e.g. a reference not
    defined, must be NaN in both)."""
    assert a.shape == b.shape, (a.shape, b.shape)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    return float(np.nanmax(np.abs(a - b)))


@pytest.fixture(scope="module")
def alone(tmp_path_factory):
    """Instance B flown alone in lockstep: the figures each twin is held to."""
    tmp = tmp_path_factory.mktemp("alone")
    scen = tmp / "short.yaml"
    scen.write_text(SHORT)
    v = Vehicle(tmp, B, "--gcs", "off", scenario=scen)
    try:
        finish(offboard(tmp / "o", B, scen))
        v.stop()
    finally:
        v.kill()
    return scen, flown(tmp / "o")


def test_four_vehicles_at_once_each_flies_as_alone_and_one_killed_harms_no_other(tmp_path, alone):
    """Four vehicles at once in lockstep, each flown by its own ``gvac offboard --instance I``:
    A and B (≤ 9: 14540 + I each) in one ``gvac sitl --vehicles 2 --instance 3 --lockstep``
    process (sitl_plant.autopilot.fleet_clock), 10 and 11 each in its own ``gvac sitl
    --instance I`` process, both sending to 14549.

    ``--instance 10`` listens on 14549 and hears both 11 and 12: the source lock by system id
    (11) keeps it on its own vehicle, the other counted and named. A second process cannot
    listen on that port too (the kernel hands each datagram to one socket), so ``--instance 11``
    writes to its vehicle's own port (udpout 14591), and the vehicle answers the partner that
    writes to it, as PX4's mavlink_receiver.cpp does. B's controller starts only once A's flies:
    B's time stands still until its first setpoint (it boots later, the fleet's clock running
    on with A). A's controller is SIGKILLed 1 s into its flight: its vehicle holds (the
    offboard-loss failsafe) and the fleet stops waiting for it; every other flight is the one
    flown alone, and each lands and disarms."""
    scen, ref = alone
    lo, hi = SHARED
    fleet = Vehicle(tmp_path, A, "--vehicles", "2", "--gcs", "off", scenario=scen)
    alone_procs = {i: Vehicle(tmp_path, i, "--gcs", "off", scenario=scen) for i in SHARED}
    ctl = {}
    try:
        ctl[lo] = offboard(tmp_path / f"o{lo}", lo, scen)
        seen = wait_line(ctl[lo], f"autopilot {lo + 1}/1 (PX4) on udpin:0.0.0.0:14549")
        ctl[hi] = offboard(tmp_path / f"o{hi}", hi, scen, "--connect", f"udpout:127.0.0.1:{14580 + hi}")
        # A flies the article's 30 s scenario: killed 1 s of wall time in, it is in the air
        # however fast lockstep runs (its figures are not compared)
        ctl[A] = offboard(tmp_path / f"o{A}", A, "paper")
        wait_line(ctl[A], "flying the scenario")
        ctl[B] = offboard(tmp_path / f"o{B}", B, scen)
        time.sleep(1.0)
        ctl[A].send_signal(signal.SIGKILL)
        ctl[A].wait()
        outs = {i: finish(ctl[i]) for i in (B, lo, hi)}
        fleet_stats = fleet.stop()
        stats = {i: v.stop() for i, v in alone_procs.items()}
    finally:
        for p in ctl.values():
            if p.poll() is None:
                p.kill()
        for v in (fleet, *alone_procs.values()):
            v.kill()
    stats.update({i: fleet_stats["vehicles"][str(i + 1)] for i in (A, B)})
    assert f"another source on the link: system {hi + 1} at 127.0.0.1:{14580 + hi}" in "".join(seen) + outs[lo]
    for i in (B, lo, hi):
        d = max_diff(flown(tmp_path / f"o{i}"), ref)
        print(f"instance {i} flown beside three others against instance {B} alone: max |Δ| {d:.3e}")
        assert d <= 1e-9
        assert not stats[i]["armed"] and stats[i]["rejected"] == 0
    assert fleet_stats["mode"] == "lockstep" and fleet_stats["world"]["collisions"] == []
    # A's vehicle, its controller gone: PX4's offboard-loss failsafe, COM_OF_LOSS_T (1 s of sim
    # time, the SITL's default) after the lockstep partner went silent (how low it was then,
    # the machine's load decides: what it does after the hold is not asserted). The last setpoint
    # came at most one 4 ms control period and a 1 ms physics step before the partner was
    # called silent: 1 s − 5 ms ≤ held − silent ≤ 1 s + 1 ms, within ±10 ms
    log = fleet.log_path.read_text()
    silent = float(re.search(rf"\[system {A + 1}\] \[sitl t=\s*([\d.]+)\] Lockstep partner silent", log).group(1))
    held = float(re.search(rf"\[system {A + 1}\] \[sitl t=\s*([\d.]+)\] Failsafe: offboard signal lost, holding",
                           log).group(1))
    assert 1.0 - 0.01 <= held - silent <= 1.0 + 0.01, log
    assert stats[A]["rejected"] == 0


def test_an_ardupilot_instance_on_its_tcp_ports_with_its_system_id(tmp_path):
    """``gvac sitl --autopilot ardupilot --instance 2``: SERIAL1 on TCP 5782 and SERIAL0 on 5780
    (sim_vehicle.py -I 2), system 3 on both, SYSID_THISMAV 3 (--auto-sysid)."""
    v = Vehicle(tmp_path, 2, "--autopilot", "ardupilot", "--gcs", "off", lockstep=False)
    conns = []
    try:
        for port in (5782, 5780):
            deadline = time.monotonic() + 30
            while True:                     # the SITL's ports open once its imports are done
                try:
                    c = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255,
                                                   source_component=190, autoreconnect=False)
                    break
                except OSError:
                    assert time.monotonic() < deadline and v.proc.poll() is None, v.log_path.read_text()
                    time.sleep(0.2)
            conns.append(c)
            hb = c.wait_heartbeat(timeout=5)
            assert hb.get_srcSystem() == 3 and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        conns[0].mav.param_request_read_send(3, 1, b"SYSID_THISMAV", -1)
        pv = conns[0].recv_match(type="PARAM_VALUE", blocking=True, timeout=5,
                                 condition="PARAM_VALUE.param_id == 'SYSID_THISMAV'")
        assert pv is not None and pv.get_srcSystem() == 3 and pv.param_value == 3.0
        v.stop()
    finally:
        for c in conns:
            c.close()
        v.kill()


def max_errors_after(log, t0: float) -> dict:
    """Max |e| per channel after ``t0`` [s] of a log (its columns: gvac.common.metrics.LOG_COLUMNS)."""
    col = {n: i for i, n in enumerate(LOG_COLUMNS)}
    after = log[:, col["t"]] >= t0
    return {c: float(np.max(np.abs(log[after, col[f"err_{c}"]]))) for c in ("z", "roll", "pitch", "yaw")}


def test_a_fleet_process_flown_in_real_time_by_a_controller_per_vehicle(tmp_path, alone):
    """``gvac sitl --vehicles 2 --instance 3`` in real time, each vehicle flown by its own
    ``gvac offboard --instance I``; A's controller is SIGKILLed 1 s into its flight. B flies the
    4 s flight, its attitude within the real-time margin (tests/figures.py REAL_TIME, 3×) of the
    lockstep flight alone, lands and disarms; A's vehicle, in the same process, takes PX4's offboard-loss
    failsafe (said under its system id); the world reports the minimum separation, no collision."""
    scen, ref = alone
    fleet = Vehicle(tmp_path, A, "--vehicles", "2", "--gcs", "off", lockstep=False, scenario=scen)
    try:
        ctl = {i: offboard(tmp_path / f"o{i}", i, "paper" if i == A else scen) for i in (A, B)}
        wait_line(ctl[A], "flying the scenario")
        time.sleep(1.0)
        ctl[A].send_signal(signal.SIGKILL)
        ctl[A].wait()
        finish(ctl[B])
        stats = fleet.stop()
    finally:
        for p in ctl.values():
            if p.poll() is None:
                p.kill()
        fleet.kill()
    bound = {c: REAL_TIME * e for c, e in max_errors_after(ref, 2.0).items()}
    got = max_errors_after(flown(tmp_path / f"o{B}"), 2.0)
    print(f"instance {B} in the fleet, real time: max |e| after 2 s {got}; lockstep alone × 3: {bound}")
    # the attitude within the real-time margin of the flight alone; not z: 2 s after the start
    # the climb is still settling, at the mercy of late setpoints, which on this shared 2-core
    # machine ran from 4 % to 57 % of the samples with two vehicles in one Python process (z
    # seen 0.057–0.236 m against 0.056 m alone; docs/fleet.md)
    assert all(got[c] <= bound[c] for c in ("roll", "pitch", "yaw")), (got, bound)
    v = stats["vehicles"][str(B + 1)]
    # flown by its controller throughout: at least a second's worth (250) of its setpoints applied
    # (in real time a share of them comes late on this loaded 2-core machine: 39–568 of 1001 seen)
    assert not v["armed"] and v["rejected"] == 0 and v["counters"]["setpoints_applied"] > 250, v
    assert re.search(rf"\[system {A + 1}\] \[sitl t=\s*[\d.]+\] Failsafe: offboard signal lost, holding",
                     fleet.log_path.read_text()), fleet.log_path.read_text()
    world = stats["world"]
    assert world["collisions"] == [] and world["min_separation_pair"] == [A + 1, B + 1]
    # they start 2 m apart and the article's scenario does not hold horizontal position (each
    # drifts on its own in real time: measured 1.57 m at the closest once): no closer than the
    # sum of the rotor-tip radii (no collision), and never further than the start
    tips = 2 * 0.2 * (1 + 1 / 2 ** 0.5)
    print(f"fleet: minimum separation {world['min_separation_m']:.3f} m at t={world['min_separation_t_s']} s; "
          f"late or missing setpoints of {B + 1}: {v['late_or_missing_setpoints']} of {v['cycles']}")
    assert tips < world["min_separation_m"] <= 2.0 + 1e-9
