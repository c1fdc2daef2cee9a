"""The ``gvac`` command line's parser: each command's options (``gvac.apps.cli`` runs them)."""
from __future__ import annotations

import argparse

from gvac.common.config import CONFIG_DIR_ENV

FLY_LOCKSTEP_WAIT_S = 1.0     # gvac fly --lockstep: the SITL's wait for a setpoint before real time (docs/law.md)


def version() -> str:
    """The installed distribution's version (pyproject.toml's), else the package's own."""
    from importlib.metadata import PackageNotFoundError, version as dist_version
    try:
        return dist_version("gvac")
    except PackageNotFoundError:
        from gvac import __version__
        return __version__


class Unset(str):
    """A flag's default marked as not given (``gvac.apps.fleet_args`` tells a port given with
    --instance from the default it replaces); it equals the plain value everywhere else."""


class UnsetInt(int):
    """``Unset`` for an integer flag."""


def _add_config_dir(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config-dir", default=None, metavar="DIR",
                   help=f"a folder of your own presets (DIR/vehicle, DIR/controller, DIR/scenario), "
                        f"searched before the packaged ones; the same as {CONFIG_DIR_ENV}=DIR")


def _add_common(p: argparse.ArgumentParser, scenario: str = "paper", scenario_help: str = "") -> None:
    _add_config_dir(p)
    p.add_argument("--scenario", default=scenario,
                   help=f"scenario preset name or YAML path (default {scenario}{scenario_help})")
    p.add_argument("--controller", default=None,
                   help="controller preset name or YAML path (default: tuned, or with --output "
                        "rates tuned-rates, tuned-ardupilot on ArduPilot)")
    p.add_argument("--vehicle", default="default", help="vehicle preset name or YAML path")
    p.add_argument("--physics-rate", type=float, default=None, metavar="HZ",
                   help="physics rate (default: the scenario's, 1000 Hz)")
    p.add_argument("--control-rate", type=float, default=None, metavar="HZ",
                   help="control rate (default: the scenario's, 250 Hz)")


def _add_realtime(p: argparse.ArgumentParser, spin_help: str, when: str) -> None:
    """--spin-ms and --no-realtime-priority (gvac offboard, gvac sitl)."""
    p.add_argument("--spin-ms", type=float, default=0.0, metavar="MS",
                   help=f"{spin_help}; never at real-time priority)")
    p.add_argument("--no-realtime-priority", action="store_true",
                   help=f"{when}do not ask for SCHED_FIFO and locked memory (asked by default)")


def build_parser(handlers: dict | None = None) -> argparse.ArgumentParser:
    """The ``gvac`` parser; ``handlers`` maps each command's name to its function (None: parse only)."""
    ap = argparse.ArgumentParser(prog="gvac", description="Gain-varying adaptive asymptotic "
                                 "tracking control for quadrotors: simulation and MAVLink tooling.")
    ap.add_argument("--version", action="version", version=f"gvac {version()}")
    sub = ap.add_subparsers(dest="command", required=True)
    for add in (_add_sim_parser, _add_sitl_parser, _add_offboard_parser, _add_bench_parser,
                _add_campaign_parser, _add_fly_parser):
        p = add(sub)
        if handlers is not None:
            p.set_defaults(func=handlers[p.prog.split()[-1]])
    return ap


def _add_sim_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("sim", help="fly a scenario with plant and controller in one process")
    _add_common(p)
    p.add_argument("--out", default="out/sim", help="output folder (default: out/sim)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--output", choices=("torque", "rates"), default="torque",
                   help="torque: the law's thrust and torques; rates: thrust and body rates through "
                        "the SITL's PX4-style rate loop")
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                   help="rates: whose inner loops fly them (ardupilot: the SITL's ArduCopter attitude "
                        "controller, from the ground)")
    return p


