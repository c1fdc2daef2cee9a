"""Fault and ablation campaigns (issue 20): the fault dispersions draw what the file says into
the flights' faults, a bad one is refused naming file, key and value; the batch's per-fault
figures equal fault_metrics' on the same flights' logs; the statistics against their formulas;
a tiny faults campaign end to end, its report with the fault and ablation tables."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

import gvac.common.config as config
from flight_common.environment import FaultParams
from gvac.apps import cli
from gvac.campaign.fault_figures import FaultFigures
from gvac.campaign.fault_spec import FAULT_DISPERSIONS
from gvac.campaign.report import write_report
from gvac.campaign.run import run_campaign, run_chunk
from gvac.campaign.spec import chunk_flights, draw_values, load_campaign
from gvac.campaign.stats import (Z95, bootstrap_median_ci, paired_differences, quantiles,
                                 wilson_interval)
from gvac.common.fault_metrics import fault_metrics
from gvac.common.metrics import LOG_COLUMNS
from gvac.sim.batch import Flight, simulate_batch

CH = ("z", "roll", "pitch", "yaw")
HOVER = """extends: hover
duration_s: {dur}
settle_after_s: 1.0
faults:
{faults}"""
LOE = "  - {kind: rotor_loe, start_s: 2.0, motor: 1, effectiveness: 0.65}\n"
PAYLOAD = "  - {kind: payload, start_s: 2.0, duration_s: 0.4, mass_scale: 1.3}\n"
BATTERY = ("  - {kind: battery, start_s: 0.0, cells: 4, capacity_ah: 0.3, internal_resistance_ohm: 0.05, "
           "state_of_charge: 1.0}\n")
CAMPAIGN = """seed: 3
draws: {draws}
chunk_size: {draws}
scenario: [{scenarios}]
controllers: [tuned, no-adaptation]
ablation: {{base: tuned, variants: [no-adaptation]}}
dispersions:
  mass_scale: {{dist: normal, mean: 1.0, std: 0.05, low: 0.9, high: 1.1}}
{extra}"""
FAULTS = """  fault_motor: {dist: integers, low: 1, high: 4}
  fault_effectiveness: {dist: uniform, low: 0.5, high: 1.0}
  fault_start_s: {dist: uniform, low: 1.5, high: 2.5}
  payload_mass_scale: {dist: uniform, low: 0.6, high: 1.4}
  battery_state_of_charge: {dist: uniform, low: 0.3, high: 1.0}
