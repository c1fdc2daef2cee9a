"""``gvac campaign FILE --out DIR``: a Monte Carlo campaign on Dask, resumable.

The campaign (``campaign_spec``) is cut into chunks, each (controller, draws a..b): one Dask
task that flies them as one batch (``batch_sim``) and returns their rows. By default a
``LocalCluster`` with one worker process per core runs the tasks; ``--scheduler ADDRESS``
uses a running cluster unchanged (its workers need this package installed). Only this
process, the client, writes DIR:

    DIR/campaign.json     what DIR holds: the campaign file's and the code's SHA-256
    DIR/chunks/*.parquet  one file per finished chunk (written whole, then renamed)
    DIR/runs.parquet      every row, ordered by scenario, draw, then controller
    DIR/report.md, *.png  the report (``campaign_report``)

A campaign stopped half-way resumes where it stopped: finished chunks are kept and skipped.
Resuming with another campaign file or another code version is refused (ConfigError, exit 2).
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from pathlib import Path

import numpy as np

from flight_common.kernels import serial_kernels

from gvac.sim.batch import metric_names, simulate_batch
from gvac.campaign.fault_figures import FaultFigures
from gvac.campaign.spec import Campaign, chunk_flights, load_campaign
from gvac.common.config import ConfigError

PACKAGES = ("flight_common", "gvac", "sitl_plant")


def code_version() -> str:
    """SHA-256 of the source and presets of the packages a run depends on, and of whether the
    batch kernels run compiled (the fuzzy norm's exp then is libm's, a few ulps off numpy's)."""
    from gvac.law.batch_jit import jit_default
    h = hashlib.sha256(b"jit" if jit_default() else b"numpy")
    root = Path(__file__).resolve().parents[2]
    for pkg in PACKAGES:
        for p in sorted((root / pkg).rglob("*")):
            if p.suffix in (".py", ".yaml") and "__pycache__" not in p.parts:
                h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def run_chunk(camp: Campaign, chunk: tuple[str, str, int, int]) -> dict:
    """One Dask task: fly the chunk's draws of its scenario for its controller; the rows as
    columns (with the per-fault figures of ``fault_figures`` if the scenario has faults)."""
    scenario, label, a, b = chunk
    flights, rows = chunk_flights(camp, label, a, b, scenario)
    faults = FaultFigures(flights, camp.scenarios[scenario].settle_after_s)
    t0 = time.perf_counter()
    with serial_kernels():       # the workers are the parallelism (kernels.serial_kernels)
        res = simulate_batch(flights, observe=faults.observe if faults.names else None)
    wall = time.perf_counter() - t0
    cols = {k: [r.get(k) for r in rows] for k in rows[0]}
    for name in metric_names():
        v = res.metrics[name]
        cols[name] = [bool(x) for x in v] if v.dtype == bool else [float(x) for x in v]
    cols.update(faults.columns())
    return {"columns": cols, "wall_time_s": wall, "vehicle_steps": len(flights) * res.physics_steps}


def _chunk_path(out: Path, k: int) -> Path:
    return out / "chunks" / f"chunk-{k:05d}.parquet"


def _check_or_write_manifest(out: Path, camp: Campaign, file_sha: str, code_sha: str) -> None:
    man = out / "campaign.json"
    want = {"campaign_file": camp.source, "campaign_sha256": file_sha, "code_sha256": code_sha,
            "draws": camp.draws, "chunks": len(camp.chunks())}
    if man.exists():
        have = json.loads(man.read_text())
        if have.get("campaign_sha256") != file_sha:
            raise ConfigError(f"{out}: holds a campaign started from another campaign file "
                              f"({have.get('campaign_file')}, sha256 {have.get('campaign_sha256', '')[:12]}…, "
                              f"now {file_sha[:12]}…): resume with that file, or use a new --out")
        if have.get("code_sha256") != code_sha:
            raise ConfigError(f"{out}: holds a campaign run by another code version (sha256 "
                              f"{have.get('code_sha256', '')[:12]}…, now {code_sha[:12]}…): its rows "
                              f"would not match; use a new --out")
        return
    man.write_text(json.dumps(want, indent=1) + "\n")


def _write_table(path: Path, cols: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    tmp = path.with_suffix(".tmp")
    pq.write_table(pa.table(cols), tmp)
    os.replace(tmp, path)


def _client(scheduler: str | None, workers: int | None):
    from dask.distributed import Client, LocalCluster
    if scheduler:
        return Client(scheduler), None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=40)
    return Client(cluster), cluster


def run_campaign(path: str | Path, out: str | Path, *, scheduler: str | None = None,
                 workers: int | None = None, progress: bool = True, report: bool = True) -> dict:
    """Fly (or finish) a campaign into ``out``; returns a summary of what ran."""
    camp = load_campaign(path)
    out = Path(out)
    file_sha = hashlib.sha256(Path(path).read_bytes()).hexdigest()
    code_sha = code_version()
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    _check_or_write_manifest(out, camp, file_sha, code_sha)
    chunks = camp.chunks()
    todo = [k for k in range(len(chunks)) if not _chunk_path(out, k).exists()]
    t0 = time.perf_counter()
    stats = {"chunks": len(chunks), "skipped": len(chunks) - len(todo), "ran": 0,
             "vehicle_steps": 0, "task_wall_s": 0.0}
    if todo:
        from dask.distributed import as_completed
        client, cluster = _client(scheduler, workers)
        try:
            camp_f = client.scatter(camp, broadcast=True)
            futs = {client.submit(run_chunk, camp_f, chunks[k], pure=False,
                                  key=f"gvac-chunk-{file_sha[:8]}-{k}"): k for k in todo}
            bar = None
            if progress:
                from tqdm import tqdm
                bar = tqdm(total=len(chunks), initial=stats["skipped"], unit="chunk", desc="campaign")
            for fut in as_completed(futs):
                k = futs[fut]
                res = fut.result()
                _write_table(_chunk_path(out, k), res["columns"])
                stats["ran"] += 1
                stats["vehicle_steps"] += res["vehicle_steps"]
                stats["task_wall_s"] += res["wall_time_s"]
                if bar is not None:
                    bar.update(1)
            if bar is not None:
                bar.close()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    table = collect(out, camp)
    stats["rows"] = table.num_rows
    stats["wall_s"] = time.perf_counter() - t0
    if report:
        from gvac.campaign.report import write_report
        write_report(table, camp, out)
    return stats


def collect(out: Path, camp: Campaign):
    """Every chunk's rows in one table, ordered by scenario, draw, controller: DIR/runs.parquet."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    tables = [pq.read_table(_chunk_path(out, k)) for k in range(len(camp.chunks()))]
    t = pa.concat_tables(tables, promote_options="default")
    order = {c: i for i, c in enumerate(camp.controllers)}
    scen = {s: i for i, s in enumerate(camp.scenarios)}
    key = (np.array([scen[s] for s in t.column("scenario").to_pylist()]) * camp.draws
           + np.array(t.column("draw").to_pylist())) * len(order) + np.array(
        [order[c] for c in t.column("controller").to_pylist()])
    t = t.take(np.argsort(key, kind="stable"))
    pq.write_table(t, out / "runs.parquet")
    return t
