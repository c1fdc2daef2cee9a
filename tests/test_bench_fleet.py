"""bench/bench_fleet.py (the cost per vehicle, docs/fleet.md): a real two-vehicle run in
lockstep writes every figure, and the profile's accounting counts each entry into pymavlink once."""
import cProfile
import json
import math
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
    import os
    _, _, ru = os.wait4(child.pid, 0)
    child.returncode = 0
    total = ru.ru_utime + ru.ru_stime
    assert seen >= 0.3 - 0.02 and abs(total - seen) <= 0.05, (seen, total)
