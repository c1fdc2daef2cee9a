"""``gvac bench``: every controller on every scenario, in process, seeded; figures and a report.

Per controller × scenario × channel (bench.json ``results``):
- ``rmse`` and ``max_abs_after_settle`` over t ≥ settle_after_s (10 s: after the take-off and
  the initial transient, which ``settling_time_s`` measures), and ``rmse_full`` over the run;
- ``settling_time_s``: the first time after which |e| stays within 2 % of the reference's size
  (the 0.7 m climb for Z, the attitude amplitude for the angles) until the first disturbance
  starts (null if never);
- ``peak_disturbed``: max |e| inside the step disturbances' windows plus the scenario's
  ``gust_margin_s`` (null where the scenario has no steps);
- ``effort`` ∫u² dt of the applied command (N²·s for Z's thrust, N²·m²·s for torques);
- ``chatter``: total variation of u per second (N/s, N·m/s);
- ``saturated_fraction`` of control steps with that channel at its limit.
Per controller (``compute``): the time of one control step, median and p99 [µs], measured on
states recorded in a flight of the article's scenario.
The path presets (``paths``: ``gvac.sim.bench_paths``; with a full run, not with ``--quick``;
only them with ``--paths``): `tuned`, `pid` and `geometric` side by side,
3-D position RMSE after settling, the issue's targets judged.
"""
from __future__ import annotations

import datetime
import json
import math
import os
import platform
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gvac.law.controller import CHANNELS
from gvac.law.params import vehicle_model
from gvac.law.registry import make_controller
import gvac.common.config as config
from gvac.common.metrics import LOG_COLUMNS
from gvac.common.scenario import reference_at
from gvac.sim.bench_paths import paths_part, run_paths_only
from gvac.sim.flight import make_plant, simulate

GVAC_TYPES = ("gvac-I", "gvac-II", "gvac-III", "gvac-IV", "gvac-V", "gvac-VI")
CONTROLLERS = ("pid", "geometric", "static", *GVAC_TYPES, "tuned-ff")
PEAK_TARGET = 0.9          # peak |e| in the step gusts, best gain type over `static` (issue 12)
SCENARIOS = ("paper", "steps", "turbulence", "gust", "mismatch", "aggressive", "rate-100", "rate-1000", "latency")
QUICK_SCENARIOS = ("paper", "steps", "turbulence")
DISTURBANCE_SCENARIOS = ("steps", "turbulence", "gust")
COL = {n: i for i, n in enumerate(LOG_COLUMNS)}
KEEP_MARKER = "<!-- kept by gvac bench --docs: other benchmarks below -->"
U_COL = {"z": "cmd_thrust_n", "roll": "cmd_tx_nm", "pitch": "cmd_ty_nm", "yaw": "cmd_tz_nm"}
UNIT = {"z": "m", "roll": "rad", "pitch": "rad", "yaw": "rad"}


def _num(x) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def channel_metrics(log: np.ndarray, c: str, *, settle_after_s: float, ref_size: float,
                    windows: list[tuple[float, float]], first_disturbance_s: float | None,
                    duration_s: float) -> dict:
    """The bench figures of one channel from a log (see the module docstring)."""
    t = log[:, COL["t"]]
    e = np.abs(log[:, COL[f"err_{c}"]])
    u = log[:, COL[U_COL[c]]]
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    settled = t >= settle_after_s
    # settling: last time outside the band before the first disturbance, then the next sample
    tol = 0.02 * ref_size
    horizon = t < (first_disturbance_s if first_disturbance_s is not None else math.inf)
    outside = np.nonzero((e > tol) & horizon)[0]
    if not horizon.any():
        settling = None
    elif len(outside) == 0:
        settling = float(t[0])
    elif outside[-1] + 1 < int(horizon.sum()):
        settling = float(t[outside[-1] + 1])
    else:
        settling = None
    disturbed = np.zeros_like(t, dtype=bool)
    for a, b in windows:
        disturbed |= (t >= a) & (t < b)
    return {
        "rmse": float(np.sqrt(np.mean(e[settled] ** 2))) if settled.any() else None,
        "rmse_full": float(np.sqrt(np.mean(e * e))),
        "max_abs_after_settle": float(np.max(e[settled])) if settled.any() else None,
        "settling_time_s": settling,
        "peak_disturbed": float(np.max(e[disturbed])) if disturbed.any() else None,
        "effort": float(np.sum(u * u) * dt),
        "chatter": float(np.sum(np.abs(np.diff(u))) / duration_s),
        "saturated_fraction": float(np.mean(log[:, COL[f"sat_{c}"]])),
    }


