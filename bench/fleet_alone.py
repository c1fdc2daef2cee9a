"""N vehicles in one lockstep fleet against each vehicle flown alone: prints measured figures,
asserts nothing.

    python bench/fleet_alone.py [--vehicles 50] [--seconds 4] [--alone 0,24,49] [--json FILE]

One ``gvac sitl --vehicles N --instance 100 --lockstep`` process, flown by N ``gvac offboard``
processes (each ``--connect udpout`` to its vehicle's own port 14580 + I and ``--sysid I + 1``,
so no controller binds the shared 14549, and instances 100… keep clear of the test suite's 0–11
and of bench_fleet.py's 20–69),
the article's scenario cut to ``--seconds``. Then each vehicle named by ``--alone`` flown alone
(``gvac sitl --instance I --lockstep``, one controller). Printed: the fleet's wall time and
sim seconds per wall second (the whole session: controllers' start-up, take-off, landing),
whether every controller exited 0, and for each vehicle flown alone the largest difference of
its log (every column) between the two flights. Each vehicle draws from the scenario's seed +
its instance (``gvac.apps.fleet_args.instance_plant``); the article's scenario has no noise
nor turbulence, so each is also compared with the fleet's first vehicle.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from machine import cpu_name

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gvac.common.metrics import read_log_csv   # noqa: E402  (after the path)

BASE = 100                        # the first instance: clear of the tests' 0–11 and bench_fleet's 20–69


def sitl(tmp: Path, instance: int, n: int | None, scen: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "gvac", "sitl", "--instance", str(instance), "--lockstep", "--gcs", "off",
           "--no-realtime-priority", "--scenario", str(scen), "--stats-out", str(tmp / "sitl.json")]
    if n is not None:
        cmd += ["--vehicles", str(n)]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=open(tmp / "sitl.log", "w"), stderr=subprocess.STDOUT)


def controller(tmp: Path, instance: int, scen: Path) -> subprocess.Popen:
    out = tmp / f"vehicle-{instance}"
    return subprocess.Popen([sys.executable, "-m", "gvac", "offboard", "--scenario", str(scen),
                             "--connect", f"udpout:127.0.0.1:{14580 + instance}", "--sysid", str(instance + 1),
                             "--out", str(out), "--no-realtime-priority"],
                            cwd=ROOT, stdout=open(tmp / f"offboard-{instance}.log", "w"), stderr=subprocess.STDOUT)


def fly(tmp: Path, instances: list[int], n: int | None, scen: Path) -> tuple[float, list[int]]:
    """Fly ``instances`` on one SITL process; (wall seconds, the controllers' exit codes)."""
    tmp.mkdir(parents=True, exist_ok=True)
    s = sitl(tmp, instances[0], n, scen)
    time.sleep(2.0 + 0.05 * len(instances))          # its sockets open before anyone writes
    t0 = time.monotonic()
    ctl = [controller(tmp, i, scen) for i in instances]
    codes = [p.wait(timeout=3600) for p in ctl]
    wall = time.monotonic() - t0
    s.send_signal(signal.SIGTERM)
    s.wait(timeout=30)
    return wall, codes


def max_diff(a: np.ndarray, b: np.ndarray) -> float:
    """The largest difference over the rows both logs have (a flight cut short is compared as
    far as it went; the rows compared are reported beside it)."""
    n = min(len(a), len(b))
    a, b = a[:n], b[:n]
    if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
        return float("inf")
    return float(np.nanmax(np.abs(a - b)))


def read_log(path: Path):
    return read_log_csv(path) if path.is_file() else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=50)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--alone", default=None, help="vehicle indices 0…N−1 flown alone (default: first, middle, last)")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    n = a.vehicles
    alone = [int(x) for x in a.alone.split(",")] if a.alone else sorted({0, n // 2, n - 1})
    tmp = Path(tempfile.mkdtemp(prefix="fleet_alone_"))
    scen = tmp / "short.yaml"
    scen.write_text(f"duration_s: {a.seconds}\nsettle_after_s: {a.seconds / 2}\n")   # the article's scenario, cut
    load0 = os.getloadavg()
    instances = [BASE + k for k in range(n)]
    wall, codes = fly(tmp / "fleet", instances, n, scen)
    logs = {i: lg for i in instances if (lg := read_log(tmp / "fleet" / f"vehicle-{i}" / "log.csv")) is not None}
    sim_s = max(v["sim_time_s"] for v in json.loads((tmp / "fleet" / "sitl.json").read_text())["vehicles"].values())
    # sim time of the whole session (survey, take-off, the flight, the landing) per wall second
    # from the controllers' start (their imports included) to the last one's exit
    out = {"vehicles": n, "flight_s": a.seconds, "fleet_sim_s": sim_s, "fleet_wall_s": round(wall, 1),
           "sim_s_per_wall_s": sim_s / wall,
           "controllers_ok": sum(c == 0 for c in codes), "exit_codes": sorted(set(codes)),
           "log_rows": sorted({len(lg) for lg in logs.values()}), "cpu": cpu_name(), "load_before": load0,
           "max_diff_to_vehicle_0": max(max_diff(lg, logs[BASE]) for lg in logs.values()) if BASE in logs else None,
           "alone": {}}
    for k in alone:
        i = BASE + k
        _, (code,) = fly(tmp / f"alone-{i}", [i], None, scen)
        solo = read_log(tmp / f"alone-{i}" / f"vehicle-{i}" / "log.csv")
        out["alone"][str(k)] = {"exit": code, "max_diff": max_diff(logs[i], solo) if i in logs and solo is not None
                                else None}
    print(json.dumps(out, indent=1))
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