"""


def write(tmp, name="c.yaml", draws=4, extra=FAULTS, dur=4.0):
    names = []
    for scen, faults in (("loe", LOE), ("payload", PAYLOAD), ("battery", BATTERY)):
        (tmp / f"{scen}.yaml").write_text(HOVER.format(dur=dur, faults=faults))
        names.append(str(tmp / f"{scen}.yaml"))
    path = tmp / name
    path.write_text(CAMPAIGN.format(draws=draws, scenarios=", ".join(names), extra=extra))
    return path


def test_the_fault_dispersions_draw_in_range_reproducibly_into_the_flights(tmp_path):
    camp = load_campaign(write(tmp_path, draws=200))
    vals = [draw_values(camp, i) for i in range(200)]
    again = load_campaign(tmp_path / "c.yaml")
    assert vals == [draw_values(again, i) for i in range(200)]
    motors = [v["fault_motor"] for v in vals]
    assert set(motors) == {1, 2, 3, 4} and all(isinstance(m, int) for m in motors)
    for name, lo, hi in (("fault_effectiveness", 0.5, 1.0), ("fault_start_s", 1.5, 2.5),
                         ("payload_mass_scale", 0.6, 1.4), ("battery_state_of_charge", 0.3, 1.0)):
        x = np.array([v[name] for v in vals])
        assert lo <= x.min() and x.max() <= hi
        assert x.max() - x.min() > 0.8 * (hi - lo)            # uniform: 200 draws spread over it
        assert abs(x.mean() - (lo + hi) / 2) < 0.1 * (hi - lo)  # 5 σ of a uniform's mean over 200
    # the plant's dispersions keep their streams: the same values as without any fault dispersion
    plain = load_campaign(write(tmp_path, "p.yaml", draws=200, extra=""))
    assert [draw_values(plain, i)["mass_scale"] for i in range(200)] == [v["mass_scale"] for v in vals]
    names = list(camp.scenarios)
    loe, _ = chunk_flights(camp, "tuned", 0, 5, names[0])
    pay, _ = chunk_flights(camp, "tuned", 0, 5, names[1])
    bat, rows = chunk_flights(camp, "tuned", 0, 5, names[2])
    for i in range(5):
        (f,), (p,), (b,) = loe[i].scenario.faults, pay[i].scenario.faults, bat[i].scenario.faults
        v = vals[i]
        assert (f.motor, f.effectiveness, f.start_s) == (v["fault_motor"], v["fault_effectiveness"], v["fault_start_s"])
        assert (p.mass_scale, p.start_s, p.duration_s) == (v["payload_mass_scale"], v["fault_start_s"], 0.4)
        assert (b.state_of_charge, b.start_s) == (v["battery_state_of_charge"], 0.0)   # from take-off
        assert rows[i]["scenario"] == names[2] and rows[i]["fault_motor"] == v["fault_motor"]


@pytest.mark.parametrize("line, key, shown", [
    ("fault_effectiveness: {dist: uniform, low: 0.5, high: 1.2}", "dispersions.fault_effectiveness.high", "1.2"),
    ("fault_motor: {dist: integers, low: 0, high: 4}", "dispersions.fault_motor.low", "0"),
    ("fault_motor: {dist: uniform, low: 1, high: 4}", "dispersions.fault_motor.dist", "uniform"),
    ("fault_start_s: {dist: uniform, low: 1.0, high: 4.0}", "dispersions.fault_start_s.high", "4.0"),
    ("payload_mass_scale: {dist: choice, values: [1.2, 0.05]}", "dispersions.payload_mass_scale.values", "0.05"),
    ("battery_state_of_charge: {dist: normal, mean: 0.5, std: 0.1, low: 0, high: 1}",
     "dispersions.battery_state_of_charge.dist", "normal"),
])
def test_a_bad_fault_dispersion_is_refused_naming_file_key_and_value(tmp_path, capsys, line, key, shown):
    path = write(tmp_path, extra="  " + line + "\n")
    assert cli.main(["campaign", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and key in err and shown in err
    assert not (tmp_path / "o").exists()                      # nothing written


def _short(faults, dur=5.0):
    return dataclasses.replace(config.load("scenario", "hover"), duration_s=dur, settle_after_s=1.0,
                               faults=tuple(faults))


@pytest.mark.slow
def test_the_batch_fault_figures_are_fault_metrics_of_the_same_flights_logs(vehicle):
    a = _short([FaultParams(kind="payload", start_s=2.5, duration_s=1.0, mass_scale=1.4),
                FaultParams(kind="rotor_loe", start_s=3.0, motor=2, effectiveness=0.6)])
    b = _short([FaultParams(kind="payload", start_s=1.5, duration_s=2.0, mass_scale=0.7),
                FaultParams(kind="rotor_loe", start_s=4.0, motor=3, effectiveness=0.5)])
    flights = [Flight(vehicle, config.load("controller", c), s)
               for c, s in (("tuned", a), ("no-adaptation", b), ("tuned", b))]
    figs = FaultFigures(flights, 1.0)
    res = simulate_batch(flights, record=[0, 1, 2], observe=figs.observe)
    cols, col = figs.columns(), {n: i for i, n in enumerate(LOG_COLUMNS)}
    seen = set()
    for i, f in enumerate(flights):
        events = fault_metrics(res.logs[i], col, f.scenario.faults, 1.0)
        assert [e["kind"] for e in events] == sorted({"payload", "payload_end", "rotor_loe"},
                                                     key=lambda k: cols[f"fault:{k}:t_s"][i])
        for e in events:
            assert cols[f"fault:{e['kind']}:t_s"][i] == e["t_s"]
            for ch in CH:
                rec = e["recovery_s"][ch]
                assert cols[f"fault:{e['kind']}:peak_{ch}"][i] == e["peak_abs_after"][ch]
                assert cols[f"fault:{e['kind']}:band_{ch}"][i] == e["band_before"][ch]
                assert cols[f"fault:{e['kind']}:recovery_{ch}"][i] == (math.inf if rec is None else rec)
                seen.add("none" if rec is None else "zero" if rec == 0 else "finite")
    assert {"none", "zero"} <= seen


def test_the_fault_figures_recovery_is_fault_metrics_on_a_known_signal():
    """A 1 mm band, then at 4 s a bump 20 mm·exp(−(t − 4)/0.2 s) in z: back within 2 mm once
    20·exp(−τ/0.2) ≤ 2, τ = 0.2·ln 10 = 0.4605 s, to the next 4 ms sample."""
    faults = (FaultParams(kind="payload", start_s=4.0, duration_s=2.0, mass_scale=1.2),)
    scen = _short(faults, dur=8.0)
    figs = FaultFigures([Flight(None, None, scen)] * 2, settle_after_s=1.0)
    t = np.arange(2000) * 0.004
    bump = np.where(t >= 4.0, 0.02 * np.exp(-(t - 4.0) / 0.2), 0.0)
    e = np.zeros((2000, 8, 2))
    e[:, 0, 0] = np.where(t < 4.0, 0.001, bump)
    e[:, 1, 1] = np.where((t >= 6.0) & (t < 6.5), 0.1, 0.0005) + np.where(t >= 7.99, 0.1, 0.0)
    for k in range(2000):
        figs.observe(t[k], e[k])
    cols = figs.columns()
    tau = 0.2 * math.log(10.0)
    assert cols["fault:payload:recovery_z"][0] == pytest.approx(tau, abs=0.004 + 1e-9)
    assert cols["fault:payload:peak_z"][0] == pytest.approx(0.02, abs=1e-3)
    names = ["t", "err_z", "err_roll", "err_pitch", "err_yaw"]
    col = {n: i for i, n in enumerate(names)}
    for i in range(2):
        log = np.column_stack([t, e[:, 0:4, i]])
        for ev in fault_metrics(log, col, faults, 1.0):
            for ch in CH:
                rec = ev["recovery_s"][ch]
                assert cols[f"fault:{ev['kind']}:recovery_{ch}"][i] == (math.inf if rec is None else rec)
                assert cols[f"fault:{ev['kind']}:peak_{ch}"][i] == ev["peak_abs_after"][ch]
                assert cols[f"fault:{ev['kind']}:band_{ch}"][i] == ev["band_before"][ch]
    assert cols["fault:payload_end:recovery_roll"][1] == math.inf    # outside at the end: never
    assert cols["fault:payload_end:recovery_roll"][0] == 0.0         # never left the band
    assert cols["fault:payload_end:recovery_roll"][1] != cols["fault:payload:recovery_roll"][1]


def test_wilson_interval_is_its_formula_on_known_counts():
    for n in (10, 1000, 15000):                      # no failure: the upper bound is z²/(n + z²)
        assert wilson_interval(0, n) == (0.0, pytest.approx(Z95 ** 2 / (n + Z95 ** 2), rel=1e-12))
    assert wilson_interval(0, 1000)[1] == pytest.approx(0.0038267, abs=1e-7)   # ≤ 1 % needs n ≥ 381
    for k, n in ((1, 10), (7, 263), (40, 1000)):
        lo, hi = wilson_interval(k, n)
        p = k / n
        for bound in (lo, hi):                       # both roots of (p − π)² = z² π(1 − π)/n
            assert (p - bound) ** 2 == pytest.approx(Z95 ** 2 * bound * (1 - bound) / n, rel=1e-9)
        assert lo < p < hi
        assert wilson_interval(n - k, n) == (pytest.approx(1 - hi, abs=1e-15), pytest.approx(1 - lo, abs=1e-15))


def test_the_paired_bootstrap_of_a_constant_shift_is_that_shift():
    rng = np.random.default_rng(0)
    base = {d: float(x) for d, x in enumerate(rng.lognormal(0.0, 1.0, 500))}
    shifted = {d: x + 0.25 for d, x in base.items()}
    shifted[7] = math.inf                            # a value that is not finite pairs with nothing
    diff = paired_differences(base, shifted)
    assert diff.size == 499
    assert bootstrap_median_ci(diff, np.random.default_rng(1)) == pytest.approx((0.25, 0.25, 0.25), abs=1e-12)
    # a median of n = 2m + 1 values resamples to one of them: the interval lies inside the sample's range
    x = np.arange(101.0)
    med, lo, hi = bootstrap_median_ci(x, np.random.default_rng(2))
    assert med == 50.0 and 39.0 <= lo <= 45.0 and 55.0 <= hi <= 61.0   # ±1.96·√n/2 ≈ ±9.8 ranks
    assert quantiles([1.0, 2.0, 3.0, math.inf, math.nan], (0.5, 0.95)) == [2.0, math.inf]


def _rows_in_process(camp):
    """The campaign's chunks run in this process (run_chunk, as a Dask worker runs them)."""
    parts = [run_chunk(camp, ch)["columns"] for ch in camp.chunks()]
    return pa.concat_tables([pa.table(p) for p in parts], promote_options="default")


