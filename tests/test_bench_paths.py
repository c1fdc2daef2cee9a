"""gvac bench's path part (gvac.sim.bench_paths): the targets judged on given figures, and the
table quoting them (the flights themselves: tests/test_position.py's bounds, `gvac bench --paths`)."""
from gvac.sim.bench_paths import PATH_CONTROLLERS, path_targets, paths_report


def _rows(figures):
    return [{"scenario": s, "controller": c, "rmse_3d_m": v, "max_3d_m": 2 * v}
            for s, by in figures.items() for c, v in zip(PATH_CONTROLLERS, by)]


def test_each_target_is_met_or_missed_on_its_own_figures():
    rows = _rows({"figure8": (0.009, 0.02, 0.05),          # ≤ 1 cm, and 0.45 × pid
                  "figure8-fast": (0.031, 0.5, 0.1),        # above 3 cm
                  "figure8-wind": (0.02, 0.03, 0.015)})     # above half pid, above geometric
    lines = path_targets(rows)
    assert lines[0] == "- `figure8`: `tuned` 9.000e-03 m; ≤ 1 cm: **met**; ≤ 0.5 × pid: **met** (×0.450)."
    assert "≤ 3 cm: **missed**" in lines[1] and "≤ 0.5 × pid: **met** (×0.062)" in lines[1]
    assert "≤ 0.5 × pid: **missed** (×0.667)" in lines[2] and "≤ geometric: **missed** (×1.333)" in lines[2]
    assert "geometric" not in lines[0]


def test_the_table_has_a_row_a_scenario_with_its_ratios():
    md = paths_report(_rows({"figure8": (0.004, 0.2, 0.02)}), "a CPU, 2 cores", "gvac bench --paths", "today")
    assert "| `figure8` | 4.000e-03 | 2.000e-01 | 2.000e-02 | 0.020 | 0.200 | 8.000e-03 | 4.000e-01 | 4.000e-02 |" in md
    assert "a CPU, 2 cores" in md and "`gvac bench --paths`" in md
