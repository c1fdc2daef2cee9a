"""DIR/report.md and its plots from a campaign's rows (DIR/runs.parquet).

- RMSE (after settling) per controller and channel: quartiles and a box plot;
- failure rate (``diverged``) per controller with its 95 % Wilson score interval;
- sensitivity: Spearman's rank correlation of each channel's RMSE with each dispersed
  parameter, per controller, and scatter plots;
- the article's claim that function gains reject disturbances better than static gains:
  per draw, the ratio of gust peaks (max |e| in the step gusts' windows) of the ``tuned``
  controller to the ``static`` one, on the same draw; the median ratio per channel with a
  95 % percentile-bootstrap interval (2000 resamples of the draws, seeded by the campaign).
"""
from __future__ import annotations

import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from gvac.law.controller import CHANNELS
from gvac.campaign.fault_spec import FAULT_DISPERSIONS
from gvac.campaign.spec import DISPERSIONS, Campaign
from gvac.campaign.stats import Z95, bootstrap_median_ci, wilson_interval  # noqa: F401

UNIT = {"z": "m", "roll": "rad", "pitch": "rad", "yaw": "rad"}


def rankdata(x: np.ndarray) -> np.ndarray:
    """Ranks 0..n−1, ties given their average rank."""
    order = np.argsort(x, kind="stable")
    ranks = np.empty(len(x))
    ranks[order] = np.arange(len(x))
    _, inv = np.unique(x, return_inverse=True)
    return (np.bincount(inv, ranks) / np.bincount(inv))[inv]


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return math.nan
    rx, ry = rankdata(x[ok]), rankdata(y[ok])
    if rx.std() == 0.0 or ry.std() == 0.0:
        return math.nan
    return float(np.corrcoef(rx, ry)[0, 1])


def dispersed_columns(cols: dict) -> list[str]:
    """The draw parameters that vary in the rows (dispersions and random sweeps)."""
    names = []
    for k in DISPERSIONS:
        names += [f"{k}_{a}" for a in "xyz"] if k == "inertia_scale" else [k]
    names += [k for k in FAULT_DISPERSIONS]
    names += [c for c in cols if c.startswith("param:")]
    out = []
    for c in names:
        if c in cols:
            v = np.array([np.nan if x is None else x for x in cols[c]], dtype=float)
            if np.nanmax(v) > np.nanmin(v):
                out.append(c)
    return out


def claim_ratios(cols: dict, tuned: str, static: str) -> dict:
    """channel → per-draw ratios of gust peaks, tuned / static, on draws where both flew."""
    ctrl = np.array(cols["controller"])
    draw = np.array(cols["draw"])
    out = {}
    for ch in CHANNELS:
        peak = np.array([np.nan if x is None else x for x in cols[f"peak_disturbed_{ch}"]], dtype=float)
        div = np.array(cols["diverged"], dtype=bool)
        a = {d: p for d, p, c, dv in zip(draw, peak, ctrl, div) if c == tuned and not dv}
        b = {d: p for d, p, c, dv in zip(draw, peak, ctrl, div) if c == static and not dv}
        both = sorted(d for d in a if d in b and np.isfinite(a[d]) and np.isfinite(b[d]) and b[d] > 0)
        out[ch] = np.array([a[d] / b[d] for d in both])
    return out


