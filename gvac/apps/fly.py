"""``gvac fly``: the SITL and the offboard controller as two processes over loopback UDP.

It starts ``gvac sitl`` (lockstep or real time) and ``gvac offboard`` on one link of their
own — a free port unless ``--port`` is given, so that a SITL or PX4 left running on the
default ports is never the vehicle flown — waits for the controller to fly the scenario,
land and see the disarm, stops the SITL with SIGTERM, and merges the SITL's transport
figures into ``DIR/metrics.json``.

Stopping: SIGINT or SIGTERM to ``gvac fly`` (a supervisor, ``kill -INT``, an IDE's stop
button or Ctrl-C) is passed to the offboard controller as SIGINT, which ends its flight as
it does on its own SIGINT; then the SITL is stopped, ``metrics.json`` says
``"interrupted": true``, one line is printed and the exit status is 128 + the signal (130
for SIGINT, 143 for SIGTERM). The children run in their own process group (a terminal's
Ctrl-C reaches ``gvac fly`` alone, which stops them in order) and are sent SIGTERM by the
kernel if ``gvac fly`` itself dies (PR_SET_PDEATHSIG).
"""
from __future__ import annotations

import ctypes
import json
import os
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass, replace
from pathlib import Path

from impair import ImpairmentError, ImpairmentProxy, parse_impairment

from gvac.common.config import ConfigError, load_setup
from gvac.common.metrics import write_json


PR_SET_PDEATHSIG = 1          # linux/prctl.h
STOP_WAIT_S = 30.0            # after a stop signal: how long the offboard controller may take to land


def child_setup(core: int | None):
    """A preexec_fn for a child: its own process group, SIGTERM when ``gvac fly`` dies, and
    pinned to ``core`` where the OS allows it (``core`` None: not pinned). Two processes in
    lockstep ping-pong wake each other every period; on separate cores neither waits for the
    other to be scheduled off its core (measured: ≈ 8× → ≈ 10× real time). Pinned in lockstep
    only: in real time a pinned process cannot dodge a busy core."""
    n = os.cpu_count() or 1

    def setup():
        os.setpgid(0, 0)
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        except (OSError, AttributeError):
            pass
        if core is not None and n >= 2 and hasattr(os, "sched_setaffinity"):
            try:
                os.sched_setaffinity(0, {core % n})
            except OSError:
                pass
    return setup


def free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def impairment_of(args):
    """The --impair spec (None without one); refused with --lockstep, where a delay would only
    stretch wall time (the plant waits for every setpoint)."""
    text = getattr(args, "impair", None)
    if text is None:
        return None
    if getattr(args, "autopilot", "px4") == "ardupilot":
        raise ConfigError("--impair works on the UDP offboard link (PX4); the ArduPilot personality's "
                          "companion link is TCP (SERIAL1), which does not lose or reorder")
    if args.lockstep:
        raise ConfigError("--impair needs --realtime: in lockstep the plant waits for every "
                          "setpoint, so delay and loss would not reach the physics")
    try:
        spec = parse_impairment(text)
    except ImpairmentError as e:
        raise ConfigError(f"--impair: {e}") from None
    seed = getattr(args, "seed", None)
    return spec if seed is None else replace(spec, seed=seed)


@dataclass
class Plan:
    """What ``gvac fly`` starts: the two command lines and the link between them."""
    sitl_cmd: list
    off_cmd: list
    port: int
    sitl_target: int
    ardupilot: bool
    mode: str


def link_port(args, ap: bool) -> int:
    """The offboard link's port: ``--port`` if given (0: a free one), else a free one."""
    if args.port:
        return args.port
    return free_port(socket.SOCK_STREAM if ap else socket.SOCK_DGRAM)


