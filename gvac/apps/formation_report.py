"""``gvac fly --formation``'s metrics.json and its lines (``gvac.common.formation_metrics`` does
the arithmetic): per follower the RMSE and max of |follower − (leader + offset)| in the world
frame after the leader settles, from the vehicles' logged states; the minimum separation and
collisions (the SITL's world); late or missing setpoints per vehicle (the SITL's counts); the
followers' holds (their setpoints stale); the leader's own figures; what the relay did.
Exit status: 0 when every controller and the SITL exited 0, else the first failure's."""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from sitl_plant.autopilot.instances import spawn_home
from sitl_plant.autopilot.server import SitlOptions

from gvac.common.formation_metrics import follower_errors, leader_figures, summary
from gvac.common.metrics import read_log_csv, write_json

START = re.compile(r"flying the scenario from t=([0-9.]+) s")


def vehicle_run(out: Path, k: int, behind_s: float) -> dict | None:
    """Vehicle k's log, the world time of its log's t = 0 and its home; None without a log."""
    d = out / f"vehicle-{k}"
    text = (d / "offboard.log").read_text() if (d / "offboard.log").is_file() else ""
    m = START.search(text)
    if m is None or not (d / "log.csv").is_file():
        return None
    home0 = SitlOptions().home
    return {"log": read_log_csv(d / "log.csv"), "t0": float(m.group(1)) + behind_s, "home": spawn_home(home0, k),
            "world_home": home0, "holds": text.count("holding the position")}


def formation_figures(form, leader_scen, out: Path, stats: dict) -> dict:
    behind = stats.get("world", {}).get("clock_behind_s", {})
    runs = [vehicle_run(out, k, behind.get(str(k + 1), 0.0)) for k in range(form.vehicles)]
    lead = runs[0]
    res = {"leader": None, "followers": {}}
    if lead is not None:
        res["leader"] = {"position_error_after_settling": leader_figures(lead["log"], leader_scen.settle_after_s,
                                                                         leader_scen.duration_s)}
        window = (lead["t0"] + leader_scen.settle_after_s, lead["t0"] + leader_scen.duration_s)
    for k, f in enumerate(form.followers, start=1):
        run = runs[k]
        one = {"offset_m": list(f.offset_m), "frame": f.frame}
        if run is not None and lead is not None:
            one.update(summary(follower_errors(lead, run, f.offset_m, f.frame, window)))
            one["holds"] = run["holds"]
        res["followers"][str(k + 1)] = one
    return res


def report(form, leader_scen, out: Path, rcs: list, sitl_rc, relay, proxies) -> int:
    stats_path = out / "sitl_stats.json"
    stats = json.loads(stats_path.read_text()) if stats_path.is_file() else {}
    figs = formation_figures(form, leader_scen, out, stats)
    vehicles = stats.get("vehicles", {})
    late = {sid: {"late_or_missing_setpoints": v.get("late_or_missing_setpoints"), "cycles": v.get("cycles")}
            for sid, v in vehicles.items()}
    metrics = {"formation": form.source, "vehicles": form.vehicles, "mode": stats.get("mode"),
               "controllers_exit": {str(k + 1): rc for k, rc in enumerate(rcs)}, "sitl_exit": sitl_rc,
               **figs, "world": stats.get("world"), "setpoints_late_or_missing": late,
               "relay": {**relay.counts, "error": relay.error}, "impairment": proxies or None,
               "state_used": "each vehicle's logged state (the telemetry it flew on; no sensor noise in the "
                             "scenario: the SITL's true state to float32)"}
    write_json(out / "metrics.json", metrics)
    print_lines(metrics)
    bad = [(k, rc) for k, rc in enumerate(rcs) if rc != 0]
    if bad:
        print(f"gvac fly: controller(s) failed: " + ", ".join(f"vehicle {k} exit {rc} (see {out}/vehicle-{k}/offboard.log)"
                                                              for k, rc in bad), file=sys.stderr)
        return bad[0][1] if bad[0][1] > 0 else 1
    if relay.error is not None:
        print(f"gvac fly: error: the formation relay died: {relay.error}", file=sys.stderr)
        return 1
    if sitl_rc != 0 or not stats:
        print(f"gvac fly: error: the SITL exited with {sitl_rc} (see {out}/sitl.log)", file=sys.stderr)
        return 1
    return 0


def print_lines(m: dict) -> None:
    lead = m["leader"]
    e = lead["position_error_after_settling"] if lead else {"rmse_m": None}
    if e["rmse_m"] is not None:
        print(f"leader: position error after settling RMSE {e['rmse_m']:.4f} m, max {e['max_m']:.4f} m")
    else:
        print("leader: no figures after settling (its log ends before)")
    for sid, f in m["followers"].items():
        if f.get("rmse_m") is None:
            print(f"follower {sid}: no figures (no log, or none within the leader's settled flight)")
            continue
        print(f"follower {sid} ({f['frame']} offset {f['offset_m']}): |p − (leader + offset)| RMSE {f['rmse_m']:.4f} m, "
              f"max {f['max_m']:.4f} m over {f['samples']} samples; held {f['holds']} time(s)")
    w = m.get("world") or {}
    if w.get("min_separation_m") is not None:
        print(f"minimum separation {w['min_separation_m']:.3f} m (systems {w['min_separation_pair']}); "
              f"{len(w.get('collisions', []))} collision(s)")
    late = ", ".join(f"{sid}: {v['late_or_missing_setpoints']}/{v['cycles']}" for sid, v in m["setpoints_late_or_missing"].items())
    print(f"late or missing setpoints per system: {late}")
