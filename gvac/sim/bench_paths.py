"""``gvac bench``'s path part: the path presets flown in process by GVAC (`tuned`), PX4's
cascade (`pid`) and Lee's geometric controller, side by side, with the position figures of
metrics.json (``gvac.common.metrics``: 3-D position RMSE and max over t ≥ settle_after_s, the
velocity RMSE) and the issue's targets judged on them.

Each flight is ``gvac sim --scenario S --controller C`` (the preset's own 30 s, 1 kHz physics,
250 Hz control, torque output, the preset's seed): deterministic, so the table is the same on
every run of the same code; only ``wall_s`` depends on the machine.
"""
from __future__ import annotations

import datetime
import json
import time

import gvac.common.config as config
from gvac.sim.flight import simulate

PATH_SCENARIOS = ("figure8", "figure8-fast", "figure8-wind", "figure8-mismatch")
PATH_CONTROLLERS = ("tuned", "pid", "geometric")
# the bounds on GVAC's 3-D RMSE after settling [m]; ≤ 0.5 × pid on each; ≤ geometric on these
BOUND_M = {"figure8": 0.01, "figure8-fast": 0.03, "figure8-wind": 0.05, "figure8-mismatch": 0.03}
WITHIN_GEOMETRIC = ("figure8-wind", "figure8-mismatch")


def fly_path(vehicle, controller: str, scenario: str) -> dict:
    """One flight's row: the position figures of its metrics, and its wall time."""
    t0 = time.perf_counter()
    res = simulate(vehicle, config.load("controller", controller), config.load("scenario", scenario),
                   names=(controller, scenario))
    pos = res.metrics["position"]
    return {"scenario": scenario, "controller": controller,
            "rmse_3d_m": pos["rmse_after_settle_m"]["3d"], "max_3d_m": pos["max_after_settle_m"]["3d"],
            "rmse_m": {k: pos["rmse_after_settle_m"][k] for k in ("north", "east", "down")},
            "velocity_rmse_3d_mps": pos["velocity_rmse_after_settle_mps"]["3d"],
            "saturated_samples": res.metrics["position_loop"]["saturated_samples"],
            "wall_s": time.perf_counter() - t0}


def run_paths(vehicle, scenarios=PATH_SCENARIOS, bar=None) -> list[dict]:
    rows = []
    for s in scenarios:
        for c in PATH_CONTROLLERS:
            rows.append(fly_path(vehicle, c, s))
            if bar is not None:
                bar.update(1)
    return rows


def _rmse(rows, c: str, s: str) -> float:
    return next(r["rmse_3d_m"] for r in rows if r["controller"] == c and r["scenario"] == s)


def path_targets(rows) -> list[str]:
    """The issue's targets, each met or missed, with the figures."""
    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    out = []
    for s in scen:
        g, p = _rmse(rows, "tuned", s), _rmse(rows, "pid", s)
        checks = [f"≤ {BOUND_M[s] * 100:g} cm: **{'met' if g <= BOUND_M[s] else 'missed'}**",
                  f"≤ 0.5 × pid: **{'met' if g <= 0.5 * p else 'missed'}** (×{g / p:.3f})"]
        if s in WITHIN_GEOMETRIC:
            lee = _rmse(rows, "geometric", s)
            checks.append(f"≤ geometric: **{'met' if g <= lee else 'missed'}** (×{g / lee:.3f})")
        out.append(f"- `{s}`: `tuned` {g:.3e} m; " + "; ".join(checks) + ".")
    return out


def paths_report(rows, machine: str, command: str, date: str) -> str:
    """The side-by-side table (3-D position RMSE after settling, m) and the targets."""
    scen = list(dict.fromkeys(r["scenario"] for r in rows))
    out = ["## Paths: position RMSE", "",
           f"Measured by `{command}` on {date}; machine: {machine}. In process, each preset's 30 s "
           "(1 kHz physics, 250 Hz control, torque output); 3-D position RMSE and max over "
           "t ≥ settle_after_s [m], as metrics.json's `position`.", "",
           "| scenario | `tuned` | `pid` (PX4's cascade) | `geometric` | tuned/pid | tuned/geometric "
           "| max `tuned` | max `pid` | max `geometric` |", "|---|" + "---|" * 8]
    for s in scen:
        by = {r["controller"]: r for r in rows if r["scenario"] == s}
        g, p, lee = (by[c]["rmse_3d_m"] for c in PATH_CONTROLLERS)
        out.append(f"| `{s}` | {g:.3e} | {p:.3e} | {lee:.3e} | {g / p:.3f} | {g / lee:.3f} | "
                   + " | ".join(f"{by[c]['max_3d_m']:.3e}" for c in PATH_CONTROLLERS) + " |")
    out += ["", "Targets:", "", *path_targets(rows)]
    return "\n".join(out) + "\n"


def paths_part(opts, vehicle, data: dict) -> str:
    """The path presets flown into ``data["paths"]`` (``opts``: gvac.sim.bench's BenchOptions;
    ``data`` has machine, command and date); their report."""
    scen = PATH_SCENARIOS
    bar = None
    if opts.progress:
        from tqdm import tqdm
        bar = tqdm(total=len(scen) * len(PATH_CONTROLLERS), desc="bench paths", unit="run")
    data["paths"] = run_paths(vehicle, scen, bar)
    if bar is not None:
        bar.close()
    return paths_report(data["paths"], data["machine"], data["command"], data["date"])


def run_paths_only(opts, argv_text: str, machine: str) -> dict:
    """``gvac bench --paths``: DIR/bench.json (``paths``) and DIR/BENCH.md (their table)."""
    opts.out.mkdir(parents=True, exist_ok=True)
    data = {"results": [], "machine": machine, "command": argv_text, "quick": opts.quick,
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}
    md = paths_part(opts, config.load("vehicle", "default"), data)
    (opts.out / "bench.json").write_text(json.dumps(data, indent=1) + "\n")
    (opts.out / "BENCH.md").write_text("# GVAC benchmark: paths\n\n" + md)
    return data