def step_cost(vehicle, ctrl_name: str, n: int) -> dict:
    """Median and p99 time of one control step [µs] on recorded states of the article's flight."""
    scen = config.load("scenario", "paper")
    params = config.load("controller", ctrl_name)
    model = vehicle_model(vehicle)
    plant = make_plant(vehicle, scen, 1000.0)
    ctrl = make_controller(params, model)
    states = []
    for k in range(4 * n):
        if k % 4 == 0:
            st = plant.measure()
            cmd, _ = ctrl.update(st, reference_at(scen.reference, st.time_s))
            plant.command_wrench(cmd.thrust_n, cmd.torque_frd_nm)
            states.append(st)
        plant.step()
    refs = [reference_at(scen.reference, st.time_s) for st in states]
    ctrl = make_controller(params, model)
    clock = time.perf_counter_ns
    times = []
    for st, ref in zip(states, refs):
        t0 = clock()
        ctrl.update(st, ref)
        times.append((clock() - t0) / 1000.0)
    times.sort()
    return {"controller": ctrl_name, "step_us_p50": statistics.median(times),
            "step_us_p99": times[min(len(times) - 1, int(0.99 * len(times)))]}


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, numpy {np.__version__}")


# ----------------------------------------------------------------------------- report
def _get(results, ctrl, scen, ch, key):
    for r in results:
        if r["controller"] == ctrl and r["scenario"] == scen and r["channel"] == ch:
            return r[key]
    return None


def _fmt(x, digits=2) -> str:
    return "—" if x is None else f"{x:.{digits}e}"


def best_gvac(results, scenarios) -> str:
    """The gain type with the lowest mean RMSE relative to the static baseline over the
    disturbance scenarios (all channels)."""
    def score(c):
        ratios = [_get(results, c, s, ch, "rmse") / _get(results, "static", s, ch, "rmse")
                  for s in scenarios for ch in CHANNELS]
        return sum(ratios) / len(ratios)
    return min(GVAC_TYPES, key=score)


def findings(results, compute, scenarios) -> list[str]:
    dist = [s for s in DISTURBANCE_SCENARIOS if s in scenarios]
    best = best_gvac(results, dist)
    cost = {c["controller"]: c for c in compute}
    lines = [f"- Best GVAC gain type over the disturbance scenarios ({', '.join(dist)}): **{best}** "
             "(lowest mean RMSE relative to `static`). The six types, matched at small error, stay "
             "within a few per cent of one another: "
             + ", ".join(f"{c} {100 * sum(_get(results, c, s, ch, 'rmse') / _get(results, best, s, ch, 'rmse') for s in dist for ch in CHANNELS) / (len(dist) * 4) - 100:+.1f} %"
                         for c in GVAC_TYPES if c != best) + " (mean RMSE against the best)."]
    # target 1: RMSE ≤ 0.5 × PID on the disturbance scenarios, every channel
    worst = max((_get(results, best, s, ch, "rmse") / _get(results, "pid", s, ch, "rmse"), s, ch)
                for s in dist for ch in CHANNELS)
    ok = worst[0] <= 0.5
    lines.append(f"- Target RMSE ≤ 0.5 × PID on every channel of {', '.join(dist)}: "
                 f"**{'met' if ok else 'missed'}**; the largest ratio is {worst[0]:.3f} ({worst[1]}, {worst[2]}).")
    lines += _gust_findings(results, best, dist)
    # target 3: compute
    g, p = cost[best]["step_us_p50"], cost["pid"]["step_us_p50"]
    lines.append(f"- Target control step ≤ 50 µs median and ≤ 3 × PID: {best} {g:.1f} µs, PID {p:.1f} µs "
                 f"(×{g / p:.2f}): **{'met' if g <= 50 and g <= 3 * p else 'missed'}**.")
    lines += _baseline_findings(results, best, scenarios)
    lines += feedforward_findings(results, scenarios)
    return lines


