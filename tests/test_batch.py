"""The batch engine against the scalar one: the same flight inside a batch of 64 (the others
dispersed) follows the scalar trajectory, the live ``sim.simulate``, within 1e-9 m / 1e-9 rad;
every log column (commands, the law's internal states) agrees as closely."""
import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

from batch_check import GUST_S, GVAC_PRESETS, check_batch_equals_scalar, shortened
from flight_common.environment import DisturbanceParams
import gvac.common.config as config
from gvac.sim.batch import Flight, latency_steps, metric_names, simulate_batch
from sitl_plant.physics.batch import BatchVehicles, mix
from sitl_plant.physics.batch_env import plant_streams
from sitl_plant.physics.mixer import Mixer

HERE = os.path.dirname(os.path.abspath(__file__))


def libm_numpy_env() -> dict:
    """numpy's own SIMD exp, arctan2, tanh, … differ from libm's (which the scalar engine's
    math module calls) by an ulp now and then; with every dispatched CPU feature of this
    machine disabled, numpy runs its baseline loops, which call libm (checked below)."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    return {"NPY_DISABLE_CPU_FEATURES": " ".join(f for f in __cpu_dispatch__ if __cpu_features__.get(f))}


LIBM_CHECK = ("import math, numpy as np; x = np.linspace(-3, 3, 20001); "
              "ok = all(np.array_equal(f(x), np.array([g(v) for v in x.tolist()])) for f, g in "
              "((np.exp, math.exp), (np.tanh, math.tanh), (np.expm1, math.expm1), (np.sin, math.sin))); "
              "y = np.abs(x); ok &= np.array_equal(np.log1p(y), np.array([math.log1p(v) for v in y.tolist()])); "
              "ok &= np.array_equal(np.arctan2(x, 1.5), np.array([math.atan2(v, 1.5) for v in x.tolist()])); "
              "print('libm' if ok else 'simd')")


@pytest.mark.slow
def test_gust_every_gain_type_in_a_dispersed_batch_equals_the_scalar_engine(vehicle):
    res, record = check_batch_equals_scalar(vehicle, shortened(config.load("scenario", "gust"), GUST_S), GVAC_PRESETS)
    assert sorted(res.metrics) == sorted(metric_names())
    assert not res.metrics["diverged"][record].any()      # every nominal flight flies the gusts


@pytest.mark.slow
def test_feedforward_and_every_vehicle_cut_mode_equal_the_scalar_engine(vehicle, tmp_path, monkeypatch):
    """Issue 12's law: rigid-body feed-forward (tuned-ff) and the three answers to a command
    the mixer cut (freeze, the default, is in the tests above); the numpy RK4 step here."""
    monkeypatch.setenv("GVAC_BATCH_JIT", "0")
    names = ["tuned-ff", "tuned-rates"]      # tuned-rates: its rate setpoints are in the log
    for mode in ("compensate", "ignore"):
        f = tmp_path / f"cut-{mode}.yaml"
        f.write_text(f"extends: tuned\ndefaults: {{vehicle_cut: {mode}}}\n")
        names.append(str(f))
    scen = dataclasses.replace(config.load("scenario", "gust"), duration_s=13.0)
    res, record = check_batch_equals_scalar(vehicle, scen, tuple(names))
    assert not res.metrics["diverged"][record].any()
    assert res.metrics["saturated_fraction"][record].max() > 0.0     # the cut had something to do


@pytest.mark.slow
def test_paper_scenario_and_the_article_law_equal_the_scalar_engine_with_libm_numpy():
    """The article's law (δ → 0, no limits) chatters, and its loop amplifies any ulp: with
    numpy on libm's functions and the batch in exact mode, the logs are the scalar ones to
    the last bit, on the `paper` scenario's first 15 s (tuned and paper: three periods of the
    article's sines, the climb from the ground in the first) and on `gust` through its last gust (paper)."""
    env = {**os.environ, **libm_numpy_env()}
    r = subprocess.run([sys.executable, "-c", LIBM_CHECK], env=env, capture_output=True, text=True, timeout=60)
    assert r.stdout.strip() == "libm", r.stdout + r.stderr
    for args in (["paper:15", "tuned", "paper"], [f"gust:{GUST_S:g}", "paper"]):
        r = subprocess.run([sys.executable, os.path.join(HERE, "batch_check.py"), *args],
                           env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0 and "batch = scalar, bitwise" in r.stdout, r.stdout + r.stderr[-3000:]


@pytest.mark.slow
def test_pid_geometric_and_latency_in_a_dispersed_batch_equal_the_scalar_engine(vehicle):
    scen = dataclasses.replace(config.load("scenario", "gust"), duration_s=10.0)
    check_batch_equals_scalar(vehicle, scen, ("pid",), record_latency=0.008)
    check_batch_equals_scalar(vehicle, scen, ("geometric",))
    check_batch_equals_scalar(vehicle, scen, ("tuned",), record_latency=0.008)


def test_blocks_of_normals_are_the_successive_draws():
    """What the per-vehicle block draws rest on: one (B, k) draw = B draws of k."""
    a, b = np.random.default_rng(3), np.random.default_rng(3)
    blocks = a.standard_normal((50, 6))
    assert np.array_equal(blocks, np.stack([b.standard_normal(6) for _ in range(50)]))
    # and the streams are the scalar plant's: the same generators from the same seed
    from sitl_plant.physics.plant import Plant
    d, s = plant_streams([5])
    p = Plant(config.load("vehicle", "default"), seed=5)
    assert np.array_equal(d[0].standard_normal(4), p.disturbances.rng.standard_normal(4))
    assert np.array_equal(s[0].standard_normal(4), p.sensors.rng.standard_normal(4))


def test_batch_mixer_equals_the_scalar_mixer_in_every_saturation_case(vehicle):
    rng = np.random.default_rng(2)
    n = 400
    thrust = rng.uniform(-5.0, 40.0, n)
    tq = rng.uniform(-1.5, 1.5, (3, n)) * np.array([[1.0], [1.0], [0.1]])
    out, sat = mix(BatchVehicles([vehicle] * n), thrust, tq[0], tq[1], tq[2])
    m = Mixer(vehicle)
    for i in range(n):
        r = m.mix(float(thrust[i]), tuple(float(x) for x in tq[:, i]))
        assert tuple(out[:, i]) == r.rotor_thrust_n and bool(sat[i]) == r.saturated
    assert 0.1 < sat.mean() < 0.9          # both branches were taken


def test_the_compiled_mixer_is_the_numpy_mixer_to_the_last_bit(vehicle):
    """Every saturation branch (roll/pitch span scaled, collective shifted, yaw cut), NaN and
    ±inf commands, on dispersed vehicles."""
    pytest.importorskip("numba")
    from sitl_plant.physics.batch import BatchPlant
    rng = np.random.default_rng(3)
    n = 4000
    vs = [dataclasses.replace(vehicle, motor_thrust_max_n=rng.uniform(6.0, 10.0), arm_length_m=rng.uniform(0.15, 0.4),
                              yaw_moment_coeff_m=rng.uniform(0.01, 0.02))
          for _ in range(n)]
    thrust = rng.uniform(-5.0, 40.0, n)
    tq = rng.uniform(-1.5, 1.5, (3, n)) * np.array([[1.0], [1.0], [0.1]])
    thrust[:5], tq[0, 5:10], tq[2, 10:15] = np.nan, np.inf, -np.inf
    jit, ref = BatchPlant(vs, jit=True), BatchPlant(vs, jit=False)
    out_j, sat_j = jit.mix_rotors(thrust, tq)
    with np.errstate(invalid="ignore"):            # inf·0 of the NaN and ±inf commands
        out_n, sat_n = ref.mix_rotors(thrust, tq)
    np.testing.assert_array_equal(out_j, out_n)
    np.testing.assert_array_equal(sat_j, sat_n)
    assert np.isnan(out_n[:, :5]).all() and 0.1 < sat_n.mean() < 0.9
    with np.errstate(invalid="ignore"):       # which branches were taken, from what was delivered
        w = ref.rotor_wrench(out_n)
    ok = np.isfinite(w).all(axis=0)
    roll_kept = np.isclose(w[1], tq[0], rtol=1e-9, atol=1e-12)
    assert (ok & ~roll_kept).any()                                       # span scaled
    assert (ok & roll_kept & ~np.isclose(w[3], tq[2], rtol=1e-9, atol=1e-12)).any()   # yaw cut alone
    assert (ok & roll_kept & ~np.isclose(w[0], thrust, rtol=1e-9, atol=1e-12)).any()  # collective moved
    with np.errstate(invalid="ignore"):
        np.testing.assert_array_equal(jit.mix(thrust, tq), ref.mix(thrust, tq))


def test_latency_steps_follow_the_scalar_queue():
    assert [latency_steps(x, 0.001) for x in (0.0, 0.0004, 0.0006, 0.004, 0.01)] == [0, 0, 1, 4, 10]


def test_a_batch_refuses_flights_it_cannot_share(vehicle, tuned):
    scen = config.load("scenario", "gust")
    with pytest.raises(ValueError, match="same kinds of disturbance"):
        other = dataclasses.replace(scen, disturbances=(DisturbanceParams(kind="constant"),))
        simulate_batch([Flight(vehicle, tuned, scen), Flight(vehicle, tuned, other)])
    with pytest.raises(ValueError, match="share duration"):
        simulate_batch([Flight(vehicle, tuned, scen),
                        Flight(vehicle, tuned, dataclasses.replace(scen, duration_s=5.0))])


def test_the_compiled_rk4_step_is_the_numpy_step_to_the_last_bit(vehicle):
    pytest.importorskip("numba")
    from sitl_plant.physics.batch import BatchPlant
    scen = config.load("scenario", "gust")
    rng = np.random.default_rng(4)
    vs = [dataclasses.replace(vehicle, mass_kg=rng.uniform(1.5, 2.1), motor_time_constant_s=rng.uniform(0.01, 0.04),
                              drag_quadratic_ns2pm2=tuple(rng.uniform(0.0, 0.2, 3))) for _ in range(50)]
    plants = [BatchPlant(vs, disturbances=[scen.disturbances] * 50, noise=[scen.noise] * 50,
                         seeds=list(range(50)), jit=jit) for jit in (False, True)]
    cmds = np.random.default_rng(5).uniform(3.0, 8.0, (30, 4, 50))
    highest = 0.0
    for k in range(3000):                      # take-off, tumbling, landing again on the ground
        for p in plants:
            if k % 100 == 0:
                p.motor_cmd = cmds[k // 100]
            p.step()
        highest = min(highest, float(plants[0].x[2].min()))
    assert np.array_equal(plants[0].x, plants[1].x) and np.array_equal(plants[0].motors, plants[1].motors)
    assert np.array_equal(plants[0].landed, plants[1].landed)
    assert highest < -1.0 and plants[0].landed.any()     # they flew, and some came down


def test_the_compiled_fuzzy_norm_is_the_numpy_norm_to_a_few_ulps():
    """``BatchFuzzy.norm2`` compiled (libm's exp) against numpy's, on rules of different
    counts (padded with +inf), widths, states far off every centre and NaN."""
    pytest.importorskip("numba")
    from gvac.law.batch_gains import BatchFuzzy
    from gvac.law.params import FuzzyParams
    rng = np.random.default_rng(6)
    n = 3000
    grid = [[FuzzyParams(centers=tuple(np.sort(rng.uniform(-2, 2, rng.integers(1, 7)))), width=rng.uniform(0.2, 2.0))
             for _ in range(n)] for _ in range(4)]
    x1, x2 = rng.normal(0.0, 1.0, (4, n)) * 3.0, rng.normal(0.0, 1.0, (4, n))
    x1[0, :3], x2[1, 3:6], x1[2, 6:9] = np.nan, 1e6, -1e200
    a = BatchFuzzy(grid, jit=True).norm2(x1, x2)
    b = BatchFuzzy(grid, jit=False).norm2(x1, x2)
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    ok = ~np.isnan(b)
    assert np.isnan(b[0, :3]).all() and ok.sum() > 0.99 * b.size
    np.testing.assert_allclose(a[ok], b[ok], rtol=2e-15, atol=0.0)     # exp: an ulp, then Σ and ÷
    assert ((b[ok] >= 1.0 / 6.0 - 1e-12) & (b[ok] <= 1.0)).all()     # Σs²/(Σs)² of ≤ 6 rules


def test_the_compiled_step_integration_is_the_numpy_one_to_the_last_bit(vehicle):
    """``BatchGvac`` with its integration compiled (``batch_jit.advance_kernel``) against the
    numpy one, the fuzzy norm numpy in both: dispersed gains, filters, limits and
    compensation, states far off, cuts by the vehicle (freeze and compensate); every state
    after every step equal, bit for bit."""
    pytest.importorskip("numba")
    from gvac.law.batch import BatchGvac
    from gvac.law.params import vehicle_model
    from gvac.common.scenario import reference_at
    rng = np.random.default_rng(8)
    n = 300
    base = [config.load("controller", c) for c in ("tuned", "tuned-ff", "static", "gvac-IV")]
    params = []
    for i in range(n):
        p = base[i % 4]
        ch = {f: dataclasses.replace(getattr(p, f), omega_n=float(rng.choice([60.0, 100.0, 150.0])),
                                     l1=rng.uniform(0.2, 3.0), alpha_limit=rng.uniform(0.5, 4.0),
                                     theta_max=rng.uniform(0.01, 1.0), saturation_compensation=bool(i % 3))
              for f in ("altitude", "roll", "pitch", "yaw")}
        params.append(dataclasses.replace(p, **ch))
    models = [vehicle_model(vehicle)] * n
    laws = [BatchGvac(params, models, jit=True), BatchGvac(params, models, jit=False)]
    laws[0].fuzzy.jit = False
    ref = config.load("scenario", "paper").reference
    for k in range(60):
        t = 0.004 * k
        p = rng.normal(0.0, 0.3, (3, n))
        v, w = rng.normal(0.0, 0.5, (3, n)), rng.normal(0.0, 2.0, (3, n))
        q = rng.normal(0.0, 0.3, (4, n))
        q[0] += 1.0
        q /= np.linalg.norm(q, axis=0)
        delivered = None
        if k % 2:
            delivered = laws[1]._held[1] * rng.choice([1.0, 0.5], (4, n), p=[0.7, 0.3])
        outs = [law.update(t, p, v, q, w, reference_at(ref, t), delivered=delivered) for law in laws]
        for name in ("q1", "q2", "zeta1", "zeta2", "theta_hat", "eps_hat"):
            np.testing.assert_array_equal(getattr(laws[0], name), getattr(laws[1], name), err_msg=f"{name}, step {k}")
        np.testing.assert_array_equal(outs[0][0].torque_frd_nm, outs[1][0].torque_frd_nm)
    assert (laws[1].theta_hat == laws[1].theta_max).any() and outs[1][1].cut.any()    # limits and cuts were hit


def test_serial_kernels_give_the_parallel_kernels_numbers(vehicle, tuned):
    """Inside ``serial_kernels()`` (a campaign's Dask task) every compiled kernel runs its
    serial version: a dispersed gust batch gives the same figures to the last bit."""
    pytest.importorskip("numba")
    from flight_common.kernels import kernels_serial, serial_kernels
    gust = config.load("scenario", "gust")
    early = dataclasses.replace(gust.disturbances[0], start_s=1.0)
    scen = dataclasses.replace(gust, duration_s=2.5, disturbances=(early, gust.disturbances[-1]))
    rng = np.random.default_rng(12)
    flights = [Flight(dataclasses.replace(vehicle, mass_kg=rng.uniform(1.6, 2.0)), tuned,
                      dataclasses.replace(scen, seed=i)) for i in range(40)]
    par = simulate_batch(flights)
    with serial_kernels():
        assert kernels_serial()
        ser = simulate_batch(flights)
    assert not kernels_serial()
    from sitl_plant.physics.batch_jit import rk4_kernel
    assert rk4_kernel.serial.signatures and rk4_kernel.parallel.signatures      # both ran
    assert par.metrics["peak_disturbed_z"].min() > 0.0
    for k, v in par.metrics.items():
        np.testing.assert_array_equal(ser.metrics[k], v, err_msg=k)
