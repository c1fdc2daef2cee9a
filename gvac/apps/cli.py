"""``gvac`` command line: sim, sitl, offboard, fly and bench (each imports what it needs)."""
from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

from gvac.apps.parser import build_parser
from gvac.common.config import CONFIG_DIR_ENV, ConfigError, load_setup


def default_controller(args) -> str:
    """The preset for the chosen output when none is given."""
    if args.controller is None:
        args.controller_defaulted = True
        rates = getattr(args, "output", "torque") == "rates"
        ap = getattr(args, "autopilot", "px4") == "ardupilot"
        args.controller = ("tuned-ardupilot" if ap else "tuned-rates") if rates else "tuned"
    return args.controller


def _positive(name: str, value: float | None, unit: str = "Hz") -> None:
    if value is not None and not value > 0.0:
        raise ConfigError(f"command line: {name}: must be > 0 {unit}, got {value}")


def print_summary(metrics: dict, out: Path | None = None) -> None:
    """The tracking table (columns aligned), the control effort and the horizontal drift."""
    settle = f"max|e| t>={metrics['settle_after_s']:g}s"
    print(f"{'channel':11s} {'rmse':>10s} {settle:>14s} {'rmse 2nd 1/3':>13s} {'rmse 3rd 1/3':>13s}")
    for c, m in metrics["channels"].items():
        unit = "m" if c == "z" else "rad"
        print(f"{c + ' [' + unit + ']':11s} {m['rmse']:10.3e} {m['max_abs_after_settle']:14.3e}"
              f" {m['rmse_middle_third']:13.3e} {m['rmse_last_third']:13.3e}")
    ctl = metrics["control"]
    print(f"thrust max {ctl['thrust_max_N']:.2f} N, torque max {ctl['torque_max_Nm']:.3f} N·m, "
          f"saturated {100 * ctl['saturated_fraction']:.1f} % of steps, cut by the vehicle "
          f"{100 * ctl['cut_fraction']:.1f} %")
    pos = metrics.get("position")
    if pos and "rmse_after_settle_m" in pos:
        r, mx = pos["rmse_after_settle_m"], pos["max_after_settle_m"]
        print(f"path: 3-D position RMSE after settling {r['3d']:.3e} m (north {r['north']:.2e}, east "
              f"{r['east']:.2e}, down {r['down']:.2e}), max {mx['3d']:.3e} m; "
              f"{metrics['horizontal_excursion_m']:.2f} m from the start at the farthest")
    elif pos:
        print(f"position: {pos['final_north_m']:.2f} m north, {pos['final_east_m']:.2f} m east of the start at "
              f"the end; {pos['max_horizontal_m']:.2f} m at the farthest (the altitude and attitude are "
              "tracked, the horizontal position is not)")
    if ctl["gaps_clamped"]:
        print(f"warning: {ctl['gaps_clamped']} gaps between states longer than dt_max_s were "
              "clamped (the law integrated less time than passed)")
    if "real_time_factor" in metrics:
        print(f"{metrics['sim_time_s']:.1f} s simulated in {metrics['wall_time_s']:.2f} s "
              f"({metrics['real_time_factor']:.1f}× real time)")
    if out is not None:
        ulg = ", flight.ulg" if (Path(out) / "flight.ulg").exists() else ""
        print(f"wrote {out}/metrics.json, {out}/log.csv{ulg}, {out}/tracking.png")


def cmd_sim(args) -> int:
    from gvac.common.metrics import write_json, write_log_csv
    from gvac.common.plot import plot_tracking
    from gvac.common.ulog import write_ulog
    from gvac.sim.flight import simulate

    _positive("--physics-rate", args.physics_rate)
    _positive("--control-rate", args.control_rate)
    vehicle, ctrl, scen = load_setup(args)
    try:
        res = simulate(vehicle, ctrl, scen, physics_rate_hz=args.physics_rate,
                       control_rate_hz=args.control_rate, output=args.output, progress=not args.no_progress,
                       names=(str(args.controller), str(args.scenario)), autopilot=args.autopilot)
    except ValueError as e:
        raise ConfigError(f"command line: {e}") from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "metrics.json", res.metrics)
    write_log_csv(out / "log.csv", res.log)
    write_ulog(out / "flight.ulg", res.log, vehicle.thrust_max_n, vehicle.torque_max_nm)
    plot_tracking(res.log, out / "tracking.png",
                  f"gvac sim: scenario {args.scenario}, controller {args.controller}")
    print_summary(res.metrics, out)
    return 0