def _gust_findings(results, best: str, dist) -> list[str]:
    """Target 2 and the article's claim: peak during gusts ≤ PEAK_TARGET × static."""
    gusts = [s for s in dist if _get(results, "static", s, "z", "peak_disturbed") is not None]
    if not gusts:
        return []
    ratios = [(_get(results, best, s, ch, "peak_disturbed") / _get(results, "static", s, ch, "peak_disturbed"), s, ch)
              for s in gusts for ch in CHANNELS]
    worst = max(ratios)
    ok = worst[0] <= PEAK_TARGET
    lines = [f"- Target peak |e| during gusts ≤ {PEAK_TARGET} × `static`: **{'met' if ok else 'missed'}**; ratios "
             + ", ".join(f"{s}/{ch} {r:.2f}" for r, s, ch in ratios) + "."]
    better = [r for r, _, _ in ratios if r < 0.95]
    same = [r for r, _, _ in ratios if 0.95 <= r <= 1.05]
    claim = ("holds on this plant" if len(better) == len(ratios) else
             "holds only in part on this plant" if better else "does not hold on this plant")
    lines.append(f"- The article's claim that function gains reject disturbances better than static gains "
                 f"{claim}: the gust peak is lower by more than 5 % on {len(better)} of {len(ratios)} "
                 f"scenario-channels, within ±5 % on {len(same)}. Over t ≥ 10 s (RMSE) the "
                 "difference is small: "
                 + ", ".join(f"{s} {100 * (sum(_get(results, best, s, ch, 'rmse') for ch in CHANNELS) / sum(_get(results, 'static', s, ch, 'rmse') for ch in CHANNELS) - 1):+.1f} %"
                             for s in dist) + " (summed channel RMSE against `static`).")
    return lines


def _baseline_findings(results, best: str, scenarios) -> list[str]:
    """Where GVAC loses to the better of PID and geometric, and where it wins by over 2×."""
    losses, wins = [], []
    for s in scenarios:
        for ch in CHANNELS:
            mine = _get(results, best, s, ch, "rmse")
            r, who = min((_get(results, c, s, ch, "rmse"), c) for c in ("pid", "geometric"))
            if r < 0.9 * mine:
                losses.append(f"{s}/{ch}: {who} {r:.2e} against {mine:.2e} {UNIT[ch]}")
            if mine < 0.5 * r:
                wins.append(f"{s}/{ch} ×{r / mine:.1f}")
    lines = []
    if losses:
        lines.append("- Where GVAC loses (a baseline's RMSE below 0.9 × GVAC's): " + "; ".join(losses) + ".")
    if wins:
        lines.append("- Where GVAC wins by more than 2× over both baselines (RMSE of the better "
                     "baseline over GVAC's): " + ", ".join(wins) + ".")
    return lines


def rmse_ratios(results, a: str, b: str, scen: str, channels=CHANNELS) -> list[tuple[float, str]]:
    """RMSE of controller ``a`` over ``b``'s, per channel, on one scenario."""
    return [(_get(results, a, scen, ch, "rmse") / _get(results, b, scen, ch, "rmse"), ch) for ch in channels]


def feedforward_findings(results, scenarios) -> list[str]:
    """Issue 12's targets: `tuned` against PID's yaw on `aggressive`; `tuned-ff` against the
    geometric controller (≤ 2× on `paper`'s attitude, ≤ 1× on `mismatch` and `aggressive`)."""
    lines = []
    if "aggressive" in scenarios:
        mine, pid = (_get(results, c, "aggressive", "yaw", "rmse") for c in ("gvac-I", "pid"))
        lines.append(f"- Target `aggressive` yaw RMSE of `tuned` ≤ PID's: {mine:.3f} against {pid:.3f} rad: "
                     f"**{'met' if mine <= pid else 'missed'}**.")
    for s, bound, chans in (("paper", 2.0, CHANNELS[1:]), ("mismatch", 1.0, CHANNELS),
                            ("aggressive", 1.0, CHANNELS)):
        if s not in scenarios:
            continue
        r = rmse_ratios(results, "tuned-ff", "geometric", s, chans)
        ok = all(x <= bound for x, _ in r)
        lines.append(f"- Target `tuned-ff` RMSE ≤ {bound:g} × geometric's on {s} ({', '.join(chans)}): "
                     f"**{'met' if ok else 'missed'}**; ratios " + ", ".join(f"{ch} {x:.2f}" for x, ch in r) + ".")
    return lines


