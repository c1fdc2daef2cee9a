"""``gvac fly --vehicles N --formation FILE``: a formation flown over MAVLink (docs/fleet.md,
"Formations").

It starts one ``gvac sitl --vehicles N`` (instances 0 … N−1: system ids 1 … N, vehicle k
spawned 2·k m east), one ``gvac offboard`` per vehicle — the leader (vehicle 0) flies the
leader's scenario; follower k flies ``--setpoints`` (a hover over its take-off point until the
first one) — and the formation relay (``gvac.offboard.formation_relay``, in this process, a
thread) between the vehicles' ground links and the followers' setpoint links.

SAFETY: no instance or default port is used. Every link is this run's own: the relay's
ground socket is bound (a free port) before the SITL starts, and the SITL is given it and the
controllers' ports (``--offboard-ports``, each a free port the controller then binds: one
taken meanwhile by a stranger fails that controller at bind, and the run stops), its own ports
free ones. Each controller locks onto its system id (``--sysid``).

Decisions: ``--lockstep-wait`` is the SITL's 0.5 s, not ``gvac fly``'s 1 s: a controller killed
mid-flight stalls every vehicle's lockstep for that long, and a controller calls its telemetry
stale after 1.5 s of wall time. ``--impair SPEC`` (real time) is put on every controller's
link to its vehicle and on every relay → follower link (an impairment proxy each); the ground
links (vehicles → relay) are not impaired (one socket hears them all: a proxy answers one peer).
Stopping: SIGINT (Ctrl-C; the children run in their own process groups) sends each controller
SIGTERM (each lands: its ``--on-stop land``), then the SITL; if ``gvac fly`` dies, the kernel
sends the children SIGTERM (PR_SET_PDEATHSIG, as ``gvac fly`` alone). A controller that does not
finish within the budget is stopped and counted as failed (124).
Out: ``OUT/vehicle-k/`` (each controller's log.csv, metrics.json, offboard.log), ``OUT/sitl.log``,
``OUT/sitl_stats.json`` and ``OUT/metrics.json`` (``formation_report``).
"""
from __future__ import annotations

import subprocess
import sys
import threading
from dataclasses import replace
from pathlib import Path

from impair import ImpairmentProxy

from gvac.common import config
from gvac.common.config import ConfigError
from gvac.common.formation import check_floor, load_formation
from gvac.common.scenario import start_altitude_m, trajectory_of
from gvac.offboard.formation_link import RelayLinks, run_relay
from gvac.offboard.formation_relay import Relay, envelope_of

from gvac.apps.fly import child_setup, free_port, impairment_of, stop_child
from gvac.apps.formation_report import report

FOLLOWER_EXTRA_S = 5.0         # a follower flies this much longer than the leader: it sees the leader go
SITL_LOCKSTEP_WAIT_S = 0.5


def lowest_altitude_m(path, step_s: float = 0.02) -> float:
    """The lowest altitude [m above home] of a leader's reference path, sampled every ``step_s``."""
    n = max(1, int(path.duration_s / step_s))
    return min(-path.at(k * path.duration_s / n).p_ned_m[2] for k in range(n + 1))


def follower_scenario(out: Path, leader, offset_z: float, k: int) -> Path:
    """Follower k's scenario: a hover over its take-off point at the leader's starting altitude
    (less the offset's down), as long as the leader's flight plus FOLLOWER_EXTRA_S."""
    alt = max(0.3, start_altitude_m(leader) - offset_z)
    path = out / f"vehicle-{k}" / "follower.yaml"
    path.write_text(f"extends: hover\nduration_s: {leader.duration_s + FOLLOWER_EXTRA_S!r}\n"
                    f"settle_after_s: {leader.settle_after_s!r}\nreference: {{altitude_m: {alt!r}}}\n")
    return path


class Links:
    """Every port of the run: offboard ports (the controllers bind them), setpoint ports, the
    proxies in front of them when impaired, and the relay's sockets."""

    def __init__(self, n: int, impairment):
        self.offboard = [free_port() for _ in range(n)]
        self.setpoints = {k: free_port() for k in range(1, n)}
        self.proxies = []
        sitl_to, relay_to = list(self.offboard), dict(self.setpoints)
        if impairment is not None:
            # each link its own draws (seed + its index): links that lose the same datagrams at
            # the same moments would be one link, not 2N − 1
            def seeded(i):
                return replace(impairment, seed=impairment.seed + i)
            for k in range(n):
                self.proxies.append(ImpairmentProxy(seeded(k), ("127.0.0.1", self.offboard[k])).start())
                sitl_to[k] = self.proxies[-1].listen_port
            for k in relay_to:
                self.proxies.append(ImpairmentProxy(seeded(n + k), ("127.0.0.1", self.setpoints[k])).start())
                relay_to[k] = self.proxies[-1].listen_port
        self.sitl_to = sitl_to
        self.relay = RelayLinks({k + 1: ("127.0.0.1", p) for k, p in relay_to.items()})

    def close(self) -> None:
        self.relay.close()
        for p in self.proxies:
            p.stop()


