"""Benchmark of flight over impaired links (issue 8): prints measured figures, asserts nothing.

    python bench/bench_link.py [--duration S] [--json FILE] [--tries N]

1. Real-time flights of the article's scenario (``gvac fly --realtime --impair``) on each link
   of issue 8's table, with delay compensation on (auto, the default) and, where the link
   has delay, off: max |e| after 10 s per channel, late or missing setpoints, setpoints the
   SITL did not apply because a newer one had arrived, and the delay the controller
   estimated (TIMESYNC + sample ages) against the proxy's true mean delay both ways plus the
   controller's computing time.
2. Commands over 20 % loss each way: the probability that one COMMAND_LONG try gets no ACK
   within 0.3 s, measured on N tries against the SITL through the proxy, and from it the
   probability that a start sequence of 4 commands fails when each is resent every 0.3 s
   for 10 s (the offboard process's policy).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from machine import cpu_name

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

LINKS = [   # (link, output, controller)
    ("", "torque", "tuned"),
    ("loss=0.1", "torque", "tuned"),
    ("jitter=10ms", "torque", "tuned"),
    ("loss=0.1,jitter=10ms", "torque", "tuned"),
    ("loss=0.1,jitter=10ms", "rates", "tuned-rates"),
    ("loss=0.15,delay=2ms,jitter=10ms", "rates", "tuned-rates"),
    ("loss=0.2,jitter=20ms", "torque", "tuned"),
    ("loss=0.2,jitter=20ms", "rates", "tuned-rates"),
]


def fly(tmp: Path, name: str, link: str, output: str, controller: str, scenario: Path) -> dict:
    out = tmp / name
    args = [sys.executable, "-m", "gvac", "fly", "--realtime", "--port", "0", "--out", str(out),
            "--output", output, "--controller", controller, "--scenario", str(scenario)]
    if link:
        args += ["--impair", link + ",seed=1"]
    r = subprocess.run(args, cwd=ROOT, capture_output=True, text=True)
    if r.returncode != 0:
        return {"failed": f"exit {r.returncode}: {r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ''}"}
    return json.loads((out / "metrics.json").read_text())


def row(link: str, output: str, comp: str, met: dict) -> dict:
    if "failed" in met:
        return {"link": link or "perfect", "output": output, "compensation": comp, "failed": met["failed"]}
    ch = met["channels"]
    t = met["transport"]
    imp = t.get("impairment")
    true_ms = None
    if imp is not None:
        true_ms = imp["down"]["delay_ms_mean"] + imp["up"]["delay_ms_mean"] + met["link"]["compute_ms_mean"]
    return {"link": link or "perfect", "output": output, "compensation": comp,
            **{k: ch[k]["max_abs_after_settle"] for k in ch},
            "late_or_missing": t["late_or_missing_setpoints"], "cycles": t["cycles"],
            "not_applied_newer_won": t["setpoints"]["reordered"],
            "saturated_fraction": met["control"]["saturated_fraction"],
            "delay_estimate_ms": met["link"]["delay_compensation"]["horizon_ms_mean"],
            "delay_true_ms": true_ms}


def command_tries(n: int, tmp: Path) -> dict:
    """N COMMAND_LONG tries (SET_MESSAGE_INTERVAL, idempotent) through 20 % loss each way."""
    from impair import ImpairmentProxy, parse_impairment
    from mavlink_bridge.link import connect, mavlink2 as m
    from tests.sitl_helpers import free_port

    port = free_port()
    proxy = ImpairmentProxy(parse_impairment("loss=0.2,seed=9"), ("127.0.0.1", port)).start()
    sitl = subprocess.Popen([sys.executable, "-m", "gvac", "sitl", "--realtime", "--offboard",
                             f"127.0.0.1:{proxy.listen_port}", "--offboard-local-port", "0",
                             "--gcs", "off"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    conn = connect(f"udpin:127.0.0.1:{port}")
    try:
        conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        failed = 0
        for i in range(n):
            conn.mav.command_long_send(1, 1, m.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                       m.MAVLINK_MSG_ID_HOME_POSITION, 2e6, 0, 0, 0, 0, 0)
            end = time.monotonic() + 0.3
            got = False
            while time.monotonic() < end:
                a = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=max(0.0, end - time.monotonic()))
                if a is not None and a.command == m.MAV_CMD_SET_MESSAGE_INTERVAL:
                    got = True
                    break
            failed += not got
            while conn.recv_match(blocking=False) is not None:     # late ACKs belong to no try
                pass
    finally:
        sitl.terminate()
        sitl.wait(timeout=10)
        proxy.stop()
        conn.close()
    p = failed / n
    tries = int(10.0 / 0.3) + 1
    seq_fail = 1.0 - (1.0 - p ** tries) ** 4
    return {"tries": n, "failed": failed, "p_try": p, "tries_within_deadline": tries,
            "p_start_sequence_fails": seq_fail, "p_try_expected": 1 - 0.8 * 0.8}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=30.0, help="scenario duration [s] (settle 10 s)")
    ap.add_argument("--json", default=None, metavar="FILE")
    ap.add_argument("--tries", type=int, default=500, help="command tries at 20 %% loss (0: skip)")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="gvac_bench_link_"))
    scen = tmp / "scenario.yaml"
    scen.write_text(f"extends: paper\nduration_s: {a.duration}\n")
    rows = []
    print(f"CPU: {cpu_name()}; real time, scenario paper ({a.duration:g} s), 250 Hz control, 1 kHz physics")
    print(f"{'link':34s} {'output':6s} {'comp':4s} {'z':>9s} {'roll':>9s} {'pitch':>9s} {'yaw':>9s} "
          f"{'late':>6s} {'newer':>6s} {'est ms':>7s} {'true ms':>7s}")
    for i, (link, output, ctrl) in enumerate(LINKS):
        comps = ["auto"] + (["off"] if "jitter" in link or "delay" in link else [])
        for comp in comps:
            name = ctrl
            if comp == "off":
                p = tmp / f"{ctrl}-off.yaml"
                p.write_text(f"extends: {ctrl}\ndelay_compensation: off\n")
                name = str(p)
            r = row(link, output, comp, fly(tmp, f"r{i}_{comp}", link, output, name, scen))
            rows.append(r)
            if "failed" in r:
                print(f"{r['link']:34s} {output:6s} {comp:4s} failed: {r['failed']}")
                continue
            est = f"{r['delay_estimate_ms']:7.2f}" if r["delay_estimate_ms"] is not None else "      —"
            true = f"{r['delay_true_ms']:7.2f}" if r["delay_true_ms"] is not None else "      —"
            print(f"{r['link']:34s} {output:6s} {comp:4s} {r['z']:9.2e} {r['roll']:9.2e} {r['pitch']:9.2e} "
                  f"{r['yaw']:9.2e} {r['late_or_missing']:6d} {r['not_applied_newer_won']:6d} {est} {true}")
    result = {"cpu": cpu_name(), "duration_s": a.duration, "flights": rows}
    if a.tries:
        c = command_tries(a.tries, tmp)
        result["commands_at_20pct_loss"] = c
        print(f"commands at 20 % loss each way: {c['failed']} of {c['tries']} tries unanswered in 0.3 s "
              f"(p = {c['p_try']:.3f}; 1 − 0.8² = {c['p_try_expected']:.2f}); resent for 10 s "
              f"({c['tries_within_deadline']} tries), a 4-command start sequence fails with "
              f"p = {c['p_start_sequence_fails']:.1e}")
    if a.json:
        Path(a.json).write_text(json.dumps(result, indent=2) + "\n")
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