def _hostport(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not port.isdigit() or not 0 <= int(port) < 65536:
        raise ConfigError(f"command line: {text!r}: expected [HOST:]PORT")
    return (host or default_host, int(port))


def _signing_key(path):
    if path is None:
        return None
    from mavlink_bridge.link import LinkError, load_signing_key
    try:
        return load_signing_key(path)
    except LinkError as e:
        raise ConfigError(f"command line: {e}") from None


def _px4_version(args) -> tuple[int, int, int]:
    """--px4-version X.Y.Z (PX4 personality only; default 1.13.3)."""
    text = args.px4_version
    if text is None:
        return (1, 13, 3)
    if args.autopilot != "px4":
        raise ConfigError(f"command line: --px4-version {text}: only with --autopilot px4")
    parts = text.removeprefix("v").split(".")
    if len(parts) != 3 or not all(x.isdigit() and int(x) <= 255 for x in parts):
        raise ConfigError(f"command line: --px4-version {text!r}: expected MAJOR.MINOR.PATCH, each 0–255 "
                          "(e.g. 1.15.0)")
    return tuple(int(x) for x in parts)


def cmd_sitl(args) -> int:
    px4_version = _px4_version(args)
    from flight_common.realtime import start_realtime, without_spin
    grant = start_realtime("sitl", "--no-realtime-priority" if args.no_realtime_priority    # before any thread
                           else "lockstep" if args.lockstep else None)
    import signal

    from sitl_plant.autopilot.server import SitlOptions, SitlServer

    from gvac.apps.fleet_args import describe_instance, instance_plant, run_fleet, sitl_with_instance

    import gvac.common.config as config

    _positive("--physics-rate", args.physics_rate)
    _positive("--lockstep-wait", args.lockstep_wait, "s")
    if args.lockstep_wait == float("inf"):           # never falling back: no failsafe could act
        raise ConfigError("command line: --lockstep-wait: must be finite, got inf")
    vehicle = config.load("vehicle", args.vehicle)
    scen = config.load("scenario", args.scenario)

    def new_plant(instance: int):
        return instance_plant(vehicle, scen, args.physics_rate or scen.physics_rate_hz, instance)
    gcs = None if args.gcs == "off" else _hostport(args.gcs)
    opts = SitlOptions(offboard_remote=_hostport(args.offboard), offboard_local_port=args.offboard_local_port,
                       gcs_remote=gcs, gcs_local_port=args.gcs_local_port, lockstep=args.lockstep,
                       lockstep_wait_s=args.lockstep_wait,
                       loss_timeout_s=args.loss_timeout, signing_key=_signing_key(args.signing_key),
                       stats_out=Path(args.stats_out) if args.stats_out else None,
                       max_sim_time_s=args.max_time, verbose=args.verbose,
                       lockstep_spin_s=without_spin(args.spin_ms, grant, "sitl"), autopilot=args.autopilot,
                       serial0_port=args.serial0_port, serial1_port=args.serial1_port,
                       refuse_message_interval=args.refuse_message_interval, px4_version=px4_version)
    if args.offboard_ports is not None and args.vehicles is None:
        raise ConfigError("command line: --offboard-ports: only with --vehicles N")
    if args.vehicles is not None:                 # N vehicles in this process (docs/fleet.md)
        return run_fleet(args, opts, new_plant)
    opts = sitl_with_instance(args, opts)
    if args.instance is not None:
        print(describe_instance(opts, args.instance), flush=True)
    try:
        server = SitlServer(new_plant(args.instance or 0), opts)
    except OSError as e:
        raise ConfigError(f"command line: cannot open the SITL's ports: {e.strerror or e}") from None

    def stop(signum, frame):
        server.stop = True
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    server.run()
    return 0


def _offboard_files(res, args, out: Path, vehicle, interrupted: bool = False) -> dict:
    """metrics.json (with ``"interrupted": true`` for the part flown before a signal) and
    flight.ulg of an offboard flight; its metrics."""
    from gvac.common.metrics import write_json
    from gvac.common.ulog import write_ulog
    metrics = {"scenario": str(args.scenario), "controller": str(args.controller), "output": args.output,
               **({"interrupted": True} if interrupted else {}), **res.metrics}
    write_json(out / "metrics.json", metrics)
    write_ulog(out / "flight.ulg", res.log, vehicle.thrust_max_n, vehicle.torque_max_nm)
    return metrics


def cmd_offboard(args) -> int:
    if args.sysid is not None and not 1 <= args.sysid <= 255:
        raise ConfigError(f"command line: --sysid {args.sysid}: a MAVLink system id is 1–255")
    from gvac.apps.fleet_args import offboard_instance
    args.connect, args.sysid = offboard_instance(args)          # --instance I: its link and id
    from flight_common.realtime import release_realtime, start_realtime, without_spin
    grant = start_realtime("offboard", "--no-realtime-priority" if args.no_realtime_priority  # before any
                           else None)                                                       # thread
    from mavlink_bridge.link import LinkError

    from gvac.offboard.node import OffboardError, OffboardNode

    _positive("--control-rate", args.control_rate)
    vehicle, ctrl, scen = load_setup(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    opts = _offboard_options(args, out, without_spin(args.spin_ms, grant, "offboard"))
    if getattr(args, "controller_defaulted", False) and args.output == "rates":
        import gvac.common.config as config
        opts.ardupilot_controller = config.load("controller", "tuned-ardupilot")
    try:
        node = OffboardNode(vehicle, ctrl, scen, opts, args.control_rate or scen.control_rate_hz)
    except (LinkError, ValueError) as e:
        raise ConfigError(f"command line: {e}") from None
    for signum in (signal.SIGINT, signal.SIGTERM):     # taken by the state machine at its next turn
        signal.signal(signum, lambda s, frame: node.request_stop(s))
    try:
        res = node.run()
    except OffboardError as e:
        interrupted = e.code in (130, 143)
        if interrupted and node.rows.n:               # the part flown
            _offboard_files(node.result(), args, out, vehicle, interrupted=True)
        print(f"gvac offboard: {'stopped' if interrupted else 'error'}: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        print("gvac offboard: interrupted; stopped commanding", file=sys.stderr)
        return 130
    finally:
        node.close()               # ArduCopter: LAND and GUID_OPTIONS restored, not cut by a signal
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        release_realtime(grant)                     # the flight is over: the plots at SCHED_OTHER
    if node.ardupilot and opts.ardupilot_controller is not None:
        args.controller = "tuned-ardupilot"
    metrics = _offboard_files(res, args, out, vehicle)
    from gvac.common.plot import plot_tracking
    plot_tracking(res.log, out / "tracking.png",
                  f"gvac offboard ({args.output}): scenario {args.scenario}, controller {args.controller}")
    print_summary(metrics, out)
    if "setpoints" in metrics:
        from gvac.offboard.setpoints import summary_line
        print(summary_line(metrics["setpoints"]))
    print(f"MAVLink telemetry log: {out}/flight.tlog")
    return 0


def _offboard_options(args, out: Path, spin_s: float):
    """``gvac offboard``'s options from its command line (each checked, ConfigError if bad)."""
    from gvac.offboard.node import OffboardOptions
    _positive("--mission-speed", args.mission_speed, "m/s")
    _positive("--command-deadline", args.command_deadline, "s")
    _positive("--setpoints-timeout", args.setpoints_timeout, "s")
    return OffboardOptions(connect=args.connect, output=args.output, signing_key=_signing_key(args.signing_key),
                           tlog=out / "flight.tlog", log_csv=out / "log.csv", spin_s=spin_s,
                           command_deadline_s=args.command_deadline, takeover=not args.no_takeover,
                           from_ground=args.from_ground or args.mission,      # a mission: the law takes off
                           on_stop=args.on_stop, sysid=args.sysid, mission=args.mission,
                           mission_speed_mps=args.mission_speed,
                           setpoints=args.setpoints, setpoints_timeout_s=args.setpoints_timeout,
                           **({"state_dir": Path(args.state_dir)} if args.state_dir else {}))


def cmd_bench(args) -> int:
    from gvac.sim.bench import BenchOptions, run

    docs = None if args.docs is None else Path(args.docs)
    argv_text = "gvac bench " + " ".join(sys.argv[2:]) if len(sys.argv) > 1 else "gvac bench"
    data = run(BenchOptions(Path(args.out), args.quick, docs, not args.no_progress, args.paths), argv_text)
    md = (Path(args.out) / "BENCH.md").read_text()
    print(md if args.paths else md.split("## Compute")[0] + (md[md.index("## Paths"):] if "## Paths" in md else ""))
    print(f"wrote {args.out}/bench.json, {args.out}/BENCH.md" + ("" if args.paths else f", {args.out}/errors_*.png")
          + ("" if args.quick or args.paths or docs is None else f" and {docs}"))
    return 0 if data["results"] or data.get("paths") else 1


def cmd_campaign(args) -> int:
    try:
        import dask.distributed  # noqa: F401
        import pyarrow.parquet  # noqa: F401

        from gvac.campaign.run import run_campaign
    except ImportError as e:
        raise ConfigError(f"command line: gvac campaign needs the campaign extra "
                          f"(pip install 'gvac[campaign]'): {e}") from None
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"command line: --workers: must be ≥ 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise ConfigError("command line: --workers: sizes the local cluster; a running cluster "
                          "(--scheduler) keeps the workers it has")
    stats = run_campaign(args.file, args.out, scheduler=args.scheduler, workers=args.workers,
                         progress=not args.no_progress)
    print(f"{stats['rows']} runs in {stats['chunks']} chunks ({stats['ran']} flown now, "
          f"{stats['skipped']} kept from before) in {stats['wall_s']:.1f} s; "
          f"wrote {args.out}/runs.parquet and {args.out}/report.md")
    return 0


def cmd_fly(args) -> int:
    if args.formation is not None:              # N vehicles: docs/fleet.md, "Formations"
        from gvac.apps.formation_fly import fly_formation
        return fly_formation(args)
    if args.vehicles is not None:
        raise ConfigError("command line: --vehicles: gvac fly flies several vehicles only with --formation FILE")
    from gvac.apps.fly import fly
    return fly(args)


def main(argv: list[str] | None = None) -> int:
    handlers = {"sim": cmd_sim, "sitl": cmd_sitl, "offboard": cmd_offboard, "bench": cmd_bench,
                "campaign": cmd_campaign, "fly": cmd_fly}
    args = build_parser(handlers).parse_args(argv)
    if getattr(args, "config_dir", None):
        os.environ[CONFIG_DIR_ENV] = str(Path(args.config_dir).resolve())   # children see it too
    if hasattr(args, "controller"):
        default_controller(args)
    try:
        return args.func(args)
    except ConfigError as e:
        print(f"gvac: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
