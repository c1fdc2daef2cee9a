"""Issue 9: the offboard process against a lying autopilot (NaN and absurd telemetry, time
going backwards, another system id): whatever it hears, every setpoint it emits is finite
and within what the autopilot accepts."""
import json
import math
import random
import socket
import subprocess
import sys
import threading
import time

import pytest

from mavlink_bridge.link import codec, mavlink2 as m
from sitl_helpers import ROOT, free_port

OFFBOARD_ARMED = (6 << 16)


class LyingAutopilot(threading.Thread):
    """Answers every command ACCEPTED, reports OFFBOARD and armed once asked, and streams a
    hovering vehicle's telemetry at 250 Hz, every other sample a lie (seeded)."""

    def __init__(self, port: int, seed: int):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.002)
        self.dst = ("127.0.0.1", port)
        self.mav, self.liar = codec(1, 1), codec(7, 1)
        self.rng = random.Random(seed)
        self.armed = self.offboard = False
        self.setpoints: list = []
        self.lies = 0
        self.running = True
        self.start()

    def lie(self, t_ms: int) -> list:
        rng, mav = self.rng, self.mav
        bad = rng.choice((math.nan, math.inf, -math.inf, 1e30, -1e30, 0.0))
        k = rng.randrange(7)
        q = [1.0, 0.0, 0.0, 0.0]
        pos = [0.0, 0.0, -1.0, 0.0, 0.0, 0.0]
        stamp = t_ms
        if k == 0:
            q[rng.randrange(4)] = bad
        elif k == 1:
            pos[rng.randrange(6)] = bad
        elif k == 2:
            q = [0.0, 0.0, 0.0, 0.0]                      # no rotation at all
        elif k == 3:
            stamp = max(0, t_ms - rng.randint(1, 5000))    # time going backwards
        elif k == 4:                                       # time leaping ahead, far or not
            stamp = t_ms + rng.choice((rng.randint(150, 900), rng.randint(10_000, 10**9)))
        elif k == 5:
            mav = self.liar                                # another system
        else:
            q = [rng.uniform(-5, 5) for _ in range(4)]     # not a unit quaternion
        w = [bad if rng.random() < 0.3 else rng.uniform(-50, 50) for _ in range(3)]
        return [(mav, mav.local_position_ned_encode(stamp, *pos)),
                (mav, mav.attitude_quaternion_encode(stamp, *q, *w, [0] * 4))]

    def run(self):
        t0 = time.monotonic()
        next_sample = t0
        last_hb = 0.0
        while self.running:
            now = time.monotonic()
            if now - last_hb > 0.5:
                base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
                self.send([(self.mav, self.mav.heartbeat_encode(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, base,
                                                                OFFBOARD_ARMED if self.offboard else 0, 4))])
                last_hb = now
            if now >= next_sample:
                t_ms = int((now - t0) * 1000) + 1000
                if self.rng.random() < 0.5:
                    msgs = self.lie(t_ms)
                    self.lies += 1
                else:
                    msgs = [self.mav.local_position_ned_encode(t_ms, 0, 0, -1.0 + self.rng.uniform(-0.01, 0.01), 0, 0, 0),
                            self.mav.attitude_quaternion_encode(t_ms, 1, 0, 0, 0, *(self.rng.uniform(-0.1, 0.1) for _ in range(3)), [0] * 4)]
                    msgs = [(self.mav, x) for x in msgs]
                self.send(msgs)
                next_sample += 0.004
            try:
                data, _ = self.sock.recvfrom(4096)
            except socket.timeout:
                continue
            for msg in self.mav.parse_buffer(data) or []:
                kind = msg.get_type()
                if kind == "COMMAND_LONG":
                    if msg.command == m.MAV_CMD_DO_SET_MODE:
                        self.offboard = True
                    elif msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM:
                        self.armed = msg.param1 == 1.0
                    elif msg.command == m.MAV_CMD_NAV_LAND:
                        self.armed = False                 # "landed" at once
                    self.send([(self.mav, self.mav.command_ack_encode(msg.command, 0, 0, 0, 0, 0))])
                    last_hb = 0.0
                elif kind in ("SET_ACTUATOR_CONTROL_TARGET", "SET_ATTITUDE_TARGET"):
                    self.setpoints.append(msg)

    def send(self, msgs):
        """(codec, message) pairs, packed by their own codec (the liar's is another system)."""
        self.sock.sendto(b"".join(x.pack(mav) for mav, x in msgs), self.dst)

    def stop(self):
        self.running = False
        self.join(timeout=1)
        self.sock.close()


def accepted(sp) -> bool:
    if sp.get_type() == "SET_ACTUATOR_CONTROL_TARGET":
        c = list(sp.controls)[:4]
        return all(math.isfinite(v) for v in c) and all(abs(v) <= 1.0 for v in c[:3]) and 0.0 <= c[3] <= 1.0
    v = (sp.body_roll_rate, sp.body_pitch_rate, sp.body_yaw_rate, sp.thrust)
    return all(math.isfinite(x) for x in v) and all(abs(x) <= 20.0 for x in v[:3]) and 0.0 <= v[3] <= 1.0


@pytest.mark.slow
@pytest.mark.parametrize("output", ["torque", "rates"])
def test_a_lying_autopilot_gets_only_finite_in_range_setpoints(tmp_path, output):
    port = free_port()
    scen = tmp_path / "s.yaml"
    scen.write_text("extends: hover\nduration_s: 4.0\nsettle_after_s: 1.0\n")
    ap = LyingAutopilot(port, seed=5)
    r = subprocess.run([sys.executable, "-m", "gvac", "offboard", "--connect", f"udpin:127.0.0.1:{port}",
                        "--output", output, "--scenario", str(scen), "--out", str(tmp_path / "o")],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    ap.stop()
    print(f"{output}: {len(ap.setpoints)} setpoints, {ap.lies} lying samples; exit {r.returncode}")
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 0, r.stdout + r.stderr           # flew the scenario and landed
    met = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert met["rx"]["wrong_source"] > 50 and met["rx"]["invalid_telemetry"] > 100
    assert len(ap.setpoints) > 200 and ap.lies > 200
    bad = [sp for sp in ap.setpoints if not accepted(sp)]
    assert bad == []