@pytest.mark.slow
def test_a_tiny_faults_campaign_reports_the_faults_and_the_ablation(tmp_path):
    camp = load_campaign(write(tmp_path, draws=3, dur=3.0))
    table = _rows_in_process(camp)
    assert table.num_rows == 3 * 2 * 3
    figs = write_report(table, camp, tmp_path)
    md = (tmp_path / "report.md").read_text()
    loe, pay, bat = (figs["scenarios"][s] for s in camp.scenarios)
    assert set(e for e, _, _ in loe["faults"]) == {"rotor_loe"}
    assert set(e for e, _, _ in pay["faults"]) == {"payload", "payload_end"}
    for c in ("tuned", "no-adaptation"):
        g = loe["faults"][("rotor_loe", c, "roll")]
        assert g["runs"] == 3 and g["peak"][1] > 0.0        # a weaker rotor tilts the vehicle
        assert figs["failure"][c][1] == 9           # 3 draws × 3 scenarios
    assert "rotor" in loe and "rotor" not in pay            # the k table where a rotor fails
    vals = [draw_values(camp, i) for i in range(3)]          # hover feasible: k · 8 N ≥ m g / 4
    feasible = sum(v["fault_effectiveness"] * 8.0 >= 1.79 * v["mass_scale"] * 9.8 / 4 for v in vals)
    d, n, lo, hi = loe["rotor"][("tuned", "k·T_max ≥ m g/4")]
    assert n == feasible and (n == 0 or lo <= d / n <= hi)
    n, med, lo, hi, base = loe["ablation"][("no-adaptation", "rotor_loe peak", "z")]
    assert n == 3 and lo <= med <= hi and base > 0
    for text in ("## Failure rate over all scenarios", "### Faults: peak error after the fault",
                 "### `payload_end`", "### Ablation: what each mechanism buys", "never recovered"):
        assert text in md
    for s in camp.scenarios:
        assert (tmp_path / f"faults-{Path(s).stem}.png").stat().st_size > 1000