def _f(x, fmt=".3g") -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def write_report(table, camp: Campaign, out: Path) -> dict:
    """report.md and rmse.png, failure.png, sensitivity.png, claim.png (faults.png with faults)
    in ``out``; returns the figures (also what tests check). With several scenarios: the
    failure rate over all of them first, then each scenario's sections and figures (named
    ``…-SCENARIO.png``); the figures then are ``{"failure": …, "scenarios": {name: …}}``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = table.to_pydict()
    names = list(camp.scenarios)
    lines = [f"# Campaign `{Path(camp.source).name}`", "",
             f"{camp.draws} draws × {len(camp.controllers)} controllers × {len(names)} scenario(s) = "
             f"{len(cols['controller'])} runs, campaign seed {camp.seed}. Every controller flew the same "
             "draws. RMSE and max |e| are after the scenario's settling time; `diverged`: any |error| "
             "above 1 m or 1 rad, or a non-finite state.", ""]
    if len(names) == 1:
        body, figures = _scenario_report(plt, out, cols, camp, names[0], "")
        (out / "report.md").write_text("\n".join(lines + body) + "\n")
        return figures
    r = _namespace(plt, out, cols, camp)
    lines += ["## Failure rate over all scenarios", ""] + _failure_section(r, "")[2:]
    figures = {"failure": r.figures["failure"], "scenarios": {}}
    for j, name in enumerate(names):
        keep = [i for i, s in enumerate(cols["scenario"]) if s == name]
        sub = {k: [v[i] for i in keep] for k, v in cols.items()}
        body, figures["scenarios"][name] = _scenario_report(plt, out, sub, camp, name, _suffix(names, j))
        lines += [f"# Scenario `{name}`", ""] + [("#" + x if x.startswith("## ") else x) for x in body]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return figures


def _suffix(names: list[str], j: int) -> str:
    """``-NAME`` for scenario j's figures: a path's stem, its place added if two stems agree."""
    stems = [re.sub(r"[^A-Za-z0-9_.-]", "_", Path(n).stem) for n in names]
    return f"-{stems[j]}" if stems.count(stems[j]) == 1 else f"-{j}-{stems[j]}"


def _namespace(plt, out, cols, camp):
    return SimpleNamespace(plt=plt, out=out, cols=cols, ctrl=np.array(cols["controller"]),
                           labels=list(camp.controllers), div=np.array(cols["diverged"], dtype=bool),
                           figures={"failure": {}, "rmse": {}, "sensitivity": {}, "claim": {}})


def _scenario_report(plt, out, cols, camp, name: str, suffix: str) -> tuple[list[str], dict]:
    """One scenario's sections (the rows of that scenario) and its figures."""
    from gvac.campaign.fault_report import ablation_section, fault_section, rotor_section
    r = _namespace(plt, out, cols, camp)
    scen = camp.scenarios[name]
    lines = [f"The `{name}` scenario: {scen.duration_s:g} s, physics {scen.physics_rate_hz:g} Hz, control "
             f"{scen.control_rate_hz:g} Hz, settled after {scen.settle_after_s:g} s.", ""]
    lines += (_failure_section(r, suffix) + _rmse_section(r, suffix) + _sensitivity_section(r, suffix)
              + _claim_section(r, camp, suffix) + fault_section(r, suffix) + rotor_section(r, camp)
              + ablation_section(r, camp, suffix))
    return lines, r.figures


def _save(r, fig, name: str, dpi: int = 110) -> None:
    fig.tight_layout()
    fig.savefig(r.out / name, dpi=dpi)
    r.plt.close(fig)


def _column(r, name: str) -> np.ndarray:
    return np.array([np.nan if x is None else x for x in r.cols[name]], dtype=float)


def _failure_section(r, suffix: str) -> list[str]:
    lines = ["## Failure rate", "", "| controller | diverged | runs | rate | 95 % Wilson interval |",
             "|---|---|---|---|---|"]
    fig, ax = r.plt.subplots(figsize=(max(4, 1.2 * len(r.labels)), 3))
    for i, c in enumerate(r.labels):
        m = r.ctrl == c
        k, n = int(r.div[m].sum()), int(m.sum())
        lo, hi = wilson_interval(k, n)
        r.figures["failure"][c] = (k, n, lo, hi)
        rate = k / n if n else math.nan
        lines.append(f"| {c} | {k} | {n} | {_f(rate)} | [{_f(lo)}, {_f(hi)}] |")
        ax.errorbar([i], [rate], yerr=[[max(0.0, rate - lo)], [max(0.0, hi - rate)]], fmt="o", capsize=4)
    ax.set_xticks(range(len(r.labels)), r.labels, rotation=30, ha="right")
    ax.set_ylabel("failure rate (95 % Wilson)")
    _save(r, fig, f"failure{suffix}.png")
    return lines + ["", f"![failure rate](failure{suffix}.png)", ""]