def _add_offboard_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("offboard", help="fly a scenario with GVAC against a MAVLink autopilot")
    _add_common(p, "hover", ": a level hover; the article's ±0.5 rad swings only with --scenario paper")
    p.add_argument("--connect", default=Unset("udpin:0.0.0.0:14540"), metavar="URL",
                   help="udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or serial:DEV[:BAUD]")
    p.add_argument("--output", choices=("torque", "rates"), default="torque",
                   help="torque: SET_ACTUATOR_CONTROL_TARGET (the full law); rates: SET_ATTITUDE_TARGET body rates")
    p.add_argument("--sysid", type=int, default=None, metavar="N",
                   help="fly the autopilot of MAVLink system N (default: the first autopilot heard, as "
                        "MAVSDK does); any other source on the link is counted and ignored, and a second "
                        "one claiming the vehicle's id before the arming is refused (exit 6)")
    p.add_argument("--signing-key", default=None, metavar="FILE")
    p.add_argument("--instance", type=int, default=None, metavar="I",
                   help="fly instance I of a multi-vehicle SITL: --connect where it sends (PX4: udpin 14540+I, "
                        "14549 from I = 10; ArduPilot: tcp 5762+10·I) and --sysid I+1 (docs/fleet.md)")
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default=None,
                   help="with --instance: whose port numbering (default px4)")
    _add_realtime(p, "busy-wait this long for telemetry before sleeping (gvac fly --lockstep: 2", "")
    p.add_argument("--mission", action="store_true",
                   help="fly the vehicle's mission (downloaded, flown as a smooth path, each item reported; "
                        "one it cannot fly is refused before arming, exit 2) instead of the scenario's reference")
    p.add_argument("--mission-speed", type=float, default=3.0, metavar="M/S",
                   help="--mission: the speed limit of its legs (default 3 m/s; an item's DO_CHANGE_SPEED "
                        "up to it)")
    p.add_argument("--setpoints", default=None, metavar="URL",
                   help="a second link (any --connect URL) on which a planner sends SET_POSITION_TARGET_LOCAL_NED, "
                        "flown by GVAC's position loop as PX4's offboard mode takes them (docs/offboard.md)")
    p.add_argument("--setpoints-timeout", type=float, default=0.5, metavar="S",
                   help="--setpoints: none for this long of the vehicle's time and it holds its position "
                        "(default 0.5 s, PX4's COM_OF_LOSS_T)")
    p.add_argument("--from-ground", action="store_true",
                   help="ArduPilot: fly the law from the ground after arming in GUIDED (as gvac sim "
                        "--autopilot ardupilot), not after a NAV_TAKEOFF hand-over")
    p.add_argument("--state-dir", default=None, metavar="DIR",
                   help="ArduPilot: where the original GUID_OPTIONS is kept while it is changed "
                        "(default ~/.local/state/gvac)")
    p.add_argument("--no-takeover", action="store_true",
                   help="refuse a vehicle found armed in the air (exit 4) instead of taking it over")
    p.add_argument("--command-deadline", type=float, default=10.0, metavar="S",
                   help="resend a command every 0.3 s until its COMMAND_ACK, for at most this long")
    p.add_argument("--on-stop", choices=("land", "hold", "none"), default="land",
                   help="SIGINT/SIGTERM in flight: ask the autopilot for its land (PX4 NAV_LAND, ArduCopter "
                        "LAND), its hold (AUTO.LOITER, LOITER) or nothing (its offboard-loss failsafe); "
                        "then exit 130/143 with the part flown")
    p.add_argument("--out", default="out/offboard")
    return p


def _add_bench_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("bench", help="every controller on every scenario, in process: figures and a report")
    p.add_argument("--out", default="out/bench")
    p.add_argument("--quick", action="store_true", help="3 scenarios instead of 9, no paths (under 2 minutes)")
    p.add_argument("--paths", action="store_true",
                   help="only the path presets (figure8, -fast, -wind, -mismatch): tuned, pid and geometric, "
                        "3-D position RMSE side by side (docs/paths.md)")
    p.add_argument("--docs", default=None, metavar="FILE",
                   help="the full run also writes its report here (e.g. docs/benchmarks.md); "
                        "without it nothing is written outside --out")
    _add_config_dir(p)
    p.add_argument("--no-progress", action="store_true")
    return p


def _add_campaign_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("campaign", help="a Monte Carlo campaign on Dask: runs.parquet and report.md")
    p.add_argument("file", metavar="FILE.yaml", help="the campaign file (config/campaign/quick.yaml)")
    p.add_argument("--out", required=True, metavar="DIR", help="results; an unfinished DIR is resumed")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a running Dask scheduler (tcp://HOST:8786); default: a local cluster")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local cluster (default: one per core)")
    _add_config_dir(p)
    p.add_argument("--no-progress", action="store_true")
    return p


def _add_fly_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("fly", help="the main job: SITL and offboard controller as two processes over UDP")
    _add_common(p)
    p.add_argument("--output", choices=("torque", "rates"), default="torque")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", action="store_true", default=True, help="deterministic (default)")
    clock.add_argument("--realtime", action="store_false", dest="lockstep")
    p.add_argument("--lockstep-wait", type=float, default=FLY_LOCKSTEP_WAIT_S, metavar="S",
                   help=f"lockstep: the SITL waits this long (wall) for a setpoint before it falls back to "
                        f"real time (default {FLY_LOCKSTEP_WAIT_S:g} s: fly watches the controller itself, so "
                        f"a stall of it on a busy machine keeps the run deterministic; gvac sitl: 0.5; with "
                        f"--formation the fleet's 0.5 s, this is not taken)")
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                   help="the SITL's personality (ardupilot: --output rates; the link is TCP SERIAL1)")
    p.add_argument("--port", type=int, default=None,
                   help="port of the offboard link (UDP for px4, TCP SERIAL1 for ardupilot); default "
                        "and 0: a free one, so that a vehicle on the default ports is never flown")
    p.add_argument("--impair", default=None, metavar="SPEC",
                   help='real time only: an impaired link between the two processes, e.g. '
                        '"loss=0.1,jitter=10ms" or "up:loss=0.2,down:delay=5ms" (keys: README)')
    p.add_argument("--seed", type=int, default=None, help="seed of the impairment (overrides seed= in SPEC)")
    p.add_argument("--vehicles", type=int, default=None, metavar="N",
                   help="with --formation: N vehicles (1 + its followers; a contradiction is refused)")
    p.add_argument("--formation", default=None, metavar="FILE",
                   help="fly a formation (preset name or YAML: a leader's scenario, followers' offsets): one "
                        "gvac sitl --vehicles N, one gvac offboard per vehicle, the relay (docs/fleet.md)")
    p.add_argument("--out", default="out/fly")
    return p




