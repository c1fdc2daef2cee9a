"""Campaigns: the file's checks, the statistics, and real runs on a Dask LocalCluster with
worker processes writing real Parquet: chunking and the number of workers change no row, a
run killed half-way resumes to the same rows, a changed file is refused, dispersions at
their bounds show in the rows."""
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

from gvac.apps import cli
from gvac.campaign.run import run_campaign
from gvac.campaign.report import bootstrap_median_ci, rankdata, spearman, wilson_interval
from gvac.campaign.spec import chunk_flights, draw_values, load_campaign

SCENARIO = """extends: gust
duration_s: 3.0
settle_after_s: 1.0
disturbances:
  - {kind: step, start_s: 1.5, duration_s: 0.5, force_ned_n: [2.0, -1.5, 3.0], torque_frd_nm: [0.05, -0.05, 0.03]}
  - {kind: turbulence, force_ned_n: [0.3, 0.3, 0.3], torque_frd_nm: [0.005, 0.005, 0.003]}
"""
CAMPAIGN = """seed: 5
draws: {draws}
chunk_size: {chunk}
scenario: {scenario}
controllers: [tuned, static]
dispersions:
  mass_scale: {{dist: normal, mean: 1.0, std: 10.0, low: 0.9, high: 1.1}}
  motor_thrust_max_n: {{dist: uniform, low: 6.5, high: 6.5}}
  gust_scale: {{dist: uniform, low: 0.5, high: 1.5}}
  gust_direction_rad: {{dist: uniform, low: -3.0, high: 3.0}}
  noise_scale: {{dist: uniform, low: 0.0, high: 2.0}}
  latency_steps: {{dist: integers, low: 0, high: 2}}
"""


def write_campaign(tmp, name, draws=6, chunk=3):
    scen = tmp / "short.yaml"
    scen.write_text(SCENARIO)
    path = tmp / name
    path.write_text(CAMPAIGN.format(draws=draws, chunk=chunk, scenario=scen))
    return path


def rows(out):
    return pq.read_table(out / "runs.parquet").to_pydict()


@pytest.fixture(scope="module")
def one_worker(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("c1")
    path = write_campaign(tmp, "a.yaml", chunk=3)
    stats = run_campaign(path, tmp / "out", workers=1, progress=False)
    return tmp, stats


def test_the_rows_have_one_line_per_draw_and_controller(one_worker):
    tmp, stats = one_worker
    r = rows(tmp / "out")
    assert stats["rows"] == 12 and stats["chunks"] == 4
    assert r["draw"] == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5]
    assert r["controller"] == ["tuned", "static"] * 6
    # paired: both controllers flew the same draw
    for k in ("seed", "mass_scale", "gust_scale", "latency_steps"):
        assert r[k][0::2] == r[k][1::2]
    for k in ("rmse_roll", "peak_disturbed_z", "saturated_fraction", "diverged"):
        assert len(r[k]) == 12
    assert all(math.isfinite(x) for x in r["peak_disturbed_roll"])
    assert (tmp / "out" / "report.md").read_text().count("Wilson") >= 1
    for png in ("rmse.png", "failure.png", "sensitivity.png", "claim.png"):
        assert (tmp / "out" / png).stat().st_size > 1000


