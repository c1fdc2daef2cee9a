"""The cost per vehicle (issue 21, item 4): N vehicles in one ``gvac sitl --vehicles N``, each
flown by its own ``gvac offboard`` process over real UDP; prints measured figures, asserts nothing.

    python bench/bench_fleet.py [--json FILE] [--sizes 1,5,10,25,50] [--seconds S]
                                [--realtime-rule RTF] [--profile-n N] [--crc-ab PAIRS] [--lockstep-only]

For each N, on instances 20 … 20+N−1 (other sessions' fleet tests use 0–11), each controller
``--connect udpout:127.0.0.1:14580+I`` (the vehicle's own bound port: nobody binds the shared
14549), ``--no-realtime-priority``, ``--spin-ms 0`` (the default: no busy wait):
1. The N controllers start first and wait for their autopilot's HEARTBEAT (their imports done);
   then the SITL starts (its default ``--lockstep-wait`` 0.5 s) with ``--max-time``
   0.5 + S (the arming at 0.5 s, then S s of the article's scenario, whose duration is set longer
   so that no controller lands first). The window measured runs from the moment the last
   controller prints "flying the scenario from t=X s" (its start sequence and every other's
   done) to the SITL's exit at ``--max-time``. From then on every vehicle steps on the one clock,
   so each flies the same simulated seconds in the window: the last one's ``sim_time_s`` (its
   ``--stats-out``) − X.
   - ``sitl_cpu_s_per_vehicle_s``: the SITL's user + system CPU in the window (os.wait4's
     rusage at its exit less /proc/PID/stat at the window's start) / (N × the window's
     simulated seconds);
   - ``controller_cpu_s_per_vehicle_s``: the N controllers' CPU in the window (/proc/PID/stat
     at its start and at the SITL's exit), summed, / the same;
   - ``lockstep_rtf``: the window's simulated seconds / its wall seconds.
   A lockstep run in which a vehicle fell back to real time (its controller did not answer a
   sample within the wait: ``lockstep_missed``) or a controller gave up (telemetry stale) is
   degraded: it is flown once more, and both are reported (``lockstep_runs_degraded``).
2. Real time, where it fits: the same flight with ``--realtime`` when the lockstep run gave
   ``lockstep_rtf`` ≥ ``--realtime-rule`` (1.2 by default: 20 % margin); else null. Its window
   starts as in lockstep and the SITL is stopped (SIGTERM) S s of wall time later (the start
   sequence ran on the wall clock: its simulated length is not known in advance).
   ``realtime_late_fraction_max``: the worst vehicle's late or missing setpoints / its cycles
   (the SITL's counters).
3. The MAVLink encode/decode share at N = ``--profile-n`` (10): the SITL and controller 0 run
   under cProfile with ``time.process_time`` as its timer (CPU, not wall: the other sessions'
   load does not count), and the share of their flight loop's CPU (``Fleet.run``,
   ``OffboardNode.run``) spent inside pymavlink's encoder (``pack``, ``*_encode``) and decoder
   (``parse_buffer``, ``parse_char``, ``decode``). cProfile's own cost per call inflates every
   function; the shares are of the profiled run.
4. The CRC A/B at the same N (``--crc-ab PAIRS``, 2): lockstep runs alternated, pymavlink with
   the ``fastcrc`` package (which pymavlink 2.4.x uses when it imports) and with its pure-Python
   fallback (``fastcrc`` hidden from the children by a package of that name that fails to
   import, first on their PYTHONPATH). tests/test_bench_fleet.py: the same bytes on the wire.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pstats
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import cpu_name, utc_now

ROOT = Path(__file__).resolve().parent.parent
FIRST_INSTANCE = 20
TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")
ARM_S = 0.5                        # the controller arms at 0.5 s of sim time (its start sequence)
STARTUP_TIMEOUT_S = 300.0
FLYING = re.compile(r"flying the scenario from t=([\d.]+) s")
RETRIES = 1                        # a degraded lockstep run is flown once more (both reported)
ENCODE = ("pack", "_pack")         # and every ``*_encode``
DECODE = ("parse_buffer", "parse_char", "decode", "__parse_char_legacy", "_MAVLink__parse_char_legacy")


# --------------------------------------------------------------------------- processes
def proc_cpu_s(pid: int) -> float:
    """User + system CPU [s] of a live process, from /proc/PID/stat (10 ms ticks)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) * TICK_S


