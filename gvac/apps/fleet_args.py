"""``--instance I`` on the command line: ``gvac sitl`` and ``gvac offboard`` on instance I's
ports and system id (``sitl_plant.autopilot.instances``; docs/fleet.md).

- ``gvac sitl --instance I``: the options built from the other flags, moved to instance I's
  ports, system id and spawn point (``with_instance``). A port flag given with another value
  than its default contradicts the instance and is refused (the flag, its value and the
  instance's value named; exit 2), so that nobody believes a vehicle is where it is not.
- ``gvac offboard --instance I``: ``--connect`` defaults to where instance I's autopilot sends
  (PX4: udpin:0.0.0.0:14540+I, 14549 from I = 10; ArduPilot: tcp:127.0.0.1:5762+10·I, its
  SERIAL1), ``--sysid`` to I + 1. A ``--connect`` is taken with ``--instance`` when its port is
  one of the instance's own (PX4: 14540+I or 14549 where it sends, 14580+I where it listens —
  udpout there: PX4 answers the partner that writes to it; ArduPilot: SERIAL1 or SERIAL0);
  another port, a serial device, or a ``--sysid`` ≠ I + 1 is refused with one line (exit 2).
- ``gvac sitl --vehicles N [--instance I]``: N vehicles on instances I … I+N−1 in one process
  (``fleet_options``, ``run_fleet``: ``sitl_plant.autopilot.fleet``); any port flag is refused
  there (each vehicle is on its instance's ports), and each vehicle's log lines are headed by
  its system id.
"""
from __future__ import annotations

from dataclasses import replace

from mavlink_bridge.urls import UrlError, parse_url
from sitl_plant.autopilot.instances import MAX_INSTANCE, instance_ports, spawn_offset_ned, with_instance

from gvac.common.config import ConfigError

from gvac.apps.parser import Unset, UnsetInt

SITL_PORT_FLAGS = ("offboard", "offboard_local_port", "gcs", "gcs_local_port", "serial0_port", "serial1_port")


def given(value) -> bool:
    """Whether a flag was given (its parser default is marked ``Unset``)."""
    return not isinstance(value, (Unset, UnsetInt))


def _flag(dest: str) -> str:
    return "--" + dest.replace("_", "-")


def _hostport(pair) -> str:
    return "off" if pair is None else f"{pair[0]}:{pair[1]}"


def sitl_with_instance(args, options):
    """``options`` (SitlOptions) moved to ``args.instance`` (unchanged without one); a port flag
    given with another value than the instance's: ConfigError naming both."""
    if args.instance is None:
        return options
    try:
        moved = with_instance(options, args.instance)
    except ValueError as e:
        raise ConfigError(f"command line: --instance: {e}") from None
    ours = {"offboard": _hostport(moved.offboard_remote), "offboard_local_port": moved.offboard_local_port,
            "gcs": _hostport(moved.gcs_remote), "gcs_local_port": moved.gcs_local_port,
            "serial0_port": moved.serial0_port, "serial1_port": moved.serial1_port}
    for dest in SITL_PORT_FLAGS:
        value = getattr(args, dest)
        if given(value) and str(value) not in (str(ours[dest]), "off"):
            raise ConfigError(f"command line: {_flag(dest)} {value} contradicts --instance {args.instance} "
                              f"({options.autopilot}: {ours[dest]}); give one or the other")
    return moved


def describe_instance(options, instance: int) -> str:
    """The start-up line of an instance: its system id and spawn point."""
    east = spawn_offset_ned(instance)[1]
    return (f"[sitl] instance {instance}: system {options.system_id}, spawned {east:g} m east of "
            f"instance 0 (home {options.home[0]:.7f}, {options.home[1]:.7f}, {options.home[2]:.1f} m)")


def instance_connect(autopilot: str, instance: int) -> str:
    """The URL where instance ``instance``'s autopilot sends its companion computer's link."""
    p = instance_ports(autopilot, instance)
    if autopilot == "ardupilot":
        return f"tcp:127.0.0.1:{p.serial1_port}"
    return f"udpin:0.0.0.0:{p.offboard_remote_port}"


def _own_ports(autopilot: str, instance: int) -> set[int]:
    p = instance_ports(autopilot, instance)
    if autopilot == "ardupilot":
        return {p.serial1_port, p.serial0_port}
    return {p.offboard_remote_port, p.offboard_local_port}


def _port_of(url: str) -> int | None:
    """The port of a UDP/TCP connection URL (None: a serial device)."""
    device, kind, _ = parse_url(url)
    return None if kind == "serial" else int(device.rpartition(":")[2])


