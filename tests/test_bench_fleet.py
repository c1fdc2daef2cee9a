"""bench/bench_fleet.py (the cost per vehicle, docs/fleet.md): a real two-vehicle run in
lockstep writes every figure, and the profile's accounting counts each entry into pymavlink once."""
import cProfile
import json
import math
import os
import pstats
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))

from bench_fleet import DECODE, ENCODE, entered_s, proc_cpu_s  # noqa: E402
from mavlink_bridge.link import mavlink2  # noqa: E402

KEYS = {"sitl_cpu_s_per_vehicle_s", "controller_cpu_s_per_vehicle_s", "lockstep_rtf", "realtime_late_fraction_max"}


@pytest.mark.slow
def test_two_vehicles_two_seconds_in_lockstep_give_every_figure(tmp_path):
    """``--sizes 2 --seconds 2 --lockstep-only``: one ``gvac sitl --vehicles 2`` and two ``gvac
    offboard`` processes over UDP (instances 20, 21); each CPU figure positive and finite, the
    real-time factor positive, the real-time late fraction null (not flown)."""
    out = tmp_path / "fleet.json"
    r = subprocess.run([sys.executable, "bench/bench_fleet.py", "--sizes", "2", "--seconds", "2", "--lockstep-only",
                        "--profile-n", "0", "--json", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    got = json.loads(out.read_text())
    row = got["2"]
    assert KEYS <= set(row), row
    for k in ("sitl_cpu_s_per_vehicle_s", "controller_cpu_s_per_vehicle_s", "lockstep_rtf"):
        assert math.isfinite(row[k]) and row[k] > 0, (k, row[k])
    assert row["realtime_late_fraction_max"] is None and got["mavlink_share"] is None
    # the window: from the later controller's first law cycle (its t ≥ 0.5 s, the arming) to the
    # earlier vehicle's --max-time 2.5 s: at most 2 s, less the boot stagger of the two
    assert 0.5 <= row["window_sim_s"] <= 2.0 + 1e-9, row
    assert "| 2 |" in r.stdout and got["meta"]["load_before"]


def _pack_and_parse(n: int) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = b"".join(mav.attitude_quaternion_encode(k, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3).pack(mav) for k in range(n))
    rx = mavlink2.MAVLink(None)
    msgs = rx.parse_buffer(buf)
    assert len(msgs) == n
    return buf


def test_the_profile_counts_each_entry_into_pymavlink_once():
    """Encoding and then parsing a buffer in one call each: the decode time found by summing
    every outermost entry into the decoder equals parse_buffer's own cumulative time (the single
    entry: parse_char and decode nested in it are not counted again), and the encode time is
    the cumulative time of the ``*_encode`` and ``pack`` calls."""
    prof = cProfile.Profile(time.process_time)
    prof.runcall(_pack_and_parse, 200)
    st = pstats.Stats(prof)
    here = {}
    for (file, _, func), (_, nc, _, ct, callers) in st.stats.items():
        if "dialects" in file:       # the time of each call made from this file, by function name
            from_here = [c for caller, c in callers.items() if caller[0] == __file__]
            here.setdefault(func, []).extend(from_here)
    (parse,) = here["parse_buffer"]
    assert parse[1] == 1 and entered_s(st, DECODE) == pytest.approx(parse[3], rel=1e-12)
    # encode: the 200 message constructions and the 200 packs called from here (the header's
    # pack and _pack inside them not counted again)
    assert [c[1] for c in here["attitude_quaternion_encode"] + here["pack"]] == [200, 200]
    direct = sum(c[3] for c in here["attitude_quaternion_encode"] + here["pack"])
    assert entered_s(st, ENCODE) == pytest.approx(direct, rel=1e-12)
    assert 0 < entered_s(st, ENCODE) < st.total_tt and 0 < entered_s(st, DECODE) < st.total_tt


def test_a_process_cpu_from_proc_matches_the_kernels_rusage():
    """/proc/PID/stat's user + system ticks of a child that burns CPU, read just before it ends,
    against os.wait4's rusage at its exit: within two 10 ms ticks and the little it spent after."""
    child = subprocess.Popen([sys.executable, "-c", "import sys,time\nt=time.process_time()\n"
                              "while time.process_time()-t<0.3: pass\nprint(1, flush=True)\nsys.stdin.read()"],
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline().strip() == "1"
    seen = proc_cpu_s(child.pid)
    child.stdin.close()
    _, _, ru = os.wait4(child.pid, 0)
    child.returncode = 0
    total = ru.ru_utime + ru.ru_stime
    assert seen >= 0.3 - 0.02 and abs(total - seen) <= 0.05, (seen, total)


def _frames(mav) -> list[bytes]:
    """One frame of each message the SITL streams and the controller sends in flight."""
    m = mav
    return [m.heartbeat_encode(2, 12, 157, 393216, 4, 3).pack(m),
            m.local_position_ned_encode(1234, 0.1, -2.5, -3.25, 0.01, 0.02, -0.5).pack(m),
            m.attitude_quaternion_encode(1234, 0.99, 0.01, -0.02, 0.1, 0.3, -0.2, 0.05, [0.0] * 4).pack(m),
            m.attitude_encode(1234, 0.01, -0.02, 0.1, 0.3, -0.2, 0.05).pack(m),
            m.actuator_output_status_encode(1234, 4, [0.5, 0.6, 0.7, 0.8] + [0.0] * 28).pack(m),
            m.highres_imu_encode(1234567, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0.2, 0.0, 0.4, 1013.0, 0, 0, 21.0, 7167).pack(m),
            m.global_position_int_encode(1234, 473977420, 85455940, 488000, 3000, 10, -20, 5, 9000).pack(m),
            m.set_actuator_control_target_encode(1234000, 0, 21, 1, [0.1, -0.2, 0.3, 0.72, 0, 0, 0, 0]).pack(m),
            m.timesync_encode(0, 1234567890123).pack(m)]


def test_fastcrc_and_pymavlinks_python_crc_put_the_same_bytes_on_the_wire(monkeypatch):
    """The benchmark's CRC A/B (``--crc-ab``) compares two implementations of one checksum:
    pymavlink with ``fastcrc`` (installed here) and its pure-Python fallback give the same CRC on
    every length 0–300 and the same frames byte for byte, which pymavlink's decoder with the
    fallback CRC reads back to the same fields."""
    pytest.importorskip("fastcrc")
    fast, slow = mavlink2._x25crc_fast, mavlink2._x25crc_slow
    for n in range(301):
        buf = bytes((37 * i + n) & 0xFF for i in range(n))
        assert fast(buf).crc == slow(buf).crc, n
    frames = {}
    for name, impl in (("fast", fast), ("slow", slow)):
        monkeypatch.setattr(mavlink2, "x25crc", impl)
        frames[name] = _frames(mavlink2.MAVLink(None, srcSystem=21, srcComponent=1))
    assert frames["fast"] == frames["slow"]
    rx = mavlink2.MAVLink(None)          # the fallback CRC still installed: it checks every frame
    tx = mavlink2.MAVLink(None, srcSystem=21, srcComponent=1)
    got = []
    for frame, sent in zip(frames["fast"], _frames(tx)):
        (msg,) = rx.parse_buffer(frame)
        assert msg.get_type() != "BAD_DATA" and msg.get_msgbuf() == frame == sent
        got.append(msg)
    assert (got[1].x, got[1].y, got[1].z, got[1].vz) == (pytest.approx(0.1, abs=1e-7), -2.5, -3.25, -0.5)
    assert got[6].lat == 473977420 and got[7].controls[3] == pytest.approx(0.72, abs=1e-7) and got[8].ts1 == 1234567890123