def wait_for_text(path: Path, text: str, proc: subprocess.Popen, deadline: float) -> None:
    """Until ``path`` (a process's output) holds ``text``; its exit or the deadline: RuntimeError."""
    while text not in path.read_text(errors="replace"):
        if proc.poll() is not None or time.monotonic() > deadline:
            tail = path.read_text(errors="replace")[-2000:]
            raise RuntimeError(f"{path.name}: no {text!r} (exit {proc.poll()}):\n{tail}")
        time.sleep(0.02)


def wait4(proc: subprocess.Popen, deadline: float) -> tuple[float, float]:
    """Reap ``proc``: (its user + system CPU [s] from os.wait4's rusage, the wall time of its exit)."""
    while True:
        pid, status, ru = os.wait4(proc.pid, os.WNOHANG)
        if pid == proc.pid:
            proc.returncode = os.waitstatus_to_exitcode(status)
            return ru.ru_utime + ru.ru_stime, time.monotonic()
        if time.monotonic() > deadline:
            raise RuntimeError(f"pid {proc.pid}: not done by the deadline")
        time.sleep(0.005)


def python_cmd(profile_to: Path | None) -> list[str]:
    """``python -m gvac``, or the same under this script's CPU-timed cProfile."""
    if profile_to is None:
        return [sys.executable, "-m", "gvac"]
    return [sys.executable, str(Path(__file__).resolve()), "--profile-child", str(profile_to), "--"]


def profile_child(out: str, argv: list[str]) -> None:
    """Run ``gvac ARGV`` under cProfile timed by process CPU; the profile written on any exit."""
    import cProfile
    import runpy
    sys.argv = ["gvac", *argv]
    sys.path.insert(0, str(ROOT))
    prof = cProfile.Profile(time.process_time)
    try:
        prof.runcall(runpy.run_module, "gvac", run_name="__main__", alter_sys=True)
    except SystemExit:
        pass
    finally:
        prof.dump_stats(out)


# --------------------------------------------------------------------------- one fleet
def child_env(slow_crc: bool, tmp: Path) -> dict:
    """The children's environment; ``slow_crc``: ``fastcrc`` hidden (a package of that name that
    fails to import, first on PYTHONPATH), so that pymavlink falls back to its pure-Python CRC."""
    env = dict(os.environ)
    if slow_crc:
        stub = tmp / "no_fastcrc" / "fastcrc"
        stub.mkdir(parents=True, exist_ok=True)
        (stub / "__init__.py").write_text('raise ImportError("fastcrc hidden by bench_fleet.py --crc-ab")\n')
        env["PYTHONPATH"] = os.pathsep.join([str(stub.parent), env.get("PYTHONPATH", "")])
    return env


def start_controllers(tmp: Path, n: int, scen: Path, profile_to: Path | None, env: dict) -> list:
    ctls = []
    for k in range(n):
        inst = FIRST_INSTANCE + k
        log = tmp / f"ctl_{inst}.log"
        cmd = python_cmd(profile_to if k == 0 else None) + [
            "offboard", "--instance", str(inst), "--connect", f"udpout:127.0.0.1:{14580 + inst}",
            "--scenario", str(scen), "--out", str(tmp / f"o{inst}"), "--no-realtime-priority", "--on-stop", "none"]
        with open(log, "w") as f:
            ctls.append((subprocess.Popen(cmd, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT, env=env), log))
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    for proc, log in ctls:
        wait_for_text(log, "waiting for an autopilot HEARTBEAT", proc, deadline)
    return ctls


def stop_controllers(ctls: list, keep_first: bool) -> None:
    """SIGKILL every controller (the first SIGTERMed and waited for when it is profiled)."""
    for k, (proc, _) in enumerate(ctls):
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM if keep_first and k == 0 else signal.SIGKILL)
    for proc, _ in ctls:
        try:
            proc.wait(timeout=120)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def all_flying(ctls: list, sitl: subprocess.Popen) -> tuple[int, float]:
    """Until every controller flies the scenario: (the index of the last to start, its start's sim
    time [s] as it printed it)."""
    deadline, pending, last = time.monotonic() + STARTUP_TIMEOUT_S, set(range(len(ctls))), None
    while pending:
        for k in sorted(pending):
            m = FLYING.search(ctls[k][1].read_text(errors="replace"))
            if m:
                pending.discard(k)
                last = (k, float(m.group(1)))
        if pending and (sitl.poll() is not None or time.monotonic() > deadline):
            raise RuntimeError(f"controllers {sorted(pending)} not flying (the SITL's exit {sitl.poll()}): "
                               f"fewer seconds than the start-up's spread, or a failed start")
        time.sleep(0.01)
    return last


