"""The report's sections on faults and on the ablation (issue 20), for one scenario's rows.

- Faults: per fault event (``fault_figures``' columns), controller and channel, the peak |e|
  after the event and the time to recover (back inside twice the pre-fault band) as median,
  quartiles and p95 over every run; a run that diverged counts as never recovered with an
  infinite peak, and the runs that never recovered are counted (their recovery is ``inf``: a
  quantile that falls among them reads ∞).
- Ablation: per variant (the base with one mechanism off), per draw the variant's figure minus
  the base's on the same draw (draws where both stayed within the divergence limits after
  settling, where the figures are taken: a yaw overshoot of the take-off does not void them), for the gust peak (if the
  scenario has gusts), each fault's peak and the RMSE; the median difference with a 95 %
  percentile-bootstrap interval (2000 resamples, ``default_rng((seed, 20))``). Above 0: with the
  mechanism off the error is larger, i.e. the mechanism buys that much.
"""
from __future__ import annotations

import math

import numpy as np

from gvac.law.controller import CHANNELS
from gvac.campaign.stats import bootstrap_median_ci, paired_differences, quantiles

UNIT = {"z": "m", "roll": "rad", "pitch": "rad", "yaw": "rad"}


def _f(x, fmt=".3g") -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    return "∞" if x == math.inf else format(x, fmt)


def event_names(cols: dict) -> list[str]:
    """The fault events the rows have figures for, in column order."""
    return [k.split(":")[1] for k in cols if k.startswith("fault:") and k.endswith(":t_s")
            and any(v is not None for v in cols[k])]


def _values(cols: dict, key: str, div: np.ndarray, fill: float) -> np.ndarray:
    v = np.array([math.nan if x is None else x for x in cols[key]], dtype=float)
    return np.where(div & np.isnan(v), fill, v)


def fault_figures(cols: dict, labels: list[str]) -> dict:
    """(event, controller, channel) → {"peak": quantiles, "recovery": quantiles, "never": k, "runs": n}."""
    ctrl, div = np.array(cols["controller"]), np.array(cols["diverged"], dtype=bool)
    out = {}
    for ev in event_names(cols):
        has = np.array([v is not None for v in cols[f"fault:{ev}:t_s"]])
        for ch in CHANNELS:
            peak = _values(cols, f"fault:{ev}:peak_{ch}", div, math.inf)
            rec = _values(cols, f"fault:{ev}:recovery_{ch}", div, math.inf)
            rec = np.where(div, math.inf, rec)
            for c in labels:
                m = (ctrl == c) & has
                out[(ev, c, ch)] = {"peak": quantiles(peak[m]), "recovery": quantiles(rec[m]),
                                    "never": int(np.sum(rec[m] == math.inf)), "runs": int(m.sum())}
    return out


def fault_section(r, suffix: str) -> list[str]:
    figs = fault_figures(r.cols, r.labels)
    r.figures["faults"] = figs
    events = event_names(r.cols)
    if not events:
        return []
    lines = ["## Faults: peak error after the fault and time to recover", "",
             "Per fault event, over every run (a diverged run: peak ∞, never recovered). Recovery: "
             "from the event (or the settling time, if later) until |e| stays within twice the "
             "pre-fault band up to the next event; 0 if it never left it, ∞ if it was outside at "
             "the end. Median [quartiles] p95.", ""]
    fig, axes = r.plt.subplots(len(events), 4, figsize=(14, 2.8 * len(events)), squeeze=False)
    for row, ev in enumerate(events):
        lines += [f"### `{ev}`", "", "| controller | channel | peak after | peak p95 | recovery [s] | "
                  "recovery p95 | never recovered |", "|---|---|---|---|---|---|---|"]
        for j, ch in enumerate(CHANNELS):
            data = []
            for c in r.labels:
                g = figs[(ev, c, ch)]
                p, q = g["peak"], g["recovery"]
                lines.append(f"| {c} | {ch} [{UNIT[ch]}] | {_f(p[1])} [{_f(p[0])}, {_f(p[2])}] | {_f(p[3])} | "
                             f"{_f(q[1])} [{_f(q[0])}, {_f(q[2])}] | {_f(q[3])} | {g['never']} / {g['runs']} |")
                v = _values(r.cols, f"fault:{ev}:peak_{ch}", r.div, math.nan)[(r.ctrl == c) & ~r.div]
                data.append(v[np.isfinite(v)] if np.isfinite(v).any() else [math.nan])
            ax = axes[row][j]
            ax.boxplot(data, showfliers=False)
            ax.set_xticks(range(1, len(r.labels) + 1), r.labels, rotation=30, ha="right", fontsize=7)
            ax.set_title(f"{ev}: peak {ch} [{UNIT[ch]}]", fontsize=9)
        lines.append("")
    name = f"faults{suffix}.png"
    _save(r, fig, name)
    return lines + [f"![fault peaks]({name})", ""]