@pytest.mark.slow
def test_a_tiny_faults_campaign_on_a_local_cluster_gives_the_in_process_rows(tmp_path):
    import pyarrow.parquet as pq
    path = write(tmp_path, draws=1, dur=2.6)
    stats = run_campaign(path, tmp_path / "out", workers=1, progress=False)
    assert stats["rows"] == 6

    def by_run(cols):
        keys = list(cols)
        return {(r["scenario"], r["draw"], r["controller"]): r
                for r in (dict(zip(keys, vals)) for vals in zip(*cols.values()))}
    cluster = by_run(pq.read_table(tmp_path / "out" / "runs.parquet").to_pydict())
    mine = by_run(_rows_in_process(load_campaign(path)).to_pydict())
    assert cluster.keys() == mine.keys()
    for key, row in cluster.items():
        assert row.keys() == mine[key].keys()
        for k, v in row.items():
            assert v == mine[key][k] or (v != v and mine[key][k] != mine[key][k]), (key, k)
    assert "fault:rotor_loe:recovery_roll" in row and FAULT_DISPERSIONS.keys() <= row.keys()
    assert "### Faults: peak error after the fault" in (tmp_path / "out" / "report.md").read_text()


def test_the_ablation_pairs_draws_within_the_limits_after_settling():
    from gvac.campaign.fault_report import ablation_figures, settled_within_limits
    cols = {"controller": ["tuned", "x"] * 3, "draw": [0, 0, 1, 1, 2, 2], "diverged": [False, True] * 3,
            "peak_disturbed_z": [None] * 6}
    for ch in CH:
        cols[f"max_abs_after_settle_{ch}"] = [0.1, 0.2, 0.1, 1.5 if ch == "yaw" else 0.2, 0.1, math.nan]
        cols[f"rmse_{ch}"] = [1.0, 1.5, 2.0, 9.0, 3.0, 9.0]
    assert settled_within_limits(cols).tolist() == [True, True, True, False, True, False]
    n, med, lo, hi, base = ablation_figures(cols, "tuned", ["x"], seed=1)[("x", "rmse", "z")]
    assert (n, med, lo, hi, base) == (1, 0.5, 0.5, 0.5, 2.0)   # draw 0 only; base median of 1, 2, 3


def test_the_shipped_fault_and_ablation_campaigns_load_as_the_issue_asks():
    faults = load_campaign("config/campaign/faults.yaml")
    assert faults.draws >= 1000 and list(faults.controllers) == ["tuned", "tuned-ff", "static", "pid", "geometric"]
    assert list(faults.scenarios) == ["rotor-loe", "payload", "battery"]
    assert faults.dispersions["fault_effectiveness"].args == {"low": 0.5, "high": 1.0}
    assert faults.dispersions["payload_mass_scale"].args == {"low": 0.6, "high": 1.4}      # ±40 %
    abl = load_campaign("config/campaign/ablation.yaml")
    assert abl.draws >= 1000 and list(abl.scenarios) == ["gust", "rotor-loe", "payload", "battery"]
    assert abl.ablation == ("tuned", ("no-function-gains", "no-adaptation", "no-compensation"))
    for camp in (faults, abl):                      # both disperse every fault field
        assert set(FAULT_DISPERSIONS) <= set(camp.dispersions)