def fly_fleet(tmp: Path, n: int, seconds: float, mode: str, profile: bool = False, slow_crc: bool = False) -> dict:
    """N vehicles flown ``seconds`` after arming in ``mode`` ("lockstep" or "realtime"): the
    window's CPU, wall and simulated seconds, and each vehicle's SITL stats."""
    tmp.mkdir(parents=True, exist_ok=True)
    scen = tmp / "scenario.yaml"
    scen.write_text(f"duration_s: {seconds + 60.0}\nsettle_after_s: 1.0\n")   # nobody lands first
    stats_path, sitl_log = tmp / "sitl_stats.json", tmp / "sitl.log"
    env = child_env(slow_crc, tmp)
    ctls = start_controllers(tmp, n, scen, tmp / "controller.prof" if profile else None, env)
    sitl = None
    try:
        cmd = python_cmd(tmp / "sitl.prof" if profile else None) + [
            "sitl", "--vehicles", str(n), "--instance", str(FIRST_INSTANCE), f"--{mode}", "--gcs", "off",
            "--no-realtime-priority", "--scenario", str(scen),
            "--stats-out", str(stats_path)]
        if mode == "lockstep":
            cmd += ["--max-time", str(ARM_S + seconds)]
        with open(sitl_log, "w") as f:
            sitl = subprocess.Popen(cmd, cwd=ROOT, stdout=f, stderr=subprocess.STDOUT, env=env)
        wait_for_text(sitl_log, "[fleet] ", sitl, time.monotonic() + STARTUP_TIMEOUT_S)
        t_last = all_flying(ctls, sitl)
        wall0, sitl0 = time.monotonic(), proc_cpu_s(sitl.pid)
        ctl0 = [proc_cpu_s(p.pid) for p, _ in ctls]
        if mode == "realtime":          # its start sequence took wall time: stopped S s after the window's start
            time.sleep(max(0.0, wall0 + seconds - time.monotonic()))
            sitl.send_signal(signal.SIGTERM)
        sitl_total, wall1 = wait4(sitl, wall0 + 3600.0)
        ctl1 = [proc_cpu_s(p.pid) for p, _ in ctls]     # one that exited: a zombie, its figures kept
        exited = [FIRST_INSTANCE + k for k, (p, _) in enumerate(ctls) if p.poll() is not None]
    finally:
        if sitl is not None and sitl.returncode is None and sitl.poll() is None:
            sitl.kill()
            sitl.wait()
        stop_controllers(ctls, keep_first=profile)
    if sitl.returncode != 0:
        raise RuntimeError(f"gvac sitl exit {sitl.returncode}:\n{sitl_log.read_text()[-2000:]}")
    vehicles = json.loads(stats_path.read_text())["vehicles"]
    sim_end = [v["sim_time_s"] for v in vehicles.values()]
    return {"n": n, "mode": mode, "wall_s": wall1 - wall0, "sitl_cpu_s": sitl_total - sitl0,
            "controller_cpu_s": [b - a for a, b in zip(ctl0, ctl1)],
            "controllers_exited": exited, "sim_s": sim_end, "vehicles": vehicles,
            "window_sim_s": vehicles[str(FIRST_INSTANCE + t_last[0] + 1)]["sim_time_s"] - t_last[1]}


def missed(run: dict) -> int:
    """Lockstep samples a vehicle's controller did not answer in time (its fall-backs to real time)."""
    return sum(v["counters"]["lockstep_missed"] for v in run["vehicles"].values())


def degraded(run: dict) -> bool:
    """A lockstep run in which a vehicle fell back to real time or a controller gave up."""
    return missed(run) > 0 or bool(run["controllers_exited"])


def cost_row(lock: dict, rt: dict | None) -> dict:
    """One N's figures from its lockstep run and its real-time run (None: not run)."""
    sim = lock["n"] * lock["window_sim_s"]
    row = {"sitl_cpu_s_per_vehicle_s": lock["sitl_cpu_s"] / sim,
           "controller_cpu_s_per_vehicle_s": sum(lock["controller_cpu_s"]) / sim,
           "lockstep_rtf": lock["window_sim_s"] / lock["wall_s"],
           "realtime_late_fraction_max": None,
           "lockstep_wall_s": lock["wall_s"], "window_sim_s": lock["window_sim_s"],
           "lockstep_missed": missed(lock),
           "controllers_exited": lock["controllers_exited"]}
    if rt is not None:
        late = [v["late_or_missing_setpoints"] / v["cycles"] if v["cycles"] else 1.0 for v in rt["vehicles"].values()]
        rsim = rt["n"] * rt["window_sim_s"]
        row.update(realtime_late_fraction_max=max(late), realtime_late_fraction_min=min(late),
                   realtime_sitl_cpu_s_per_vehicle_s=rt["sitl_cpu_s"] / rsim,
                   realtime_controller_cpu_s_per_vehicle_s=sum(rt["controller_cpu_s"]) / rsim,
                   realtime_controllers_exited=rt["controllers_exited"],
                   realtime_overruns=sum(v["counters"]["realtime_overruns"] for v in rt["vehicles"].values()))
    return row


