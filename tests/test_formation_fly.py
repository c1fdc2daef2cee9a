"""``gvac fly --formation`` over real processes and UDP: one ``gvac sitl --vehicles 3``, three
``gvac offboard``, the relay. In lockstep: each follower within 5 cm RMSE of leader + offset
after the leader settles, the minimum separation above the formation's, and each follower
holding once the leader lands (said in its log). A leader whose controller is SIGKILLed
mid-flight: the followers hold, say so, and do not fall. Each flight's wall time is 30–60 s
on this 2-core machine (slow)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sitl_helpers import ROOT

from gvac.common.metrics import LOG_COLUMNS

LEADER = "extends: figure8\nduration_s: 14.0\nsettle_after_s: 8.0\n"
FORMATION = ("leader: {scenario: lead.yaml}\nmin_separation_m: 1.0\nleader_timeout_s: 0.5\nfollowers:\n"
             "  - {offset_m: [-1.5, 1.5, 0.0], frame: leader}\n  - {offset_m: [0.0, 3.5, -0.5], frame: world}\n")
# the leader killed: its controller's last setpoint flown for PX4's 1 s and then its failsafe
# carry it a few metres (once into a follower 3.5 m away, both fell): the followers kept farther
FORMATION_WIDE = ("leader: {scenario: lead.yaml}\nmin_separation_m: 1.0\nleader_timeout_s: 0.5\nfollowers:\n"
                  "  - {offset_m: [-3.0, 3.0, 0.0], frame: leader}\n  - {offset_m: [0.0, 6.0, -0.5], frame: world}\n")
COL = {n: i for i, n in enumerate(LOG_COLUMNS)}


def _files(tmp_path, formation=FORMATION) -> Path:
    (tmp_path / "lead.yaml").write_text(LEADER)
    path = tmp_path / "form.yaml"
    path.write_text(formation)
    return path


def _fly(tmp_path, *extra, formation=FORMATION):
    return subprocess.Popen([sys.executable, "-m", "gvac", "fly", "--formation", str(_files(tmp_path, formation)),
                             "--out", str(tmp_path / "out"), *extra], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


@pytest.mark.slow
def test_a_formation_in_lockstep_keeps_its_offsets(tmp_path):
    proc = _fly(tmp_path, "--lockstep", "--vehicles", "3")
    out, _ = proc.communicate(timeout=240)
    assert proc.returncode == 0, out[-4000:]
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    for sid, f in m["followers"].items():
        assert f["samples"] > 1000 and f["rmse_m"] < 0.05, (sid, f)
        assert f["holds"] >= 1, (sid, f)                          # the leader landed: each held, and said so
        log = (tmp_path / "out" / f"vehicle-{int(sid) - 1}" / "offboard.log").read_text()
        assert "holding the position" in log
    world = m["world"]
    assert world["collisions"] == [] and world["min_separation_m"] > 1.0, world
    assert all(v["late_or_missing_setpoints"] == 0 for v in m["setpoints_late_or_missing"].values())
    assert m["relay"]["setpoints"] > 1000 and m["leader"]["position_error_after_settling"]["rmse_m"] < 0.05
    print(out[-1500:])


def _pid_of(marker: str) -> int | None:
    """The process whose command line holds ``marker`` (this test's own output folder)."""
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"offboard" in cmd and marker.encode() in cmd:
            return int(d.name)
    return None


@pytest.mark.slow
def test_a_leader_killed_mid_flight_leaves_the_followers_holding_in_the_air(tmp_path):
    proc = _fly(tmp_path, "--lockstep", formation=FORMATION_WIDE)
    lines = []
    try:
        for line in proc.stdout:                      # until the relay forwards, then 3 s (wall) more: the formation flying
            lines.append(line)
            if "flying: forwarded" in line:
                break
        time.sleep(3.0)
        pid = _pid_of(str(tmp_path / "out" / "vehicle-0"))
        assert pid is not None
        os.kill(pid, signal.SIGKILL)
        rest, _ = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
    out = "".join(lines) + rest
    assert proc.returncode != 0, out[-3000:]           # a controller failed: said in the exit status
    assert "not flying its path" in out and "Traceback" not in out
    for k in (1, 2):
        text = (tmp_path / "out" / f"vehicle-{k}" / "offboard.log").read_text()
        assert "holding the position" in text, text[-2000:]
        t_hold = float(text.split("holding the position")[0].rsplit("at t=", 1)[1].split(" s")[0])
        log = np.loadtxt(tmp_path / "out" / f"vehicle-{k}" / "log.csv", delimiter=",", skiprows=1)
        start = float(text.split("flying the scenario from t=")[1].split(" s")[0])
        t = log[:, 0] + start
        z_hold = np.interp(t_hold, t, log[:, COL["down_m"]])
        after, rest = log[t > t_hold], log[t > t_hold + 5.0]
        assert len(rest) > 250 * 1.0, (len(rest), t_hold, t[-1])     # at least 1 s at rest after the braking, in the air
        # it does not fall: it comes to rest in the air. Derived bound on how far below the hold it
        # may stop: the relay cuts a leader beyond 0.6 m/s or 1.5 m/s² vertically (its envelope for
        # a flat path); the stale target extrapolates that for the 0.5 s timeout (0.49 m, 1.35 m/s);
        # the hold brakes 1.35 m/s at PX4's 3 m/s² and 4 m/s³ in about v²/2a + v·a/2j = 0.81 m:
        # 1.3 m, 1.5 taken; at rest, off the ground. A free fall would drop 4.9 m in 1 s.
        z, zr = after[:, COL["down_m"]], rest[:, COL["down_m"]]
        assert z.max() < z_hold + 1.5 and zr.max() - zr.min() < 0.01 and zr.max() < -0.1, (z_hold, z.max(), zr)
        print(f"vehicle {k}: held from t={t_hold:.2f} s at down {z_hold:.3f} m; lowest after {z.max():.4f} m; "
              f"from +5 s on, {len(rest) / 250:.1f} s within [{zr.min():.4f}, {zr.max():.4f}] m")
    print(out[-1500:])