def plan(args, out: Path, port: int, sitl_target: int, ap: bool) -> Plan:
    mode = "--lockstep" if args.lockstep else "--realtime"
    wait = ["--lockstep-wait", str(args.lockstep_wait)] if args.lockstep else []
    spin = ["--spin-ms", "2"] if args.lockstep and (os.cpu_count() or 1) >= 2 else []
    common = ["--scenario", str(args.scenario), "--vehicle", str(args.vehicle)]
    if args.physics_rate:
        common += ["--physics-rate", str(args.physics_rate)]
    links = (["--autopilot", "ardupilot", "--serial1-port", str(port), "--serial0-port", "0"] if ap else
             ["--offboard", f"127.0.0.1:{sitl_target}", "--offboard-local-port", "0"])
    sitl_cmd = [sys.executable, "-m", "gvac", "sitl", mode, *common, *links,
                "--gcs", "127.0.0.1:14550", "--gcs-local-port", "0",
                "--stats-out", str(out / "sitl_stats.json"), *spin, *wait]
    url = f"tcp:127.0.0.1:{port}" if ap else f"udpin:127.0.0.1:{port}"
    off_cmd = [sys.executable, "-m", "gvac", "offboard", *common, "--controller", str(args.controller),
               "--output", args.output, "--connect", url, "--out", str(out), *spin]
    if ap:
        off_cmd += ["--state-dir", str(out / "state")]
    if args.control_rate:
        off_cmd += ["--control-rate", str(args.control_rate)]
    return Plan(sitl_cmd, off_cmd, port, sitl_target, ap, mode)


class Stop:
    """SIGINT / SIGTERM while the children run: remembered, and passed to the offboard
    controller as SIGINT (it lands the vehicle and writes the part flown)."""

    def __init__(self):
        self.signum = None
        self.child = None

    def __call__(self, signum, frame):
        if self.signum is not None:
            return                  # once: a second SIGINT would cut the controller's landing short
        self.signum = signum
        self.forward()

    def forward(self):
        if self.child is not None and self.child.poll() is None:
            self.child.send_signal(signal.SIGINT)

    def install(self):
        return {s: signal.signal(s, self) for s in (signal.SIGINT, signal.SIGTERM)}


def stop_child(proc, timeout_s: float) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def run_children(p: Plan, out: Path, budget_s: float, stop: Stop):
    """Run the SITL and the offboard controller; (offboard exit status, SITL process)."""
    lock = p.mode == "--lockstep"
    with open(out / "sitl.log", "w") as sitl_log:
        sitl = subprocess.Popen(p.sitl_cmd, stdout=sitl_log, stderr=subprocess.STDOUT,
                                preexec_fn=child_setup(0 if lock else None))
        try:
            if stop.signum is not None:          # stopped while the SITL started: fly nothing
                return 128 + stop.signum, sitl
            off = subprocess.Popen(p.off_cmd, preexec_fn=child_setup(1 if lock else None))
            stop.child = off
            if stop.signum is not None:          # a signal while it started: passed on now
                stop.forward()
            try:
                rc = off.wait(timeout=budget_s)
            except subprocess.TimeoutExpired:
                if stop.signum is None:
                    print(f"gvac fly: error: the offboard controller did not finish within {budget_s:.0f} s",
                          file=sys.stderr)
                stop_child(off, 5.0)
                rc = 124
            if stop.signum is not None and off.poll() is None:
                rc = off.wait(timeout=STOP_WAIT_S)
        finally:
            if stop.child is not None:
                stop_child(stop.child, STOP_WAIT_S if stop.signum else 5.0)
            stop_child(sitl, 10.0)
    return rc, sitl


def transport_of(stats: dict, args, scen, wall) -> dict:
    return {
        "mode": stats["mode"], "output": args.output, "cycles": stats["cycles"],
        "late_or_missing_setpoints": stats["late_or_missing_setpoints"],
        "latency_ms_p50": stats["latency_ms_p50"], "latency_ms_p99": stats["latency_ms_p99"],
        "real_time_factor": scen.duration_s / wall if wall else None,
        "rejected_messages": stats["rejected"],
        "lockstep_fallbacks": stats["lockstep_fallbacks_in_flight"],     # while armed (docs/law.md)
        "setpoints": {k: stats["counters"][k] for k in ("setpoints_applied", "reordered", "duplicate",
                                                        "from_future")},
    }