# --------------------------------------------------------------------------- the profile
def _in_pymavlink(key) -> bool:
    return "pymavlink" in key[0] and "dialects" in key[0]


def _is(key, names) -> bool:
    return _in_pymavlink(key) and (key[2] in names or (names is ENCODE and key[2].endswith("_encode")))


def entered_s(st: pstats.Stats, names) -> float:
    """CPU [s] inside the dialect's functions ``names``, each outermost entry counted once: the
    cumulative time of each call from a caller that is not itself one of them."""
    total = 0.0
    for key, (_, _, _, _, callers) in st.stats.items():
        if _is(key, names):
            total += sum(c[3] for caller, c in callers.items() if not _is(caller, names))
    return total


def loop_s(st: pstats.Stats, func: str, cls_file: str) -> float:
    """The cumulative CPU [s] of the flight loop ``func`` defined in ``cls_file``."""
    for key, (_, _, _, ct, _) in st.stats.items():
        if key[2] == func and key[0].endswith(cls_file):
            return ct
    raise RuntimeError(f"no {func} of {cls_file} in the profile")


def mavlink_share(path: Path, func: str, cls_file: str) -> dict:
    st = pstats.Stats(str(path))
    loop = loop_s(st, func, cls_file)
    enc, dec = entered_s(st, ENCODE), entered_s(st, DECODE)
    return {"loop_cpu_s": loop, "encode_s": enc, "decode_s": dec,
            "encode_share": enc / loop, "decode_share": dec / loop, "profile_total_s": st.total_tt}


def profile_fleet(tmp: Path, n: int, seconds: float) -> dict:
    """The SITL and controller 0 of an N-vehicle lockstep flight under cProfile."""
    run = fly_fleet(tmp, n, seconds, "lockstep", profile=True)
    return {"n": n, "seconds": seconds,
            "sitl": mavlink_share(tmp / "sitl.prof", "run", "sitl_plant/autopilot/fleet.py"),
            "controller": mavlink_share(tmp / "controller.prof", "run", "gvac/offboard/node.py"),
            "profiled_lockstep_rtf": run["window_sim_s"] / run["wall_s"]}


def crc_ab(tmp: Path, n: int, seconds: float, pairs: int) -> dict:
    """N vehicles in lockstep, ``pairs`` times each way, alternated: pymavlink with ``fastcrc``
    (as installed here) and with its pure-Python CRC; the CPU figures of each run."""
    runs = {"fastcrc": [], "pymavlink_python_crc": []}
    for i in range(pairs):
        for name, slow in (("fastcrc", False), ("pymavlink_python_crc", True)):
            run = fly_fleet(tmp / f"crc-{name}-{i}", n, seconds, "lockstep", slow_crc=slow)
            r = cost_row(run, None)
            runs[name].append({k: r[k] for k in ("sitl_cpu_s_per_vehicle_s", "controller_cpu_s_per_vehicle_s",
                                                 "lockstep_rtf", "lockstep_missed", "controllers_exited")})
    return {"n": n, "seconds": seconds, **runs}


# --------------------------------------------------------------------------- the report
def _f(x, fmt: str) -> str:
    return "null" if x is None else format(x, fmt)


def report_md(rows: dict, share: dict | None, crc: dict | None, meta: dict) -> str:
    """The table (and the encode/decode share) as docs/fleet.md quotes it."""
    lines = [f"`{meta['command']}`, {meta['date']}; {meta['machine']}; load average "
             f"{meta['load_before'][0]:.1f} before, {meta['load_after'][0]:.1f} after (1 min).", "",
             "| N | SITL CPU s / vehicle·s | controller CPU s / vehicle·s | lockstep RTF | real-time late fraction, worst vehicle |",
             "|---|---|---|---|---|"]
    for n, r in rows.items():
        lines.append(f"| {n} | {r['sitl_cpu_s_per_vehicle_s']:.3f} | {r['controller_cpu_s_per_vehicle_s']:.3f} | "
                     f"{r['lockstep_rtf']:.3f} | {_f(r['realtime_late_fraction_max'], '.4f')} |")
    if share is not None:
        s, c = share["sitl"], share["controller"]
        lines += ["", f"MAVLink at N = {share['n']} (cProfile, CPU-timed, share of the flight loop): SITL encode "
                  f"{s['encode_share']:.1%}, decode {s['decode_share']:.1%}; controller encode "
                  f"{c['encode_share']:.1%}, decode {c['decode_share']:.1%}."]
    if crc is not None:
        for name in ("fastcrc", "pymavlink_python_crc"):
            runs = crc[name]
            lines.append(f"N = {crc['n']}, {name}: SITL " + ", ".join(f"{r['sitl_cpu_s_per_vehicle_s']:.3f}" for r in runs)
                         + "; controllers " + ", ".join(f"{r['controller_cpu_s_per_vehicle_s']:.3f}" for r in runs)
                         + " CPU s / vehicle·s")
    return "\n".join(lines)


