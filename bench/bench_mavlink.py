"""Benchmark of the MAVLink path (issue 3 §6): prints measured figures, asserts nothing.

    python bench/bench_mavlink.py [--quick]

1. Lockstep over UDP at 250 Hz control, article scenario (30 s), torque and rates outputs:
   real-time factor (best of 2).
2. Real time at 250 Hz and 1 kHz control (10 s flights): achieved loop rate, late or
   missing setpoints, latency from telemetry sample sent to setpoint received (p50/p99).
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def fly(out: Path, *args: str) -> dict:
    r = subprocess.run([sys.executable, "-m", "gvac", "fly", "--port", "0", "--out", str(out), *args],
                       cwd=ROOT, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"gvac fly {' '.join(args)} failed:\n{r.stdout}\n{r.stderr}")
    return json.loads((out / "metrics.json").read_text())


def main(quick: bool) -> None:
    tmp = Path(tempfile.mkdtemp(prefix="gvac_bench_"))
    reps = 1 if quick else 2
    for output in ("torque", "rates"):
        rtfs = [fly(tmp / f"ls_{output}_{i}", "--lockstep", "--output", output)["transport"]["real_time_factor"]
                for i in range(reps)]
        print(f"lockstep, 250 Hz control, {output:6s}: real-time factor {max(rtfs):.1f}× "
              f"(runs: {', '.join(f'{x:.1f}' for x in rtfs)})")
    ten = tmp / "ten.yaml"
    ten.write_text("duration_s: 10.0\nsettle_after_s: 5.0\n")
    for hz in (250, 1000):
        m = fly(tmp / f"rt_{hz}", "--realtime", "--scenario", str(ten), "--control-rate", str(hz))
        t = m["transport"]
        print(f"real time, {hz:4d} Hz control: {t['cycles'] / m['sim_time_s']:.1f} setpoints/s applied, "
              f"{t['late_or_missing_setpoints']} late or missing of {t['cycles']}, latency p50 "
              f"{t['latency_ms_p50']:.3f} ms, p99 {t['latency_ms_p99']:.3f} ms")


if __name__ == "__main__":
    main("--quick" in sys.argv)
