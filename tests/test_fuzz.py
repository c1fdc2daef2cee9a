"""Issue 9: a seeded fuzzer (tests/fuzz.py) against the SITL during a real-time OFFBOARD
flight: over 100 000 hostile messages, no crash, nothing refused applied, the flight within
its bounds, and every counter equal to what the fuzzer built."""
import json
import os
import pickle
import subprocess
import sys
import time

import pytest

from figures import REAL_TIME, in_process, over
from fuzz import Fuzzer
from sitl_helpers import ROOT, Sitl

COUNTED = ("malformed", "unknown_message", "wrong_target", "invalid_field", "reordered",
           "from_future", "bad_signature")


SENDER = """
import pickle, socket, sys, time
datagrams = pickle.loads(open(sys.argv[1], "rb").read())
port, spread_s = int(sys.argv[2]), float(sys.argv[3])
fz = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
t0 = time.monotonic()
for i in range(0, len(datagrams), 100):            # bursts of 100 datagrams
    for d in datagrams[i:i + 100]:
        fz.sendto(d, ("127.0.0.1", port))
    time.sleep(max(0.0, t0 + spread_s * (i + 100) / len(datagrams) - time.monotonic()))
"""


def kernel_drops(port: int) -> int:
    """Datagrams the kernel dropped at the UDP socket bound to ``port`` (its receive buffer
    full: /proc/net/udp's last column), so that a stall of the SITL on a loaded machine is told
    from a datagram the SITL did not count."""
    drops = 0
    for line in open("/proc/net/udp").read().splitlines()[1:]:
        cols = line.split()
        if int(cols[1].split(":")[1], 16) == port:
            drops += int(cols[-1])
    return drops


def fly_under_fuzz(tmp_path, fuzzer: Fuzzer, n_messages: int, *sitl_args, key=None, spread_s: float = 20.0):
    """Fly `paper` in real time while the fuzzer's datagrams (at least ``n_messages``
    messages) go to the SITL's offboard port in bursts, spread over ``spread_s``."""
    datagrams = []
    while fuzzer.messages < n_messages:
        datagrams.append(fuzzer.datagram())
    scen = tmp_path / "short.yaml"
    scen.write_text(f"extends: paper\nduration_s: {spread_s + 4.0}\n")
    with Sitl(tmp_path, *sitl_args) as sitl:
        port = sitl.local_port()
        extra = ["--signing-key", str(key)] if key else []
        ctl = subprocess.Popen([sys.executable, "-m", "gvac", "offboard", "--connect", f"udpin:127.0.0.1:{sitl.port}",
                                "--scenario", str(scen), "--out", str(tmp_path / "o"), *extra],
                               cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for line in ctl.stdout:
            if "flying the scenario" in line:
                break
        # the fuzzing starts 1 s into the flight (wall clock) and lasts spread_s; the scenario
        # is spread_s + 4 s long, so it ends under fuzz, and the errors after 10 s are judged
        # on a flight fuzzed throughout
        time.sleep(1.0)
        blob = tmp_path / "datagrams.pickle"
        blob.write_bytes(pickle.dumps(datagrams))
        # the attacker is its own process at the lowest CPU priority: on a vehicle the attacker's
        # CPU is not the vehicle's, while its datagrams are (the SITL still judges every one);
        # sharing 2 cores at equal priority, a 200 ms stall of the SITL was seen once in CI
        sender = subprocess.Popen([sys.executable, "-c", SENDER, str(blob), str(port), str(spread_s)],
                                  preexec_fn=lambda: os.nice(19))
        assert sender.wait(timeout=60 + spread_s) == 0
        out, err = ctl.communicate(timeout=90 + spread_s)
        drops = kernel_drops(port)
        stats = sitl.stop()
    stats["kernel_drops"] = drops
    assert ctl.returncode == 0, out + err
    met = json.loads((tmp_path / "o" / "metrics.json").read_text())
    met["in_process"] = in_process(scen)
    return stats, met


def check(stats, met, fuzzer):
    c = stats["counters"]
    got = {k: c[k] for k in COUNTED}
    want = {k: fuzzer.expected.get(k, 0) for k in COUNTED}
    errs = {k: v["max_abs_after_settle"] for k, v in met["channels"].items()}
    print(f"{fuzzer.messages} messages; counted {got}; kernel drops {stats['kernel_drops']}; flight {errs}")
    if stats["kernel_drops"] == 0:
        assert got == want
    else:      # a stall filled the 1 MiB buffer: what was lost was never read; all read was counted
        assert all(got[k] <= want[k] for k in COUNTED) and sum(got.values()) < sum(want.values()), (got, want)
        assert sum(want.values()) - sum(got.values()) <= 100 * stats["kernel_drops"]   # ≤ 100 messages a datagram
    # nothing the fuzzer sent moved the vehicle: the flight is the same scenario's in process
    # (6.6e-4 m, 1.5e-3–2.0e-3 rad) within REAL_TIME× (tests/figures.py; was 2e-2)
    assert over(errs, met["in_process"], REAL_TIME) == {}


@pytest.mark.slow
def test_fuzzing_an_unsigned_vehicle_in_flight(tmp_path):
    f = Fuzzer(seed=11)
    stats, met = fly_under_fuzz(tmp_path, f, 100_000)
    check(stats, met, f)


@pytest.mark.slow
def test_fuzzing_a_signed_vehicle_in_flight(tmp_path):
    key = tmp_path / "key"
    key.write_text(bytes(range(32)).hex())
    f = Fuzzer(seed=12, key=bytes(range(32)), wrong_key=bytes(range(1, 33)))
    stats, met = fly_under_fuzz(tmp_path, f, 100_000, "--signing-key", str(key), key=key)
    check(stats, met, f)