def _save(r, fig, name: str) -> None:
    fig.tight_layout()
    fig.savefig(r.out / name, dpi=80)
    r.plt.close(fig)


def ablation_figures(cols: dict, base: str, variants, seed: int) -> dict:
    """(variant, figure, channel) → (draws, median change, lower, upper, base median)."""
    ctrl, draw = np.array(cols["controller"]), np.array(cols["draw"])
    div = ~settled_within_limits(cols)
    gust = np.array([math.nan if x is None else x for x in cols["peak_disturbed_z"]], dtype=float)
    keys = ([("gust peak", "peak_disturbed_{ch}")] if np.isfinite(gust).any() else []) + [
        (f"{ev} peak", f"fault:{ev}:peak_{{ch}}") for ev in event_names(cols)] + [("rmse", "rmse_{ch}")]
    rng = np.random.default_rng((seed, 20))
    out = {}
    for fig_name, pattern in keys:
        for ch in CHANNELS:
            v = np.array([math.nan if x is None else x for x in cols[pattern.format(ch=ch)]], dtype=float)
            b = {d: x for d, x, c, dv in zip(draw, v, ctrl, div) if c == base and not dv}
            for var in variants:
                a = {d: x for d, x, c, dv in zip(draw, v, ctrl, div) if c == var and not dv}
                diff = paired_differences(b, a)
                med, lo, hi = bootstrap_median_ci(diff, rng)
                base_med = float(np.median([x for x in b.values() if math.isfinite(x)])) if b else math.nan
                out[(var, fig_name, ch)] = (int(diff.size), med, lo, hi, base_med)
    return out


def settled_within_limits(cols: dict) -> np.ndarray:
    """Per row: every error finite and within the divergence limits (1 m, 1 rad) after settling,
    where every figure of the ablation is taken (a transient before it does not void them)."""
    ok = np.ones(len(cols["controller"]), dtype=bool)
    for ch in CHANNELS:
        v = np.array([math.nan if x is None else x for x in cols[f"max_abs_after_settle_{ch}"]], dtype=float)
        ok &= v <= 1.0          # NaN (a non-finite state) fails
    return ok


def _verdict(n, lo, hi) -> str:
    if n == 0:
        return "no pair"
    return "mechanism helps" if lo > 0 else "mechanism hurts" if hi < 0 else "no difference shown"


