"""Soak benchmark (issue 9): a long real-time flight; prints measured figures, asserts nothing.

    python bench/bench_soak.py [--minutes 10] [--json FILE]

Flies the `hover` scenario for the given time in real time (SITL and offboard controller as two
processes over loopback UDP), samples both processes' resident memory (VmRSS, /proc) every
5 s, and prints the growth of each from the end of the first minute (imports, caches and the
collector's first rounds settled) to the end, with the SITL's counters and late samples.
Targets: SITL ≤ 2 MB, offboard ≤ 5 MB.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def rss_kb(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    from tests.sitl_helpers import free_port

    tmp = Path(tempfile.mkdtemp(prefix="gvac_soak_"))
    scen = tmp / "soak.yaml"
    scen.write_text(f"extends: hover\nduration_s: {a.minutes * 60.0}\n")
    port = free_port()
    sitl = subprocess.Popen([sys.executable, "-m", "gvac", "sitl", "--realtime", "--scenario", str(scen),
                             "--offboard", f"127.0.0.1:{port}", "--offboard-local-port", "0", "--gcs", "off",
                             "--stats-out", str(tmp / "sitl_stats.json")], cwd=ROOT,
                            stdout=open(tmp / "sitl.log", "w"), stderr=subprocess.STDOUT)
    off = subprocess.Popen([sys.executable, "-m", "gvac", "offboard", "--connect", f"udpin:127.0.0.1:{port}",
                            "--scenario", str(scen), "--out", str(tmp / "o")], cwd=ROOT,
                           stdout=open(tmp / "offboard.log", "w"), stderr=subprocess.STDOUT)
    samples = []
    t0 = time.monotonic()
    while off.poll() is None:
        samples.append((time.monotonic() - t0, rss_kb(sitl.pid), rss_kb(off.pid)))
        time.sleep(5.0)
    sitl.terminate()
    sitl.wait(timeout=10)
    stats = json.loads((tmp / "sitl_stats.json").read_text())
    live = [s for s in samples if s[1] and s[2]]
    base = next((s for s in live if s[0] >= 60.0), live[0])
    end = live[-1]
    res = {"minutes": a.minutes, "offboard_exit": off.returncode,
           "sitl_rss_kb": {"after_1_min": base[1], "end": end[1], "growth": end[1] - base[1]},
           "offboard_rss_kb": {"after_1_min": base[2], "end": end[2], "growth": end[2] - base[2]},
           "late_or_missing_setpoints": stats["late_or_missing_setpoints"], "cycles": stats["cycles"],
           "counters": {k: v for k, v in stats["counters"].items() if v}, "samples": live}
    print(f"{a.minutes:g} min real time, hover: offboard exit {off.returncode}")
    print(f"SITL RSS {base[1] / 1024:.1f} MB after 1 min → {end[1] / 1024:.1f} MB at the end "
          f"(growth {(end[1] - base[1]) / 1024:.2f} MB; target ≤ 2 MB)")
    print(f"offboard RSS {base[2] / 1024:.1f} MB after 1 min → {end[2] / 1024:.1f} MB at the end "
          f"(growth {(end[2] - base[2]) / 1024:.2f} MB; target ≤ 5 MB)")
    print(f"setpoints: {stats['cycles']} answered, {stats['late_or_missing_setpoints']} late or missing; "
          f"counters {res['counters']}")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