def commands(args, form, leader, out: Path, links: Links) -> tuple[list, list]:
    """The SITL's command line and each controller's."""
    n, mode = form.vehicles, "--lockstep" if args.lockstep else "--realtime"
    common = ["--vehicle", str(args.vehicle)] + (["--physics-rate", str(args.physics_rate)] if args.physics_rate else [])
    sitl = [sys.executable, "-m", "gvac", "sitl", mode, "--vehicles", str(n), "--scenario", form.leader_scenario,
            *common, "--offboard", f"127.0.0.1:{links.sitl_to[0]}", "--offboard-ports", ",".join(map(str, links.sitl_to)),
            "--gcs", f"127.0.0.1:{links.relay.port}", "--stats-out", str(out / "sitl_stats.json"),
            "--lockstep-wait", str(SITL_LOCKSTEP_WAIT_S)]
    offs = []
    for k in range(n):
        scen = form.leader_scenario if k == 0 else str(follower_scenario(out, leader, form.followers[k - 1].offset_m[2], k))
        cmd = [sys.executable, "-m", "gvac", "offboard", "--scenario", scen, *common, "--controller", str(args.controller),
               "--output", args.output, "--connect", f"udpin:127.0.0.1:{links.offboard[k]}", "--sysid", str(k + 1),
               "--out", str(out / f"vehicle-{k}")]
        if k:
            cmd += ["--setpoints", f"udpin:127.0.0.1:{links.setpoints[k]}",
                    "--setpoints-timeout", str(form.leader_timeout_s)]
        if args.control_rate:
            cmd += ["--control-rate", str(args.control_rate)]
        offs.append(cmd)
    return sitl, offs


def relay_thread(relay, links, stop) -> None:
    """The relay's loop; an error in it is said and kept (``relay.error``: the run then fails),
    not lost with its thread (the followers hold without it)."""
    try:
        run_relay(relay, links, stop)
    except Exception as e:             # noqa: BLE001 — whatever it was, the run must not pass
        relay.error = f"{type(e).__name__}: {e}"
        print(f"gvac fly: error: the formation relay stopped: {relay.error}", file=sys.stderr, flush=True)


def run_all(sitl_cmd, off_cmds, out: Path, relay, links, budget_s: float) -> tuple[list, int]:
    """The SITL, the relay and the controllers; each controller's exit status."""
    stop = threading.Event()
    thread = threading.Thread(target=relay_thread, args=(relay, links.relay, stop), daemon=True)
    thread.start()
    logs, procs = [], []
    with open(out / "sitl.log", "w") as sitl_log:
        sitl = subprocess.Popen(sitl_cmd, stdout=sitl_log, stderr=subprocess.STDOUT, preexec_fn=child_setup(None))
        try:
            for k, cmd in enumerate(off_cmds):
                logs.append(open(out / f"vehicle-{k}" / "offboard.log", "w"))
                procs.append(subprocess.Popen(cmd, stdout=logs[-1], stderr=subprocess.STDOUT,
                                              preexec_fn=child_setup(None)))
            rcs = wait_all(procs, budget_s)
        except KeyboardInterrupt:
            rcs = [130] * len(off_cmds)
        finally:
            for p in procs:
                stop_child(p, 10.0)
            stop_child(sitl, 10.0)
            stop.set()
            thread.join(timeout=5.0)
            for f in logs:
                f.close()
    return rcs, sitl.returncode


def wait_all(procs, budget_s: float) -> list:
    import time
    end, rcs = time.monotonic() + budget_s, []
    for p in procs:
        try:
            rcs.append(p.wait(timeout=max(0.1, end - time.monotonic())))
        except subprocess.TimeoutExpired:
            print(f"gvac fly: error: a controller did not finish within {budget_s:.0f} s", file=sys.stderr)
            stop_child(p, 5.0)
            rcs.append(124)
    return rcs


def fly_formation(args) -> int:
    form = load_formation(args.formation, args.vehicles)
    if getattr(args, "autopilot", "px4") != "px4":
        raise ConfigError("--formation: the px4 personality only (the relay speaks to UDP links)")
    if args.port:
        raise ConfigError("--formation: --port is not taken: every link of a formation is a free port")
    leader = config.load("scenario", form.leader_scenario)
    check_floor(form.followers, lowest_altitude_m(trajectory_of(leader)), form.source)
    args.scenario = form.leader_scenario
    config.load_setup(args)                       # the vehicle and controller checked before any process
    impairment = impairment_of(args)
    out = Path(args.out)
    for k in range(form.vehicles):
        (out / f"vehicle-{k}").mkdir(parents=True, exist_ok=True)
        for stale in ("metrics.json", "log.csv"):
            (out / f"vehicle-{k}" / stale).unlink(missing_ok=True)
    for stale in ("metrics.json", "sitl_stats.json"):
        (out / stale).unlink(missing_ok=True)
    links = Links(form.vehicles, impairment)
    envelope = envelope_of(trajectory_of(leader))
    relay = Relay(1, {k + 1: f for k, f in enumerate(form.followers, start=1)},
                  say=lambda *a: print(*a, flush=True), envelope=envelope)
    try:
        sitl_cmd, off_cmds = commands(args, form, leader, out, links)
        print(f"gvac fly: formation of {form.vehicles} ({form.source}), {'lockstep' if args.lockstep else 'real time'}; "
              f"relay on udp 127.0.0.1:{links.relay.port}" + (f"; every controller and setpoint link through "
                                                              f"{impairment.text}" if impairment else ""), flush=True)
        budget = 180.0 + (3.0 if not args.lockstep else 2.0) * (leader.duration_s + FOLLOWER_EXTRA_S) * form.vehicles
        rcs, sitl_rc = run_all(sitl_cmd, off_cmds, out, relay, links, budget)
        proxies = [p.stats() for p in links.proxies]
    finally:
        links.close()
    return report(form, leader, out, rcs, sitl_rc, relay, proxies)
