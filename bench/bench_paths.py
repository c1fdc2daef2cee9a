"""Paths flown in process by GVAC (`tuned`), the PX4-style cascade (`pid`) and Lee's geometric
controller, side by side (issue 19 item 1; prints measured figures, asserts nothing): the
15 s cases of tests/test_position.py. The scenario presets (`figure8`, `-fast`, `-wind`,
`-mismatch`, 30 s each) are `gvac bench`'s (`gvac bench --paths`: gvac.sim.bench_paths).

    PYTHONPATH=. python bench/bench_paths.py [--json OUT.json] [--case NAME ...]

Each case is a path of tests/path_cases.py (gvac.common.trajectories' own, entered from rest
above the take-off point)
flown by ``gvac.sim.flight.simulate(..., trajectory=path)``: 15 s (17 s at 5 m/s), 1 kHz
physics, 250 Hz control, torque output, sensor noise; the figure is the 3-D position RMSE
over t ≥ settle [m], computed from the log's true position against the path's own
evaluation. The ratio columns are GVAC's RMSE over each baseline's.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from path_cases import Circle, Entered, Figure8, Hover, path_scenario, rmse_3d_after  # noqa: E402

from gvac.common import config  # noqa: E402
from gvac.sim.flight import simulate  # noqa: E402

CONTROLLERS = ("tuned", "pid", "geometric")
FIG8 = Entered(Figure8())
CASES = {
    "hover": (Entered(Hover()), {}),
    "circle r 1 m, 1 m/s": (Entered(Circle()), {}),
    "figure8 2 m/s": (FIG8, {}),
    "figure8 5 m/s (A 5 m)": (Entered(Figure8(amplitude_m=5.0, peak_speed_mps=5.0), 4.0, 4.0),
                              {"duration_s": 17.0, "settle_after_s": 9.0}),
    "figure8 wind": (FIG8, {"wind": True}),
    "figure8 mismatch": (FIG8, {"mismatch": True}),
}


def fly(case: str, controller: str) -> dict:
    path, kw = CASES[case]
    sc = path_scenario(**kw)
    t0 = time.perf_counter()
    r = simulate(config.load("vehicle", "default"), config.load("controller", controller), sc,
                 trajectory=path)
    return {"case": case, "controller": controller, "rmse_3d_m": rmse_3d_after(r.log, path, sc.settle_after_s),
            "saturated_samples": r.metrics["position_loop"]["saturated_samples"],
            "wall_s": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the rows here")
    ap.add_argument("--case", action="append", choices=list(CASES), help="only these cases")
    a = ap.parse_args()
    rows = []
    print("| path | GVAC `tuned` [m] | PX4 cascade `pid` [m] | geometric [m] | GVAC/pid | GVAC/geometric |")
    print("|---|---|---|---|---|---|")
    for case in a.case or CASES:
        r = {c: fly(case, c) for c in CONTROLLERS}
        rows += list(r.values())
        g, p, lee = (r[c]["rmse_3d_m"] for c in CONTROLLERS)
        print(f"| {case} | {g:.4f} | {p:.4f} | {lee:.4f} | {g / p:.3f} | {g / lee:.3f} |", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