def report(data: dict, scenarios) -> str:
    results, compute = data["results"], data["compute"]
    out = ["# GVAC benchmark", "",
           f"Measured by `{data['command']}` on {data['date']}.", "",
           f"Machine: {data['machine']}. Seeds fixed by the scenarios; physics 1 kHz RK4, control at "
           "the scenario's rate (250 Hz unless named), in process. Errors: m for z, rad for angles. "
           "`rmse` and `max` are over t ≥ 10 s (after the take-off, whose length `settle` gives: "
           "the time after which |e| stays within 2 % of the reference's size); `peak` is the "
           "largest |e| inside the step disturbances' windows plus 1 s. What each controller is: "
           "`pid` PX4's cascade at default gains, `geometric` Lee et al. (2010), `static` GVAC with "
           "p1 = 0, `gvac-I`…`gvac-VI` GVAC with each Table-1 gain type (`gvac-I` is `tuned`), "
           "`tuned-ff` `tuned` with the rigid-body feed-forward (SPEC §1).", "",
           "## Findings", "", *findings(results, compute, scenarios), "",
           "## Compute cost of one control step", "",
           "| controller | median [µs] | p99 [µs] |", "|---|---|---|"]
    out += [f"| {c['controller']} | {c['step_us_p50']:.1f} | {c['step_us_p99']:.1f} |" for c in compute]
    for s in scenarios:
        out += ["", f"## Scenario `{s}`", "",
                "| controller | rmse z | rmse φ | rmse θ | rmse ψ | max z | max φ | max θ | max ψ "
                "| peak z | peak φ | peak θ | peak ψ | settle z [s] | settle φ [s] | sat % |",
                "|---|" + "---|" * 15]
        for c in data["controllers"]:
            row = [c]
            row += [_fmt(_get(results, c, s, ch, "rmse")) for ch in CHANNELS]
            row += [_fmt(_get(results, c, s, ch, "max_abs_after_settle")) for ch in CHANNELS]
            row += [_fmt(_get(results, c, s, ch, "peak_disturbed")) for ch in CHANNELS]
            for ch in ("z", "roll"):
                st = _get(results, c, s, ch, "settling_time_s")
                row.append("—" if st is None else f"{st:.2f}")
            sat = max(_get(results, c, s, ch, "saturated_fraction") for ch in CHANNELS)
            row.append(f"{100 * sat:.1f}")
            out.append("| " + " | ".join(row) + " |")
        out += ["", f"Effort ∫u²dt and chatter (total variation of u per second), `{s}`:", "",
                "| controller | effort z [N²s] | effort φ,θ,ψ [N²m²s] | chatter z [N/s] | chatter φ,θ,ψ [N·m/s] |",
                "|---|---|---|---|---|"]
        for c in data["controllers"]:
            eff = [_get(results, c, s, ch, "effort") for ch in CHANNELS]
            chat = [_get(results, c, s, ch, "chatter") for ch in CHANNELS]
            out.append(f"| {c} | {eff[0]:.4g} | {', '.join(f'{x:.3g}' for x in eff[1:])} | {chat[0]:.3g} | "
                       f"{', '.join(f'{x:.3g}' for x in chat[1:])} |")
        out += ["", f"![errors, {s}](errors_{s}.png)" if data.get("plots_here") else
                f"Error curves: `errors_{s}.png` in the bench output folder."]
    return "\n".join(out) + "\n"


