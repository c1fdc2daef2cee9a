"""Batch = scalar, the check itself: flights of a dispersed batch of 64 against the live
scalar engine (``sim.simulate``). Imported by test_batch.py; also run as a script there,
in a process whose numpy takes libm's transcendental functions:

    NPY_DISABLE_CPU_FEATURES="<every dispatched feature>" python tests/batch_check.py SCENARIO CTRL…
"""
import dataclasses
import sys

import numpy as np
import pytest

import gvac.common.config as config
from gvac.sim.batch import Flight, simulate_batch
from gvac.sim.bench import _metrics_from
from gvac.common.metrics import LOG_COLUMNS
from gvac.sim.flight import simulate

N = 64
TOL = 1e-9
STATE_COLS = [LOG_COLUMNS.index(f"state_{c}") for c in ("z", "roll", "pitch", "yaw")]
# every GVAC gain type (tuned is gvac-I) and the static baseline in one batch. Not `paper`:
# with δ → 0 and no limits its loop chatters and amplifies any ulp, and numpy's vectorized
# exp, arctan2, … differ from libm's by one now and then; test_batch.py checks it with a
# numpy that calls libm.
GVAC_PRESETS = ("tuned", "static", "gvac-II", "gvac-III", "gvac-IV", "gvac-V", "gvac-VI")


def dispersed(vehicle, scen, rng):
    """Another vehicle, other gusts, noise, seed and latency: the rest of the batch."""
    tv = dataclasses.replace(vehicle, mass_kg=vehicle.mass_kg * rng.uniform(0.8, 1.2),
                             inertia_kgm2=tuple(j * rng.uniform(0.8, 1.2) for j in vehicle.inertia_kgm2),
                             motor_time_constant_s=rng.uniform(0.01, 0.04),
                             motor_thrust_max_n=rng.uniform(7.0, 9.0))
    dist = tuple(dataclasses.replace(d, force_ned_n=tuple(f * rng.uniform(0.5, 1.5) for f in d.force_ned_n),
                                     start_s=d.start_s + rng.uniform(-1.0, 1.0)) for d in scen.disturbances)
    noise = dataclasses.replace(scen.noise, rate_radps=rng.uniform(0.0, 0.004))
    s = dataclasses.replace(scen, disturbances=dist, noise=noise, seed=int(rng.integers(1 << 40)),
                            latency_s=float(rng.integers(0, 3)) * 0.004)
    return tv, s


def check_batch_equals_scalar(vehicle, scen, ctrl_names, record_latency=0.0, exact=False):
    """Flights i·(N // k) are the nominal ones, one per controller; the rest dispersed.
    ``exact``: the batch in exact mode, and its log must be the scalar one to the last bit."""
    rng = np.random.default_rng(11)
    ctrls = [config.load("controller", c) for c in ctrl_names]
    nominal = dataclasses.replace(scen, latency_s=record_latency)
    stride = N // len(ctrls)
    flights, record = [], []
    for i in range(N):
        c = ctrls[(i // stride) % len(ctrls)]
        if i % stride == 0:
            flights.append(Flight(vehicle, c, nominal))
            record.append(i)
        else:
            tv, s = dispersed(vehicle, scen, rng)
            flights.append(Flight(vehicle, c, s, true_vehicle=tv))
    res = simulate_batch(flights, record=record, exact=exact)
    for i, name in zip(record, ctrl_names):
        ref = simulate(vehicle, flights[i].controller, nominal)
        log = res.logs[i]
        assert log.shape == ref.log.shape
        np.testing.assert_allclose(log[:, STATE_COLS], ref.log[:, STATE_COLS], rtol=0, atol=TOL,
                                   err_msg=f"{name}: trajectory")
        np.testing.assert_allclose(log, ref.log, rtol=1e-9, atol=1e-9, err_msg=f"{name}: log")
        if exact:
            assert np.array_equal(log, ref.log, equal_nan=True), f"{name}: not bitwise equal"
        # the per-flight figures equal bench's on the scalar log
        for row in _metrics_from(ref, name, "", nominal):
            ch = row["channel"]
            for key in ("rmse", "rmse_full", "max_abs_after_settle", "peak_disturbed", "saturated_fraction"):
                want = row[key]
                got = res.metrics[f"{key}_{ch}"][i]
                if want is None:
                    assert np.isnan(got)
                else:
                    assert got == pytest.approx(want, rel=1e-9, abs=1e-12), (name, key, ch)
    return res, record



def shortened(scen, seconds: float | None):
    """The scenario flown for ``seconds`` (None: whole), its events inside: an ulp that the
    loop amplified would show within a few seconds, not first after 20."""
    return scen if seconds is None else dataclasses.replace(scen, duration_s=seconds)


# the gust scenario's three gusts end at 13, 18 and 22.5 s: 23 s of flight meet all of them
GUST_S = 23.0


if __name__ == "__main__":
    # python tests/batch_check.py SCENARIO[:SECONDS] CTRL…
    v = config.load("vehicle", "default")
    name, _, secs = sys.argv[1].partition(":")
    scen = shortened(config.load("scenario", name), float(secs) if secs else None)
    check_batch_equals_scalar(v, scen, tuple(sys.argv[2:]), exact=True)
    print("batch = scalar, bitwise:", sys.argv[1], *sys.argv[2:])
