"""Bench figures on analytic logs, and the quick bench end to end (issue 4 §3)."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gvac.apps.bench import CONTROLLERS, QUICK_SCENARIOS, channel_metrics
from gvac.apps.metrics import LOG_COLUMNS

COL = {n: i for i, n in enumerate(LOG_COLUMNS)}
ROOT = __import__("pathlib").Path(__file__).resolve().parent.parent


def synthetic_log(T=10.0, dt=1e-3):
    t = np.arange(0.0, T, dt)
    log = np.zeros((len(t), len(LOG_COLUMNS)))
    log[:, COL["t"]] = t
    log[:, COL["err_z"]] = 0.1 * np.exp(-t)                 # settles
    log[:, COL["cmd_thrust_n"]] = np.sin(2 * math.pi * t)   # 1 Hz
    log[:, COL["sat_z"]] = (t < 2.5).astype(float)
    return log


def test_channel_metrics_on_analytic_signals():
    log = synthetic_log()
    m = channel_metrics(log, "z", settle_after_s=5.0, ref_size=0.7, windows=[(3.0, 4.0)],
                        first_disturbance_s=None, duration_s=10.0)
    t = log[:, 0]
    assert m["settling_time_s"] == pytest.approx(math.log(0.1 / (0.02 * 0.7)), abs=2e-3)
    assert m["max_abs_after_settle"] == pytest.approx(0.1 * math.exp(-5.0), rel=1e-3)
    assert m["peak_disturbed"] == pytest.approx(0.1 * math.exp(-3.0), rel=1e-3)
    assert m["effort"] == pytest.approx(5.0, rel=1e-3)              # ∫ sin² over 10 s
    assert m["chatter"] == pytest.approx(4.0, rel=1e-3)             # 4 per period, 1 Hz
    assert m["saturated_fraction"] == pytest.approx(0.25, abs=1e-3)
    rmse = math.sqrt(np.mean((0.1 * np.exp(-t[t >= 5.0])) ** 2))
    assert m["rmse"] == pytest.approx(rmse, rel=1e-9)
    # a disturbance starting before the error settles: no settling time
    m = channel_metrics(log, "z", settle_after_s=5.0, ref_size=0.7, windows=[],
                        first_disturbance_s=1.0, duration_s=10.0)
    assert m["settling_time_s"] is None and m["peak_disturbed"] is None


@pytest.fixture(scope="module")
def quick_bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    r = subprocess.run([sys.executable, "-m", "gvac", "bench", "--quick", "--no-progress", "--out",
                        str(out)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    return out


def test_quick_bench_writes_the_documented_json(quick_bench):
    data = json.loads((quick_bench / "bench.json").read_text())
    assert set(data) >= {"results", "compute", "machine", "date"}
    assert len(data["results"]) == len(CONTROLLERS) * len(QUICK_SCENARIOS) * 4
    keys = {"controller", "scenario", "channel", "rmse", "max_abs_after_settle", "settling_time_s",
            "peak_disturbed", "effort", "chatter", "saturated_fraction"}
    for r in data["results"]:
        assert keys <= set(r)
        assert r["rmse"] is not None and r["rmse"] >= 0.0
        assert (r["peak_disturbed"] is None) == (r["scenario"] != "steps")
    assert {c["controller"] for c in data["compute"]} == set(CONTROLLERS)
    for c in data["compute"]:
        assert 0.0 < c["step_us_p50"] <= c["step_us_p99"]
    for s in QUICK_SCENARIOS:
        assert (quick_bench / f"errors_{s}.png").read_bytes()[:4] == b"\x89PNG"


def test_quick_bench_report_states_the_targets_with_numbers(quick_bench):
    md = (quick_bench / "BENCH.md").read_text()
    assert "## Findings" in md
    for phrase in ("Target RMSE ≤ 0.5 × PID", "Target peak |e| during gusts ≤ 0.8 × `static`",
                   "Target control step ≤ 50 µs", "The article's claim", "Where GVAC loses"):
        assert phrase in md
    assert "**met**" in md or "**missed**" in md