def offboard_instance(args) -> tuple[str, int | None]:
    """(connect URL, system id) of ``gvac offboard``: ``args.connect`` and ``args.sysid`` as
    given without ``--instance``; with it, instance I's, a contradiction refused (ConfigError)."""
    autopilot = getattr(args, "autopilot", None) or "px4"
    if args.instance is None:
        if autopilot != "px4":
            raise ConfigError(f"command line: --autopilot {autopilot}: only with --instance (whose "
                              "numbering of ports); without it the autopilot is told by its HEARTBEAT")
        return args.connect, args.sysid
    try:
        ports = instance_ports(autopilot, args.instance)
    except ValueError as e:
        raise ConfigError(f"command line: --instance: {e}") from None
    me = f"--instance {args.instance} ({autopilot}: system {ports.system_id}"
    if args.sysid is not None and args.sysid != ports.system_id:
        raise ConfigError(f"command line: --sysid {args.sysid} contradicts {me}); give one or the other")
    url = instance_connect(autopilot, args.instance)
    if given(args.connect):
        try:
            port = _port_of(args.connect)
        except UrlError as e:
            raise ConfigError(f"command line: --connect: {e}") from None
        own = sorted(_own_ports(autopilot, args.instance))
        if port not in own:
            raise ConfigError(f"command line: --connect {args.connect} contradicts {me}, ports "
                              f"{' or '.join(map(str, own))}); give one or the other")
        url = args.connect
    return url, ports.system_id


def fleet_options(args, options) -> list:
    """``gvac sitl --vehicles N [--instance I]``: the N vehicles' options (instances I … I+N−1);
    a port flag or a count out of range refused (ConfigError)."""
    first, n = args.instance or 0, args.vehicles
    if not isinstance(n, int) or not 1 <= n <= MAX_INSTANCE + 1 - first:
        raise ConfigError(f"command line: --vehicles {n}: 1 to {MAX_INSTANCE + 1 - first} from instance {first}")
    if getattr(args, "offboard_ports", None) is not None:
        return own_ports_options(args, options, first, n)
    for dest in SITL_PORT_FLAGS:
        value = getattr(args, dest)
        if given(value) and value != "off":
            raise ConfigError(f"command line: {_flag(dest)} {value}: with --vehicles each vehicle is on its "
                              "instance's ports; give --instance for the first")
    return [replace(with_instance(options, first + k), stats_out=None) for k in range(n)]


def own_ports_options(args, options, first: int, n: int) -> list:
    """``--vehicles N --offboard-ports P0,…``: vehicle k on instance first + k's system id and
    spawn point, its offboard link sending to (the --offboard host, P_k), its own offboard and
    ground ports free ones (bound 0), its ground link to ``--gcs`` (or off); no instance port
    is used (``gvac fly --formation``: links nobody else holds)."""
    text = args.offboard_ports
    try:
        ports = [int(x) for x in text.split(",")]
    except ValueError:
        raise ConfigError(f"command line: --offboard-ports {text}: expected N ports, comma-separated") from None
    if len(ports) != n or not all(0 < p < 65536 for p in ports):
        raise ConfigError(f"command line: --offboard-ports {text}: expected {n} ports (one per vehicle), 1 to 65535")
    for dest in ("offboard_local_port", "gcs_local_port", "serial0_port", "serial1_port"):
        if given(getattr(args, dest)):
            raise ConfigError(f"command line: {_flag(dest)}: with --offboard-ports every vehicle's own ports are free ones")
    if options.autopilot != "px4":
        raise ConfigError("command line: --offboard-ports: the px4 personality only (UDP offboard links)")
    host = options.offboard_remote[0]
    return [replace(with_instance(options, first + k), stats_out=None, offboard_remote=(host, ports[k]),
                    offboard_local_port=0, gcs_local_port=0, gcs_remote=options.gcs_remote)
            for k in range(n)]


def _said_by(system_id: int):
    """A vehicle's log in a fleet: each line headed by its system id."""
    def say(*parts, **kw):
        print(f"[system {system_id}]", *parts, **kw)
    return say


def instance_plant(vehicle, scen, rate_hz: float, instance: int):
    """Instance I's plant: the scenario's noise, turbulence and dispersions drawn from its seed
    + I, so that a fleet's vehicles are not clones and vehicle I flies the same alone and in a
    fleet (instance 0: the scenario's own seed); its disturbance clock starts at its first
    arming."""
    import dataclasses

    from gvac.sim.flight import make_plant
    plant = make_plant(vehicle, dataclasses.replace(scen, seed=scen.seed + instance), rate_hz)
    plant.disturbance_t0 = float("inf")
    return plant


def run_fleet(args, options, new_plant) -> int:
    """Build the fleet (``new_plant(instance)``: that vehicle's plant) and run it until SIGINT/SIGTERM."""
    import signal

    from sitl_plant.autopilot.fleet import Fleet
    from sitl_plant.autopilot.server import SitlServer

    servers = []
    try:
        for opts in fleet_options(args, options):
            servers.append(SitlServer(new_plant(opts.system_id - 1), opts, log=_said_by(opts.system_id)))
    except OSError as e:
        for srv in servers:
            srv.close()
        raise ConfigError(f"command line: cannot open the fleet's ports: {e.strerror or e}") from None
    fleet = Fleet(servers, stats_out=options.stats_out)

    def stop(signum, frame):
        fleet.stop = True
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    fleet.run()
    return 0