def plot_errors(scen_name: str, ctrl_names, path: Path, logs: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(11, 10), sharex=True)
    for i, c in enumerate(CHANNELS):
        ax = axes[i]
        for k, name in enumerate(ctrl_names):
            log = logs[name]
            ax.semilogy(log[:, COL["t"]], np.maximum(np.abs(log[:, COL[f"err_{c}"]]), 1e-7),
                        lw=0.7, label=name, color=f"C{k % 10}")
        ax.set_ylabel(f"|e_{c}| [{UNIT[c]}]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(ncol=5, fontsize=7, loc="upper right")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"gvac bench: errors on scenario {scen_name}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


@dataclass
class BenchOptions:
    out: Path
    quick: bool = False
    docs: Path | None = None
    progress: bool = True
    paths_only: bool = False       # --paths: the path presets alone


def run(opts: BenchOptions, argv_text: str) -> dict:
    if opts.paths_only:
        return run_paths_only(opts, argv_text, machine())
    vehicle = config.load("vehicle", "default")
    scenarios = QUICK_SCENARIOS if opts.quick else SCENARIOS
    # every preset once, before anything runs (a bad one fails early)
    ctrl_params = {name: config.load("controller", name) for name in CONTROLLERS}
    scen_params = {name: config.load("scenario", name) for name in scenarios}
    opts.out.mkdir(parents=True, exist_ok=True)
    cases = [(c, s) for s in scenarios for c in CONTROLLERS]
    bar = None
    if opts.progress:
        from tqdm import tqdm
        bar = tqdm(total=len(cases) + len(CONTROLLERS), desc="bench", unit="run")
    results = []
    logs: dict[str, dict[str, np.ndarray]] = {s: {} for s in scenarios}
    for c, s in cases:
        scen = scen_params[s]
        res = simulate(vehicle, ctrl_params[c], scen, names=(c, s))
        logs[s][c] = res.log
        results += _metrics_from(res, c, s, scen)
        if bar is not None:
            bar.update(1)
    compute = []
    for c in CONTROLLERS:
        compute.append(step_cost(vehicle, c, 1000 if opts.quick else 3000))
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    for s in scenarios:
        plot_errors(s, CONTROLLERS, opts.out / f"errors_{s}.png", logs[s])
    data = {"results": results, "compute": compute, "machine": machine(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "command": argv_text, "quick": opts.quick, "controllers": list(CONTROLLERS),
            "scenarios": list(scenarios)}
    paths_md = "" if opts.quick else "\n" + paths_part(opts, vehicle, data)
    (opts.out / "bench.json").write_text(json.dumps(data, indent=1) + "\n")
    (opts.out / "BENCH.md").write_text(report({**data, "plots_here": True}, scenarios) + paths_md)
    if opts.docs is not None and not opts.quick:
        opts.docs.parent.mkdir(parents=True, exist_ok=True)
        # what follows KEEP_MARKER in the file (figures of other benchmarks) is kept
        old = opts.docs.read_text() if opts.docs.exists() else ""
        tail = old[old.index(KEEP_MARKER):] if KEEP_MARKER in old else ""
        opts.docs.write_text(report({**data, "plots_here": False}, scenarios) + paths_md
                             + ("\n" + tail if tail else ""))
    return data


def _metrics_from(res, c: str, s: str, scen) -> list[dict]:
    """The four channels' bench rows of one simulation result."""
    steps = [d for d in scen.disturbances if d.kind == "step"]
    windows = [(d.start_s, d.start_s + d.duration_s + scen.gust_margin_s) for d in steps]
    starts = [d.start_s for d in scen.disturbances]
    amp = scen.reference.attitude_amplitude_rad
    sizes = {"z": scen.reference.altitude_m, "roll": amp[0], "pitch": amp[1], "yaw": amp[2]}
    out = []
    for ch in CHANNELS:
        m = channel_metrics(res.log, ch, settle_after_s=scen.settle_after_s, ref_size=sizes[ch],
                            windows=windows, first_disturbance_s=min(starts) if starts else None,
                            duration_s=scen.duration_s)
        out.append({"controller": c, "scenario": s, "channel": ch,
                    **{k: _num(v) for k, v in m.items()}})
    return out
