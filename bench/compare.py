"""Issue 12's figures, before beside after, as Markdown (asserts nothing).

    python bench/compare.py BEFORE.json AFTER_BENCH.json

BEFORE.json: rows of ``bench/figures.py --json`` run on the code before the change; AFTER:
the ``bench.json`` of a full ``gvac bench``. Prints the tables of docs/benchmarks.md's
"Issue 12" section: `aggressive` RMSE of `tuned` and PID; the best gain type's peak |e| in
the step gusts over `static`'s; `tuned-ff` against the geometric controller.
"""
from __future__ import annotations

import json
import sys

GVAC_TYPES = ("gvac-I", "gvac-II", "gvac-III", "gvac-IV", "gvac-V", "gvac-VI")
CH = ("z", "roll", "pitch", "yaw")


def load(path: str) -> dict:
    data = json.load(open(path))
    rows = data["results"] if isinstance(data, dict) else data
    return {(r["controller"], r["scenario"], r["channel"]): r for r in rows}


def peak_ratio(r: dict, scen: str, ch: str) -> tuple[float, str]:
    best = min(GVAC_TYPES, key=lambda g: r[g, scen, ch]["peak_disturbed"])
    return r[best, scen, ch]["peak_disturbed"] / r["static", scen, ch]["peak_disturbed"], best


def main() -> None:
    before, after = load(sys.argv[1]), load(sys.argv[2])
    out = ["| `aggressive`, RMSE over t ≥ 10 s | z [m] | roll [rad] | pitch [rad] | yaw [rad] |",
           "|---|---|---|---|---|"]
    for c, label in (("gvac-I", "`tuned`"), ("static", "`static`"), ("pid", "`pid`"), ("geometric", "`geometric`")):
        for name, r in (("before", before), ("after", after)):
            out.append(f"| {label} {name} | " + " | ".join(f"{r[c, 'aggressive', ch]['rmse']:.3g}" for ch in CH) + " |")
    out.append("| `tuned-ff` after | " + " | ".join(f"{after['tuned-ff', 'aggressive', ch]['rmse']:.3g}" for ch in CH) + " |")
    out += ["", "| peak \\|e\\| in the step gusts, best of `gvac-I`…`VI` / `static` | z | roll | pitch | yaw |",
            "|---|---|---|---|---|"]
    for s in ("steps", "gust"):
        for name, r in (("before", before), ("after", after)):
            cells = []
            for ch in CH:
                x, best = peak_ratio(r, s, ch)
                cells.append(f"{x:.2f} ({best})")
            out.append(f"| {s} {name} | " + " | ".join(cells) + " |")
    out += ["", "| RMSE / geometric's (after) | z | roll | pitch | yaw |", "|---|---|---|---|---|"]
    for s in ("paper", "mismatch", "aggressive", "steps", "gust", "latency", "rate-100"):
        if ("tuned-ff", s, "z") not in after:
            continue
        for c in ("tuned-ff", "gvac-I"):
            out.append(f"| {s}: `{c if c != 'gvac-I' else 'tuned'}` | " + " | ".join(
                f"{after[c, s, ch]['rmse'] / after['geometric', s, ch]['rmse']:.2f}" for ch in CH) + " |")
    print("\n".join(out))


if __name__ == "__main__":
    main()
