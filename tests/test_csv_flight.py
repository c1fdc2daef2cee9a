"""A ``csv`` trajectory flown over lockstep UDP (``gvac fly``, a scenario whose reference is
``{kind: csv, file: …}``): the error is computed here from the .tlog's LOCAL_POSITION_NED
against this test's own evaluation of the file (a scipy quintic spline of its rows, clamped at
rest at both ends as docs/paths.md says the file is read), not from the project's metrics; and
it is within 10 % + 2 mm of the in-process flight's, whose RMSE is computed here the same way
from its log's true position."""
from __future__ import annotations

import math
import re

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

import gvac.common.config as config
from gvac.common.metrics import LOG_COLUMNS
from gvac.sim.flight import simulate
from sitl_helpers import gvac

DURATION_S, SETTLE_S = 9.0, 4.0


def _write(tmp_path):
    """A loop out and back: at (0, 0, −1.5) until 3 s (the take-off), then 5 s of a curve
    through north, east and down, at rest at both ends (rows every 0.2 s)."""
    ts = np.round(np.arange(0.0, 8.5001, 0.2), 10)
    tau = np.clip((ts - 3.0) / 5.0, 0.0, 1.0)
    s = np.sin(np.pi * tau)
    rows = np.column_stack([ts, 1.2 * s ** 2, 0.6 * np.sin(2 * np.pi * tau) * s, -1.5 - 0.3 * s ** 2])
    csv = tmp_path / "loop.csv"
    csv.write_text("# frame: local NED, origin at the take-off point\nt_s,north_m,east_m,down_m\n"
                   + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows))
    scen = tmp_path / "loop.yaml"
    scen.write_text(f"extends: hover\nduration_s: {DURATION_S}\nsettle_after_s: {SETTLE_S}\n"
                    "reference: {kind: csv, file: loop.csv}\n")
    return rows, scen


def _spline(rows):
    """Each column a quintic spline of time, velocity and acceleration 0 at both ends; before
    the first and after the last row the end point."""
    zero2 = [(1, np.zeros(3)), (2, np.zeros(3))]
    sp = make_interp_spline(rows[:, 0], rows[:, 1:4], k=5, bc_type=(zero2, zero2))
    t0, t1 = rows[0, 0], rows[-1, 0]
    return lambda t: sp(np.clip(t, t0, t1))


def _rmse(t, p, want):
    keep = t >= SETTLE_S
    e = p[keep] - want(t[keep])
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1))))


def _tlog_track(tlog):
    from mavlink_bridge.link import mavutil
    log = mavutil.mavlink_connection(str(tlog))
    t, p = [], []
    while (m := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        if m.get_srcSystem() == 1:
            t.append(m.time_boot_ms / 1000.0)
            p.append((m.x, m.y, m.z))
    return np.array(t), np.array(p)


@pytest.mark.slow
def test_a_csv_path_flown_over_lockstep_udp_matches_the_file_and_the_in_process_flight(tmp_path, vehicle, tuned):
    rows, scen = _write(tmp_path)
    want = _spline(rows)
    r = gvac("fly", "--scenario", str(scen), "--lockstep", "--out", str(tmp_path / "o"), timeout=240)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    t_start = float(re.search(r"flying the scenario from t=([0-9.]+) s", r.stdout).group(1))
    t, p = _tlog_track(tmp_path / "o" / "flight.tlog")
    t = t - t_start
    during = (t >= 0.0) & (t <= DURATION_S)
    udp = _rmse(t[during], p[during], want)

    log = simulate(vehicle, tuned, config.load("scenario", str(scen))).log
    col = {n: i for i, n in enumerate(LOG_COLUMNS)}
    here = _rmse(log[:, col["t"]], log[:, [col["north_m"], col["east_m"], col["down_m"]]], want)
    print(f"3-D RMSE over t >= {SETTLE_S:g} s: lockstep UDP {udp * 1e3:.3f} mm, in process {here * 1e3:.3f} mm")
    assert udp == pytest.approx(here, abs=0.1 * here + 0.002)
    # and the path was flown, not held: the vehicle went where the file goes
    assert np.max(p[during][:, 0]) > 1.1 and udp < 0.01
    assert math.isfinite(udp) and len(t[during]) > 0.9 * 250 * DURATION_S
