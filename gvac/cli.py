"""``gvac`` command line: sim (and, with the MAVLink tooling, sitl, offboard, fly, bench)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .config import ConfigError


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", default="paper", help="scenario preset name or YAML path")
    p.add_argument("--controller", default="tuned", help="controller preset name or YAML path")
    p.add_argument("--vehicle", default="default", help="vehicle preset name or YAML path")
    p.add_argument("--physics-rate", type=float, default=None, metavar="HZ",
                   help="physics rate (default: the scenario's, 1000 Hz)")
    p.add_argument("--control-rate", type=float, default=None, metavar="HZ",
                   help="control rate (default: the scenario's, 250 Hz)")


def _positive(name: str, value: float | None) -> None:
    if value is not None and not value > 0.0:
        raise ConfigError(f"command line: {name}: must be > 0 Hz, got {value}")


def print_summary(metrics: dict, out: Path | None = None) -> None:
    print(f"{'channel':8s} {'rmse':>10s} {'max|e| t>=' + str(int(metrics['settle_after_s'])) + 's':>14s}"
          f" {'rmse 2nd 1/3':>13s} {'rmse 3rd 1/3':>13s}")
    for c, m in metrics["channels"].items():
        unit = "m" if c == "z" else "rad"
        print(f"{c + ' [' + unit + ']':8s} {m['rmse']:10.3e} {m['max_abs_after_settle']:14.3e}"
              f" {m['rmse_middle_third']:13.3e} {m['rmse_last_third']:13.3e}")
    ctl = metrics["control"]
    print(f"thrust max {ctl['thrust_max_N']:.2f} N, torque max {ctl['torque_max_Nm']:.3f} N·m, "
          f"saturated {100 * ctl['saturated_fraction']:.1f} % of steps")
    if "real_time_factor" in metrics:
        print(f"{metrics['sim_time_s']:.1f} s simulated in {metrics['wall_time_s']:.2f} s "
              f"({metrics['real_time_factor']:.1f}× real time)")
    if out is not None:
        print(f"wrote {out}/metrics.json, {out}/log.csv, {out}/tracking.png")


def cmd_sim(args) -> int:
    from . import config
    from .metrics import write_json, write_log_csv
    from .plot import plot_tracking
    from .sim import simulate

    _positive("--physics-rate", args.physics_rate)
    _positive("--control-rate", args.control_rate)
    vehicle = config.load("vehicle", args.vehicle)
    ctrl = config.load("controller", args.controller)
    scen = config.load("scenario", args.scenario)
    try:
        res = simulate(vehicle, ctrl, scen, physics_rate_hz=args.physics_rate,
                       control_rate_hz=args.control_rate, progress=not args.no_progress,
                       names=(str(args.controller), str(args.scenario)))
    except ValueError as e:
        raise ConfigError(f"command line: {e}") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "metrics.json", res.metrics)
    write_log_csv(out / "log.csv", res.log)
    plot_tracking(res.log, out / "tracking.png",
                  f"gvac sim: scenario {args.scenario}, controller {args.controller}")
    print_summary(res.metrics, out)
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gvac", description="Gain-varying adaptive asymptotic "
                                 "tracking control for quadrotors: simulation and MAVLink tooling.")
    sub = ap.add_subparsers(dest="command", required=True)
    p = sub.add_parser("sim", help="fly a scenario with plant and controller in one process")
    _add_common(p)
    p.add_argument("--out", default="out/sim", help="output folder (default: out/sim)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sim)
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as e:
        print(f"gvac: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