def run_sizes(tmp: Path, sizes: list[int], seconds: float, rule: float, lockstep_only: bool) -> dict:
    rows = {}
    for n in sizes:
        lock, spoilt = fly_fleet(tmp / f"n{n}-lockstep", n, seconds, "lockstep"), []
        while degraded(lock) and len(spoilt) < RETRIES:
            spoilt.append({"lockstep_missed": missed(lock), "controllers_exited": lock["controllers_exited"]})
            print(f"N={n:3d}: lockstep run degraded ({spoilt[-1]}): flown again", flush=True)
            lock = fly_fleet(tmp / f"n{n}-lockstep-{len(spoilt)}", n, seconds, "lockstep")
        rtf = lock["window_sim_s"] / lock["wall_s"]
        rt = None
        if not lockstep_only and rtf >= rule:
            rt = fly_fleet(tmp / f"n{n}-realtime", n, seconds, "realtime")
        rows[str(n)] = {**cost_row(lock, rt), "lockstep_runs_degraded": spoilt}
        r = rows[str(n)]
        print(f"N={n:3d}: SITL {r['sitl_cpu_s_per_vehicle_s']:.3f} CPU s/vehicle·s, controllers "
              f"{r['controller_cpu_s_per_vehicle_s']:.3f}, lockstep RTF {r['lockstep_rtf']:.3f} "
              f"(wall {lock['wall_s']:.1f} s), real-time late max {_f(r['realtime_late_fraction_max'], '.4f')}"
              + ("" if rt is not None or lockstep_only else f" (skipped: RTF < {rule})"), flush=True)
    return rows


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == "--profile-child":
        return profile_child(sys.argv[2], sys.argv[4:])
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", default=None, metavar="FILE")
    ap.add_argument("--sizes", default="1,5,10,25,50", help="comma-separated N (default 1,5,10,25,50)")
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds flown after arming (default 5)")
    ap.add_argument("--realtime-rule", type=float, default=1.2, metavar="RTF",
                    help="fly N in real time only when its lockstep RTF is at least this (default 1.2)")
    ap.add_argument("--profile-n", type=int, default=10, help="N of the encode/decode profile (0: none)")
    ap.add_argument("--crc-ab", type=int, default=2, metavar="PAIRS",
                    help="at N = --profile-n: PAIRS lockstep runs with fastcrc and without, alternated (0: none)")
    ap.add_argument("--lockstep-only", action="store_true", help="no real-time flights")
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes.split(",") if s.strip()]
    if not sizes or min(sizes) < 1 or max(sizes) + FIRST_INSTANCE > 255 or not math.isfinite(a.seconds) or a.seconds <= 0:
        ap.error(f"--sizes {a.sizes} --seconds {a.seconds}: sizes 1 to {255 - FIRST_INSTANCE}, seconds > 0")
    meta = {"command": " ".join(["python bench/bench_fleet.py", *sys.argv[1:]]), "date": utc_now(),
            "machine": f"{cpu_name()}, {os.cpu_count()} cores", "load_before": os.getloadavg(),
            "realtime_rule": f"real time flown where lockstep_rtf >= {a.realtime_rule}", "seconds": a.seconds}
    tmp = Path(tempfile.mkdtemp(prefix="gvac_bench_fleet_"))
    rows = run_sizes(tmp, sizes, a.seconds, a.realtime_rule, a.lockstep_only)
    share = profile_fleet(tmp / "profile", a.profile_n, a.seconds) if a.profile_n > 0 else None
    crc = crc_ab(tmp / "crc", a.profile_n, a.seconds, a.crc_ab) if a.profile_n > 0 and a.crc_ab > 0 else None
    meta["load_after"] = os.getloadavg()
    print(report_md(rows, share, crc, meta))
    if a.json:
        Path(a.json).write_text(json.dumps({**rows, "mavlink_share": share, "crc_ab": crc, "meta": meta}, indent=2) + "\n")
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