def _rmse_section(r, suffix: str) -> list[str]:
    lines = ["## RMSE after settling (runs that did not diverge)", "",
             "| controller | channel | median | quartiles | p95 |", "|---|---|---|---|---|"]
    fig, axes = r.plt.subplots(1, 4, figsize=(14, 3.6))
    for ax, ch in zip(axes, CHANNELS):
        v = _column(r, f"rmse_{ch}")
        data = []
        for c in r.labels:
            x = v[(r.ctrl == c) & ~r.div & np.isfinite(v)]
            data.append(x)
            q = np.quantile(x, [0.25, 0.5, 0.75, 0.95]) if x.size else [math.nan] * 4
            r.figures["rmse"][(c, ch)] = tuple(float(a) for a in q)
            lines.append(f"| {c} | {ch} [{UNIT[ch]}] | {_f(q[1])} | {_f(q[0])} – {_f(q[2])} | {_f(q[3])} |")
        ax.boxplot([d if d.size else [np.nan] for d in data], showfliers=True)
        ax.set_xticks(range(1, len(r.labels) + 1), r.labels, rotation=30, ha="right")
        if any((d > 0).any() for d in data):     # a noise-free hover's attitude RMSE is 0
            ax.set_yscale("log")
        ax.set_title(f"RMSE {ch} [{UNIT[ch]}]")
    _save(r, fig, f"rmse{suffix}.png")
    return lines + ["", f"![RMSE distributions](rmse{suffix}.png)", ""]


def _sensitivity_section(r, suffix: str) -> list[str]:
    params = dispersed_columns(r.cols)
    lines = ["## Sensitivity of RMSE to the dispersed parameters", "",
             "Spearman's rank correlation of each channel's RMSE with each parameter (runs that did "
             "not diverge); |ρ| near 1: the parameter orders the RMSE.", ""]
    if not params:
        return lines + ["No parameter was dispersed.", ""]
    lines += ["| parameter | controller | " + " | ".join(f"ρ {ch}" for ch in CHANNELS) + " |",
              "|---|---|" + "---|" * len(CHANNELS)]
    fig, axes = r.plt.subplots(len(params), 4, figsize=(12, 1.9 * len(params)), squeeze=False)
    for row, p in enumerate(params):
        pv = _column(r, p)
        for c in r.labels:
            m = (r.ctrl == c) & ~r.div
            rho = []
            for j, ch in enumerate(CHANNELS):
                v = _column(r, f"rmse_{ch}")
                rho.append(spearman(pv[m], v[m]))
                axes[row][j].scatter(pv[m], v[m], s=2, label=c, rasterized=True)
                if (v[m] > 0).any():
                    axes[row][j].set_yscale("log")
                axes[row][j].set_xlabel(p)
                axes[row][j].set_ylabel(f"RMSE {ch}")
            r.figures["sensitivity"][(p, c)] = rho
            if not all(math.isnan(x) for x in rho):
                lines.append(f"| {p} | {c} | " + " | ".join(_f(x, "+.2f") for x in rho) + " |")
    axes[0][0].legend(fontsize=7)
    _save(r, fig, f"sensitivity{suffix}.png", dpi=55)
    return lines + ["", f"![sensitivity](sensitivity{suffix}.png)", ""]


def _claim_section(r, camp: Campaign, suffix: str) -> list[str]:
    lines = ["## Claim: function gains reject disturbances better than static gains", ""]
    if camp.claim is None:
        return lines + ["The campaign has no `tuned`/`static` pair (`claim:`).", ""]
    tuned, static = camp.claim
    ratios = claim_ratios(r.cols, tuned, static)
    rng = np.random.default_rng(camp.seed)
    lines += [f"Per draw, gust peak of `{tuned}` / gust peak of `{static}` on the same draw "
              f"(draws where both flew); median with a 95 % bootstrap interval. Below 1: `{tuned}` "
              "rejects the gusts better.", "",
              "| channel | draws | median ratio | 95 % interval | verdict |", "|---|---|---|---|---|"]
    fig, axes = r.plt.subplots(1, 4, figsize=(14, 3))
    for ax, ch in zip(axes, CHANNELS):
        x = ratios[ch]
        med, lo, hi = bootstrap_median_ci(x, rng)
        verdict = ("no gust in the rows" if x.size == 0 else
                   f"{tuned} better" if hi < 1.0 else f"{static} better" if lo > 1.0 else "no difference shown")
        r.figures["claim"][ch] = (int(x.size), med, lo, hi, verdict)
        lines.append(f"| {ch} | {x.size} | {_f(med, '.4f')} | [{_f(lo, '.4f')}, {_f(hi, '.4f')}] | {verdict} |")
        if x.size and (x > 0).all():
            ax.hist(x, bins=np.geomspace(x.min(), x.max(), 41) if x.max() > x.min() else 10)
            ax.set_xscale("log")
            ax.axvline(1.0, color="k", lw=0.8)
        ax.set_title(f"gust peak ratio {ch}")
    _save(r, fig, f"claim{suffix}.png")
    return lines + ["", f"![claim](claim{suffix}.png)", ""]