def test_dispersions_at_their_bounds_show_in_the_rows(one_worker):
    tmp, _ = one_worker
    r = rows(tmp / "out")
    # normal with σ = 10 clipped to [0.9, 1.1]: every draw lands on a bound (both, over 40)
    assert set(r["mass_scale"]) <= {0.9, 1.1}
    many = load_campaign(write_campaign(tmp, "many.yaml", draws=40))
    assert {draw_values(many, i)["mass_scale"] for i in range(40)} == {0.9, 1.1}
    assert set(r["motor_thrust_max_n"]) == {6.5}
    assert set(r["latency_steps"]) <= {0, 1, 2} and len(set(r["latency_steps"])) > 1
    camp = load_campaign(tmp / "a.yaml")
    flights, frows = chunk_flights(camp, "tuned", 0, 6)
    for f, row in zip(flights, frows):
        assert f.plant_vehicle().mass_kg == pytest.approx(row["mass_scale"] * camp.vehicle.mass_kg)
        assert f.plant_vehicle().motor_thrust_max_n == 6.5
        assert f.vehicle == camp.vehicle                 # the controller keeps the nominal
        assert f.scenario.latency_s == pytest.approx(row["latency_steps"] / 250.0)
    # a weaker motor (6.5 N, hover needs 4.4 N) saturates more than the nominal 8 N would
    assert np.mean(r["saturated_fraction"]) > 0.0


def test_chunking_and_two_workers_give_the_same_rows(one_worker, tmp_path):
    tmp, _ = one_worker
    path = write_campaign(tmp_path, "b.yaml", chunk=2)
    stats = run_campaign(path, tmp_path / "out", workers=2, progress=False, report=False)
    assert stats["chunks"] == 6
    assert rows(tmp_path / "out") == rows(tmp / "out")


@pytest.mark.slow
def test_a_killed_campaign_resumes_to_the_same_rows_and_refuses_a_changed_file(one_worker, tmp_path):
    tmp, _ = one_worker
    path = write_campaign(tmp_path, "c.yaml", chunk=1)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "gvac", "campaign", str(path), "--out", str(out), "--workers", "1",
           "--no-progress"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(list((out / "chunks").glob("*.parquet"))) < 2:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)        # the client and its cluster's processes
        proc.wait()
    done = sorted((out / "chunks").glob("*.parquet"))
    assert 2 <= len(done) < 12 and not (out / "runs.parquet").exists()
    kept = {p.name: p.stat().st_mtime_ns for p in done}
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"{len(done)} kept from before" in r.stdout
    assert {p.name: p.stat().st_mtime_ns for p in done} == kept
    assert rows(out) == rows(tmp / "out")
    # the same DIR with another campaign file: refused, exit 2, the reason named
    path.write_text(path.read_text().replace("seed: 5", "seed: 6"))
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "another campaign file" in r.stderr