def _add_sitl_parser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("sitl", help="run the SITL plant as a PX4-like (or ArduCopter-like) MAVLink vehicle "
                       "(until stopped)")
    p.add_argument("--autopilot", choices=("px4", "ardupilot"), default="px4",
                   help="the personality on the wire (default px4; ardupilot: ArduCopter 4.5 over TCP "
                        "5760/5762 and UDP to --gcs, as sim_vehicle.py gives them)")
    p.add_argument("--serial0-port", type=int, default=UnsetInt(5760), metavar="PORT",
                   help="ardupilot: TCP SERIAL0 (a ground station; 0: any)")
    p.add_argument("--serial1-port", type=int, default=UnsetInt(5762), metavar="PORT",
                   help="ardupilot: TCP SERIAL1 (the companion computer: gvac offboard; 0: any)")
    p.add_argument("--instance", type=int, default=None, metavar="I",
                   help="instance I of a multi-vehicle SITL: its ports and system id I+1 as PX4's px4-rc.mavlink "
                        "(px4 -i I) and sim_vehicle.py -I I number them, spawned 2·I m east (docs/fleet.md)")
    p.add_argument("--vehicles", type=int, default=None, metavar="N",
                   help="N vehicles in this process, on instances I..I+N-1 (--instance I, default 0), one clock "
                        "(real time or --lockstep), one world: collisions and the minimum separation (docs/fleet.md)")
    p.add_argument("--offboard-ports", default=None, metavar="P,P,...",
                   help="with --vehicles: vehicle k's offboard link sends to the k-th port (the --offboard host), "
                        "and every vehicle's own ports are free ones (gvac fly --formation: links of its own)")
    p.add_argument("--scenario", default="paper", help="disturbances, noise, mismatch and seed of this scenario")
    p.add_argument("--vehicle", default="default")
    p.add_argument("--physics-rate", type=float, default=None, metavar="HZ")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", action="store_true", help="advance only when the setpoint arrives")
    clock.add_argument("--realtime", action="store_false", dest="lockstep", help="physics on the wall clock (default)")
    p.add_argument("--lockstep-wait", type=float, default=0.5, metavar="S",
                   help="lockstep: a partner silent this long (wall) sends the plant to real-time pacing, so that "
                        "the offboard-loss failsafe can act (default 0.5 s)")
    p.add_argument("--offboard", default=Unset("127.0.0.1:14540"), metavar="HOST:PORT",
                   help="where the offboard link sends (PX4: 14540)")
    p.add_argument("--offboard-local-port", type=int, default=UnsetInt(14580), metavar="PORT",
                   help="the offboard link's own port (PX4: 14580; 0: any)")
    p.add_argument("--gcs", default=Unset("127.0.0.1:14550"), metavar="HOST:PORT|off",
                   help="where the ground-station link sends (PX4: 14550)")
    p.add_argument("--gcs-local-port", type=int, default=UnsetInt(18570), metavar="PORT")
    p.add_argument("--loss-timeout", type=float, default=1.0, metavar="S",
                   help="offboard loss timeout (PX4 COM_OF_LOSS_T)")
    p.add_argument("--signing-key", default=None, metavar="FILE", help="MAVLink 2 signing key file")
    p.add_argument("--stats-out", default=None, metavar="FILE", help="write counters and latencies here on exit")
    p.add_argument("--max-time", type=float, default=None, metavar="S", help="stop at this sim time")
    p.add_argument("--verbose", action="store_true")
    _add_realtime(p, "lockstep: busy-wait this long for a setpoint before sleeping (gvac fly: 2", "--realtime: ")
    p.add_argument("--px4-version", default=None, metavar="X.Y.Z",
                   help="px4: the version AUTOPILOT_VERSION reports (default 1.13.3, the last PX4 that takes "
                        "SET_ACTUATOR_CONTROL_TARGET; the vehicle flies the same whatever it says)")
    p.add_argument("--refuse-message-interval", action="store_true",
                   help="ACK every SET_MESSAGE_INTERVAL with DENIED (and ignore REQUEST_DATA_STREAM): "
                        "the streams stay at the autopilot's default rates")
    _add_config_dir(p)
    return p