def ablation_section(r, camp, suffix: str) -> list[str]:
    if camp.ablation is None:
        return []
    base, variants = camp.ablation
    figs = ablation_figures(r.cols, base, variants, camp.seed)
    r.figures["ablation"] = figs
    lines = ["## Ablation: what each mechanism buys", "",
             f"Per draw, the figure of the variant (one mechanism off) minus that of `{base}` on the "
             "same draw (draws where both stayed within 1 m and 1 rad after settling, where the "
             "figures are taken); median change with a 95 % bootstrap "
             f"interval, and as a share of `{base}`'s median. Above 0: without the mechanism the error "
             "is larger.", "", "| variant | figure | channel | draws | median change | 95 % interval | "
             f"× `{base}` median | verdict |", "|---|---|---|---|---|---|---|---|"]
    for (var, fig_name, ch), (n, med, lo, hi, bm) in figs.items():
        rel = med / bm if bm and math.isfinite(bm) and bm > 0 else math.nan
        lines.append(f"| {var} | {fig_name} | {ch} [{UNIT[ch]}] | {n} | {_f(med, '+.3g')} | "
                     f"[{_f(lo, '+.3g')}, {_f(hi, '+.3g')}] | {_f(rel, '+.1%')} | {_verdict(n, lo, hi)} |")
    late = ~settled_within_limits(r.cols)
    lines += ["", "Diverged runs (whole run) / of them after settling: " + ", ".join(
        f"`{c}` {int(r.div[r.ctrl == c].sum())} / {int(late[r.ctrl == c].sum())}" for c in (base, *variants)), ""]
    return lines


def _margin(cols: dict, camp) -> np.ndarray:
    """k·T_max / (m g / 4) per row: above 1, the weak rotor can carry its quarter of the weight
    (in hover each rotor of an X quad must give m g / 4 for the torques, yaw among them, to
    balance: below 1 yaw cannot be held by any controller)."""
    v = camp.vehicle
    k = np.array(cols["fault_effectiveness"], dtype=float)
    t_max = np.array(cols["motor_thrust_max_n"], dtype=float)
    mass = v.mass_kg * camp.scenario.mismatch.mass_scale * np.array(cols["mass_scale"], dtype=float)
    return k * t_max / (mass * v.gravity_mps2 / 4.0)


def rotor_section(r, camp) -> list[str]:
    """Failure rate by the weak rotor's k, and on the draws where hover stays feasible."""
    from gvac.campaign.stats import wilson_interval
    if "fault_effectiveness" not in r.cols or "rotor_loe" not in event_names(r.cols):
        return []
    k = np.array(r.cols["fault_effectiveness"], dtype=float)
    margin = _margin(r.cols, camp)
    bins = np.round(np.arange(math.floor(k.min() * 10) / 10, 1.0001, 0.1), 10)
    heads = [f"k ∈ [{a:g}, {b:g})" for a, b in zip(bins, bins[1:])] + ["k·T_max ≥ m g/4", "k·T_max ≥ 1.1 m g/4"]
    masks = [(k >= a) & ((k < b) if b < 1.0 else (k <= b)) for a, b in zip(bins, bins[1:])] + [margin >= 1.0, margin >= 1.1]
    lines = ["## Failure rate by the weak rotor's effectiveness", "",
             "Diverged / runs [95 % Wilson interval] per band of k, and on the draws where the weak "
             "rotor can still give its quarter of the (dispersed) weight (k·T_max ≥ m g/4; with 10 % "
             "to spare): below that no thrust split balances roll, pitch and yaw at once, and yaw runs "
             "away whatever the controller.", "",
             "| controller | " + " | ".join(heads) + " |", "|---|" + "---|" * len(heads)]
    r.figures["rotor"] = {}
    for c in r.labels:
        cells = []
        for h, m in zip(heads, masks):
            sel = (r.ctrl == c) & m
            d, n = int(r.div[sel].sum()), int(sel.sum())
            lo, hi = wilson_interval(d, n)
            r.figures["rotor"][(c, h)] = (d, n, lo, hi)
            cells.append(f"{d}/{n} [{_f(lo, '.2%')}, {_f(hi, '.2%')}]")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    yaw_only = r.div & np.all([np.array(r.cols[f"max_abs_after_settle_{ch}"], dtype=float) <= 1.0
                               for ch in ("z", "roll", "pitch")], axis=0)
    lines += ["", "Of the diverged runs, those whose altitude stayed within 1 m and roll and pitch within "
              "1 rad after settling (yaw alone ran away): " + ", ".join(
                  f"`{c}` {int(yaw_only[r.ctrl == c].sum())}/{int(r.div[r.ctrl == c].sum())}" for c in r.labels), ""]
    return lines