@pytest.mark.parametrize("edit, key", [
    ("draws: 6", "draws: -1"), ("controllers: [tuned, static]", "controllers: [tuned, nosuch]"),
    ("mass_scale: {dist: normal, mean: 1.0, std: 10.0, low: 0.9, high: 1.1}",
     "mass_scale: {dist: normal, mean: 1.0, low: 0.9, high: 1.1}"),
    ("gust_scale: {dist: uniform, low: 0.5, high: 1.5}", "gust_scale: {dist: uniform, low: 1.5, high: 0.5}"),
    ("noise_scale:", "noise_skale:"), ("latency_steps: {dist: integers, low: 0, high: 2}",
                                       "latency_steps: {dist: uniform, low: 0, high: 2}"),
])
def test_a_bad_campaign_file_is_refused_naming_the_key(tmp_path, capsys, edit, key):
    path = write_campaign(tmp_path, "bad.yaml")
    path.write_text(path.read_text().replace(edit, key))
    assert cli.main(["campaign", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    named = {"draws: -1": "draws", "controllers: [tuned, nosuch]": "controllers[1]",
             "mass_scale: {dist: normal, mean: 1.0, low: 0.9, high: 1.1}": "dispersions.mass_scale.std",
             "gust_scale: {dist: uniform, low: 1.5, high: 0.5}": "dispersions.gust_scale.high",
             "noise_skale:": "dispersions.noise_skale",
             "latency_steps: {dist: uniform, low: 0, high: 2}": "dispersions.latency_steps.dist"}[key]
    assert f"bad.yaml: {named}" in err and not (tmp_path / "o").exists()


def test_bad_command_lines_are_refused(tmp_path, capsys):
    path = write_campaign(tmp_path, "ok.yaml")
    assert cli.main(["campaign", str(path), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert cli.main(["campaign", str(path), "--out", str(tmp_path / "o"), "--workers", "2",
                     "--scheduler", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert "--workers: must be ≥ 1" in err and "--workers: sizes the local cluster" in err
    assert cli.main(["campaign", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "o")]) == 2
    assert "no such campaign file" in capsys.readouterr().err


def test_grid_and_random_sweeps_over_controller_parameters(tmp_path):
    path = write_campaign(tmp_path, "s.yaml")
    path.write_text(path.read_text() + "sweeps:\n"
                    "  - {controller: tuned, param: defaults.l1, grid: [0.3, 0.7]}\n"
                    "  - {controller: static, param: roll.gain_v1.k0, dist: uniform, low: 5.0, high: 15.0}\n")
    camp = load_campaign(path)
    assert list(camp.controllers) == ["tuned", "static", "tuned[defaults.l1=0.3]", "tuned[defaults.l1=0.7]"]
    assert camp.controllers["tuned[defaults.l1=0.7]"][0].pitch.l1 == 0.7
    flights, frows = chunk_flights(camp, "static", 0, 4)
    k0 = [f.controller.roll.gain_v1.k0 for f in flights]
    assert k0 == [r["param:static:roll.gain_v1.k0"] for r in frows] and all(5.0 <= x <= 15.0 for x in k0)
    assert len(set(k0)) == 4 and flights[0].controller.pitch.gain_v1.k0 == 10.0
    path.write_text(path.read_text().replace("high: 15.0", "high: -15.0"))
    with pytest.raises(ValueError, match="sweeps"):
        load_campaign(path)


def test_a_draw_depends_only_on_the_campaign_seed_and_its_index(tmp_path):
    a = load_campaign(write_campaign(tmp_path, "x.yaml", draws=6, chunk=3))
    b = load_campaign(write_campaign(tmp_path, "y.yaml", draws=40, chunk=7))
    assert [draw_values(a, i) for i in range(6)] == [draw_values(b, i) for i in range(6)]
    assert draw_values(a, 0) != draw_values(a, 1)


def test_wilson_interval_known_values():
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.27754, abs=1e-5)
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.23659, abs=1e-5), pytest.approx(0.76341, abs=1e-5))
    lo, hi = wilson_interval(1000, 1000)
    assert hi == 1.0 and lo == pytest.approx(1.0 - 0.003827, abs=1e-5)


def test_bootstrap_interval_and_ranks():
    rng = np.random.default_rng(0)
    x = rng.normal(1.0, 0.1, 2000)
    med, lo, hi = bootstrap_median_ci(x, np.random.default_rng(1))
    # the median's standard error of a normal: 1.2533 σ/√n
    se = 1.2533 * 0.1 / math.sqrt(2000)
    assert lo < med < hi and hi - lo == pytest.approx(2 * 1.96 * se, rel=0.2)
    assert list(rankdata(np.array([3.0, 1.0, 3.0, 2.0]))) == [2.5, 0.0, 2.5, 1.0]
    y = np.linspace(0, 1, 50)
    assert spearman(y, y ** 3) == pytest.approx(1.0) and spearman(y, -y) == pytest.approx(-1.0)


def test_a_running_cluster_by_its_address_gives_the_same_rows(one_worker, tmp_path):
    """--scheduler ADDRESS: the client connects to a cluster it did not start, and leaves it up."""
    from dask.distributed import Client, LocalCluster
    tmp, _ = one_worker
    path = write_campaign(tmp_path, "d.yaml", chunk=6)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        stats = run_campaign(path, tmp_path / "out", scheduler=cluster.scheduler_address, progress=False,
                             report=False)
        with Client(cluster.scheduler_address) as c:          # still up, its worker still there
            assert len(c.scheduler_info()["workers"]) == 1
    assert stats["ran"] == 2 and rows(tmp_path / "out") == rows(tmp / "out")