def print_transport(metrics: dict, impaired: bool) -> None:
    t = metrics["transport"]
    print(f"transport: {t['mode']}, {t['cycles']} cycles, {t['late_or_missing_setpoints']} late or missing, "
          f"latency p50 {t['latency_ms_p50']:.3f} ms, p99 {t['latency_ms_p99']:.3f} ms, "
          f"{t['real_time_factor']:.1f}× real time")
    sp = t["setpoints"]
    print(f"setpoints: {sp['setpoints_applied']} applied, {sp['reordered']} not applied (a newer one had "
          f"arrived), {sp['duplicate']} duplicates, {sp['from_future']} stamped in the future")
    dc = metrics.get("link", {}).get("delay_compensation", {})
    if dc.get("horizon_ms_mean") is not None:
        print(f"delay compensated ({dc['setting']}): mean {dc['horizon_ms_mean']:.2f} ms, "
              f"p90 {dc['horizon_ms_p90']:.2f} ms")
    if impaired:
        for d in ("down", "up"):
            c = t["impairment"][d]
            mean = "—" if c["delay_ms_mean"] is None else f"{c['delay_ms_mean']:.2f} ms"
            print(f"impairment {d:4s}: {c['received']} datagrams, {c['dropped']} dropped, "
                  f"{c['duplicated']} duplicated, {c['reordered']} held back; mean delay {mean}")


def mark_interrupted(out: Path, signum: int, rc: int) -> int:
    """metrics.json says the flight was interrupted (written if the controller left none)."""
    path = out / "metrics.json"
    metrics = json.loads(path.read_text()) if path.is_file() else {}
    metrics["interrupted"] = True
    write_json(path, metrics)
    name = signal.Signals(signum).name
    print(f"gvac fly: stopped by {name}: the offboard controller exited with {rc}; "
          f"what was flown is in {out}", file=sys.stderr)
    return 128 + signum


def fly(args) -> int:
    _, _, scen = load_setup(args)          # fail early, before any process
    impairment = impairment_of(args)
    ap = getattr(args, "autopilot", "px4") == "ardupilot"
    if ap and args.output != "rates":
        raise ConfigError("--autopilot ardupilot needs --output rates: ArduPilot has no torque input")
    from gvac.offboard.node import OffboardOptions
    from gvac.offboard.supervise import LOCKSTEP_PATIENCE
    patience = OffboardOptions().stale_timeout_s * LOCKSTEP_PATIENCE
    if not 0.0 < args.lockstep_wait < patience:
        raise ConfigError(f"command line: --lockstep-wait: must be > 0 s and below the controller's lockstep "
                          f"patience {patience:g} s (docs/law.md), got {args.lockstep_wait}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("metrics.json", "sitl_stats.json", "flight.ulg"):   # a previous flight's: not this one's
        (out / stale).unlink(missing_ok=True)
    port = link_port(args, ap)
    proxy = None
    sitl_target = port
    if impairment is not None:
        proxy = ImpairmentProxy(impairment, ("127.0.0.1", port)).start()
        sitl_target = proxy.listen_port
    p = plan(args, out, port, sitl_target, ap)
    print(f"gvac fly: SITL ({'ArduPilot' if ap else 'PX4'}, {p.mode[2:]}) and offboard controller ({args.output}) "
          f"on {'tcp' if ap else 'udp'} 127.0.0.1:{port}"
          + (f", through the impairment proxy on {sitl_target} ({impairment.text})" if proxy else ""))
    # the flight itself, plus time for the hand-shake and landing; real time is 1:1
    budget = 120.0 + (3.0 if not args.lockstep else 1.0) * scen.duration_s
    stop = Stop()
    previous = stop.install()
    try:
        rc, sitl = run_children(p, out, budget, stop)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        if proxy is not None:
            proxy.stop()
    if stop.signum is not None:
        return mark_interrupted(out, stop.signum, rc)
    if rc != 0:
        print(f"gvac fly: the offboard controller exited with {rc}; SITL output in {out}/sitl.log",
              file=sys.stderr)
        return rc
    return report(args, scen, out, sitl, proxy)


def report(args, scen, out: Path, sitl, proxy) -> int:
    """The SITL's transport figures merged into metrics.json, and printed."""
    stats_path, metrics_path = out / "sitl_stats.json", out / "metrics.json"
    if sitl.returncode != 0 or not stats_path.is_file():
        print(f"gvac fly: error: the SITL exited with {sitl.returncode} (see {out}/sitl.log)", file=sys.stderr)
        return 1
    stats = json.loads(stats_path.read_text())
    metrics = json.loads(metrics_path.read_text())
    metrics["transport"] = transport_of(stats, args, scen, metrics.get("wall_time_s"))
    if proxy is not None:
        metrics["transport"]["impairment"] = proxy.stats()
    write_json(metrics_path, metrics)
    print_transport(metrics, proxy is not None)
    return 0
