"""MAVSDK-Python's own examples as an acceptance suite: each against a fresh ``gvac sitl
--realtime`` on PX4 SITL's default ports (the examples connect to ``udpin://0.0.0.0:14540``);
prints each one's exit status, wall time and the lines of its output that say something
failed, then a table. Asserts nothing: the table is recorded in docs/px4.md.

    python bench/mavsdk_examples.py EXAMPLES_DIR [--python PY] [--only a,b] [--timeout S] [--json FILE]

The examples are not part of this repository: fetch MAVSDK-Python and pass its ``examples/``
(unmodified). They use the gRPC API of ``mavsdk<4`` (``from mavsdk import System``); the
native ``mavsdk`` 4.x the tests use refuses those imports, so run them with a Python that has
``mavsdk<4`` (``python -m venv /tmp/mavsdk3 && /tmp/mavsdk3/bin/pip install 'mavsdk<4'``,
then ``--python /tmp/mavsdk3/bin/python``).

An example that never ends by itself (goto.py loops "Staying connected" for ever) is stopped
with SIGINT at ``--timeout`` and reported as ``timeout`` (the traceback of that SIGINT is not
counted as a failure); what the vehicle did is printed beside each: the SITL's stats (mode,
armed, rejected messages) and, read off its ground-station link, where it ended (NED about
home), ORBIT_EXECUTION_STATUS messages seen and the STATUSTEXTs of severity WARNING or worse.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from mavlink_bridge.link import mavutil  # noqa: E402  (MAVLink 2 is chosen there)

EXAMPLES = ["takeoff_and_land", "telemetry_takeoff_and_land", "firmware_version", "all_params",
            "offboard_attitude", "offboard_position_ned", "offboard_velocity_ned", "offboard_velocity_body",
            "offboard_position_velocity_ned", "goto", "do_orbit", "geofence", "mission", "mission_raw",
            "failure_injection"]
FAILURE = re.compile(r"Traceback|Error|error:|failed|FAILED|denied|DENIED|Exception|rejected", re.I)


class GroundWatch(threading.Thread):
    """The SITL's ground-station link, read: the last LOCAL_POSITION_NED, ORBIT_EXECUTION_STATUS
    count, STATUSTEXTs of severity WARNING or worse."""

    def __init__(self):
        super().__init__(daemon=True)
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=245)
        self.port = self.conn.port.getsockname()[1]
        self.ned, self.orbit_msgs, self.warnings, self.stopping = None, 0, [], False
        self.start()

    def run(self):
        while not self.stopping:
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is None:
                continue
            kind = m.get_type()
            if kind == "LOCAL_POSITION_NED":
                self.ned = (round(m.x, 2), round(m.y, 2), round(m.z, 2))
            elif kind == "ORBIT_EXECUTION_STATUS":
                self.orbit_msgs += 1
            elif kind == "STATUSTEXT" and m.severity <= mavutil.mavlink.MAV_SEVERITY_WARNING:
                self.warnings.append(m.text)

    def close(self):
        self.stopping = True
        self.join(timeout=2.0)
        self.conn.close()


def start_sitl(tmp: Path, name: str, gcs_port: int):
    stats = tmp / f"{name}_sitl.json"
    log = open(tmp / f"{name}_sitl.log", "w")
    cmd = [sys.executable, "-m", "gvac", "sitl", "--realtime", "--no-realtime-priority", "--stats-out", str(stats),
           "--gcs", f"127.0.0.1:{gcs_port}"]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT), stats, log


def stop(proc, timeout: float = 10.0, group: bool = False) -> int:
    """SIGINT, then SIGKILL after ``timeout``; ``group``: to the process group it leads (an
    example's mavsdk_server, which mavsdk<4 starts as its child, goes with it)."""
    def signal_it(sig):
        if group:
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                pass
        elif proc.poll() is None:
            proc.send_signal(sig)
    if proc.poll() is None:
        signal_it(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            signal_it(signal.SIGKILL)
            proc.wait()
    if group:
        signal_it(signal.SIGKILL)                # what outlived its leader
    return proc.returncode


def wait_port_free(port: int = 14540, timeout_s: float = 15.0) -> None:
    """Until UDP ``port`` can be bound (the examples listen there)."""
    deadline = time.monotonic() + timeout_s
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("0.0.0.0", port))
                return
            except OSError:
                if time.monotonic() > deadline:
                    raise SystemExit(f"UDP {port} stays in use: another SITL client runs on this machine")
        time.sleep(0.2)


def run_one(py: str, path: Path, timeout_s: float, tmp: Path) -> dict:
    """One example against a SITL of its own: exit status, output's failure lines, SITL stats."""
    wait_port_free()
    ground = GroundWatch()
    sitl, stats_path, log = start_sitl(tmp, path.stem, ground.port)
    time.sleep(2.0)                       # the SITL binds and says hello first
    t0 = time.monotonic()
    ex = subprocess.Popen([py, str(path)], cwd=path.parent, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          text=True, start_new_session=True)
    try:
        out, _ = ex.communicate(timeout=timeout_s)
        status = ex.returncode
        stop(ex, group=True)
    except subprocess.TimeoutExpired:
        stop(ex, group=True)
        out, _ = ex.communicate()
        status = "timeout"
        if out.rstrip().endswith("KeyboardInterrupt"):       # our SIGINT's traceback: not its failure
            out = out[:out.find("Traceback (most recent call last):")]
    wall = time.monotonic() - t0
    stop(sitl)
    log.close()
    ground.close()
    stats = json.loads(stats_path.read_text()) if stats_path.exists() else {}
    fails = [ln for ln in out.splitlines() if FAILURE.search(ln) and "FutureWarning" not in ln]
    return {"example": path.stem, "status": status, "wall_s": round(wall, 1), "failures": fails[:8],
            "sitl": {k: stats.get(k) for k in ("sim_time_s", "armed", "flight_mode", "rejected")},
            "end_ned": ground.ned, "orbit_status_msgs": ground.orbit_msgs, "warnings": ground.warnings[:6],
            "tail": out.splitlines()[-6:]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("examples_dir", type=Path)
    ap.add_argument("--python", default=sys.executable, help="a Python with mavsdk<4 (the gRPC API)")
    ap.add_argument("--only", default="", help="comma-separated example names (default: the 15 of the list)")
    ap.add_argument("--timeout", type=float, default=150.0, help="seconds an example may run")
    ap.add_argument("--json", type=Path)
    a = ap.parse_args(argv)
    names = [n for n in a.only.split(",") if n] or EXAMPLES
    rows = []
    with tempfile.TemporaryDirectory() as td:
        for name in names:
            path = a.examples_dir / f"{name}.py"
            if not path.exists():
                print(f"{name}: no such file {path}", file=sys.stderr)
                continue
            row = run_one(a.python, path, a.timeout, Path(td))
            rows.append(row)
            print(json.dumps(row), flush=True)
    print(f"\n{'example':32s} {'status':>8s} {'wall s':>7s}  {'ends in':12s} {'at (NED m)':24s} failures")
    for r in rows:
        print(f"{r['example']:32s} {str(r['status']):>8s} {r['wall_s']:7.1f}  {str(r['sitl']['flight_mode']):12s} "
              f"{str(r['end_ned']):24s} {len(r['failures'])}  {r['failures'][0][:70] if r['failures'] else ''}")
    clean = sum(1 for r in rows if r["status"] == 0 and not r["failures"])
    print(f"{clean} of {len(rows)} exit 0 with no failure in their output")
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
