"""Config loader errors and the CLI's exit status; the law's purity."""
import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

import gvac.common.config as config

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("kind", config.KINDS)
def test_every_preset_loads(kind):
    names = config.preset_names(kind)
    assert names
    for n in names:
        config.load(kind, n)


@pytest.mark.parametrize("kind,data,match", [
    ("scenario", {"duration_s": -1}, r"bad\.yaml: duration_s: must be > 0.0 s, got -1"),
    ("scenario", {"durration_s": 3}, r"bad\.yaml: durration_s: unknown key"),
    ("scenario", {"reference": {"altitude_m": "high"}}, r"reference\.altitude_m: expected a number"),
    ("scenario", {"disturbances": [{"kind": "tornado"}]}, r"disturbances\[0\]: kind must be one of"),
    ("scenario", {"noise": {"rate_radps": float("nan")}}, r"noise\.rate_radps: NaN"),
    ("vehicle", {"inertia_kgm2": [0.03, 0.03]}, r"inertia_kgm2: expected a list of 3 values, got 2"),
    ("vehicle", {"mass_kg": 0}, r"mass_kg: must be > 0.0 kg"),
    ("controller", {"roll": {"gain": {"type": "VII"}}}, r"roll\.gain_v1: type must be one of"),
    ("controller", {"defaults": {"l1": -0.1}}, r"altitude\.l1: must be > 0.0"),
    ("controller", {"yaw": {"saturation_compensation": "yes"}}, r"yaw\.saturation_compensation: expected true or false"),
    ("controller", {"feedforward": "lqr"}, r"bad\.yaml: top level: feedforward must be one of none, rigid_body, got 'lqr'"),
    ("controller", {"yaw": {"vehicle_cut": "maybe"}}, r"bad\.yaml: yaw: vehicle_cut must be one of .*got 'maybe'"),
    ("controller", {"nominal_dt_s": 0.004}, r"bad\.yaml: nominal_dt_s: unknown key"),
    ("controller", {"altitude_priority_m": 0.0}, r"bad\.yaml: altitude_priority_m: must be > 0.0 m, got 0"),
    ("controller", {"delay_compensation": "soon"}, r"delay_compensation: expected a number or one of auto, off, got 'soon'"),
    ("controller", {"delay_compensation": -0.01}, r"delay_compensation: must be >= 0.0 s"),
    ("controller", {"kind": "pid", "delay_compensation": 2.0}, r"delay_compensation: must be <= 1.0 s"),
])
def test_bad_config_names_file_key_and_reason(tmp_path, kind, data, match):
    import yaml
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(config.ConfigError, match=match):
        config.load(kind, f)


def test_delay_compensation_values(tmp_path):
    """auto (default), off (also YAML's unquoted off, which reads as false), or seconds."""
    assert config.build("controller", {}).delay_compensation == "auto"
    f = tmp_path / "c.yaml"
    f.write_text("extends: tuned\ndelay_compensation: off\n")
    assert config.load("controller", f).delay_compensation == "off"
    f.write_text("kind: geometric\ndelay_compensation: 0.012\n")
    assert config.load("controller", f).delay_compensation == 0.012


def test_channel_overrides_merge_over_defaults():
    p = config.build("controller", {"defaults": {"l1": 0.3, "gain": {"k0": 4.0, "p1": 2.0}},
                                    "yaw": {"l1": 0.7, "gain_v2": {"p1": 9.0}}})
    assert p.roll.l1 == 0.3 and p.yaw.l1 == 0.7
    assert p.yaw.gain_v2.p1 == 9.0 and p.yaw.gain_v2.k0 == 4.0 and p.yaw.gain_v1.p1 == 2.0


def test_cli_exits_2_with_one_line_and_no_traceback(tmp_path):
    bad = tmp_path / "s.yaml"
    bad.write_text("reference: {altitude_m: -5}\n")
    r = subprocess.run([sys.executable, "-m", "gvac", "sim", "--scenario", str(bad), "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0
    assert "s.yaml: reference.altitude_m: must be >= 0.0 m, got -5" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.slow
def test_cli_sim_writes_metrics_log_and_plot(tmp_path):
    scen = tmp_path / "short.yaml"
    scen.write_text("duration_s: 3.0\nsettle_after_s: 2.0\n")
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "gvac", "sim", "--scenario", str(scen), "--out",
                        str(out), "--control-rate", "500"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert m["control_rate_hz"] == 500 and m["sim_time_s"] == 3.0
    rows = (out / "log.csv").read_text().splitlines()
    assert len(rows) == 1 + 1500
    assert (out / "tracking.png").read_bytes()[:4] == b"\x89PNG"


PURE = sorted(p.stem for p in (ROOT / "gvac" / "law").glob("*.py"))
FORBIDDEN = {"socket", "time", "pymavlink", "asyncio", "datetime", "select", "threading"}


@pytest.mark.parametrize("mod", PURE)
def test_control_law_modules_import_no_io_and_no_clock(mod):
    tree = ast.parse((ROOT / "gvac" / "law" / f"{mod}.py").read_text())
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names = [node.module]
        for n in names:
            assert n.split(".")[0] not in FORBIDDEN, f"gvac/law/{mod}.py imports {n}"


def test_importing_the_controller_loads_no_pymavlink_or_socket():
    code = ("import sys, gvac.law.registry; "
            "print(sorted(m for m in ('pymavlink', 'socket') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.stdout.strip() == "[]", r.stdout + r.stderr


def test_a_users_config_dir_comes_first_and_may_extend_a_shipped_preset(tmp_path, monkeypatch):
    (tmp_path / "controller").mkdir()
    (tmp_path / "scenario").mkdir()
    (tmp_path / "controller" / "mine.yaml").write_text("extends: tuned\ndelta: {delta_min: 0.05}\n")
    (tmp_path / "scenario" / "paper.yaml").write_text("duration_s: 2.0\nsettle_after_s: 1.0\n")
    monkeypatch.setenv(config.CONFIG_DIR_ENV, str(tmp_path))
    mine = config.load("controller", "mine")
    assert mine.delta.delta_min == 0.05 and mine.roll.omega_n == config.load("controller", "tuned").roll.omega_n
    assert config.load("scenario", "paper").duration_s == 2.0          # the user's shadows the shipped one
    assert config.load("scenario", "gust").duration_s == 30.0          # the shipped one still there
    assert "mine" in config.preset_names("controller") and "tuned" in config.preset_names("controller")


def test_a_users_preset_may_shadow_and_extend_the_shipped_one_of_the_same_name(tmp_path, monkeypatch):
    (tmp_path / "scenario").mkdir()
    (tmp_path / "scenario" / "gust.yaml").write_text("extends: gust\nduration_s: 3.0\n")
    (tmp_path / "scenario" / "loop.yaml").write_text("extends: loop\n")
    monkeypatch.setenv(config.CONFIG_DIR_ENV, str(tmp_path))
    mine = config.load("scenario", "gust")
    monkeypatch.delenv(config.CONFIG_DIR_ENV)
    shipped = config.load("scenario", "gust")
    assert mine.duration_s == 3.0 and shipped.duration_s == 30.0
    assert mine.disturbances == shipped.disturbances and mine.seed == shipped.seed
    with pytest.raises(config.ConfigError, match="extends itself"):
        config.load("scenario", tmp_path / "scenario" / "loop.yaml")


@pytest.mark.slow
def test_config_dir_on_the_command_line_from_another_directory(tmp_path):
    (tmp_path / "mine" / "scenario").mkdir(parents=True)
    (tmp_path / "mine" / "scenario" / "short.yaml").write_text("duration_s: 1.0\nsettle_after_s: 0.5\n")
    r = subprocess.run([sys.executable, "-m", "gvac", "sim", "--config-dir", "mine", "--scenario", "short",
                        "--out", "o", "--no-progress"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "o" / "metrics.json").read_text())["sim_time_s"] == 1.0
    r = subprocess.run([sys.executable, "-m", "gvac", "sim", "--config-dir", "nowhere", "--out", "o2"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and "GVAC_CONFIG_DIR" in r.stderr and "nowhere: no such folder" in r.stderr
    assert r.stderr.strip().count("\n") == 0 and not (tmp_path / "o2").exists()


def test_bench_writes_nothing_outside_out_unless_docs_is_given():
    from gvac.apps.cli import build_parser
    assert build_parser().parse_args(["bench"]).docs is None
    assert build_parser().parse_args(["bench", "--docs", "d.md"]).docs == "d.md"


def test_version_is_pyproject_version():
    import tomllib
    want = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    r = subprocess.run([sys.executable, "-m", "gvac", "--version"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and r.stdout.strip() == f"gvac {want}", r.stdout + r.stderr


def test_a_broken_yaml_names_its_line_and_column(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("extends: paper\nduration_s: 3.0\nseed: [1, 2\n")
    r = subprocess.run([sys.executable, "-m", "gvac", "sim", "--scenario", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2
    line = r.stderr.strip()
    assert line.count("\n") == 0 and f"{bad}: line 4, column 1: not valid YAML" in line, r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("cmd, wait, why", [
    (["fly", "--out", "o"], "0", "must be > 0 s and below the controller's lockstep patience 1.5 s (docs/law.md), got 0.0"),
    (["fly", "--out", "o"], "2", "below the controller's lockstep patience 1.5 s (docs/law.md), got 2.0"),
    (["sitl", "--max-time", "1"], "0", "must be > 0 s, got 0.0"),
    (["sitl", "--max-time", "1"], "inf", "must be finite, got inf")])
def test_a_lockstep_wait_out_of_range_is_refused_before_any_process(cmd, wait, why, tmp_path):
    r = subprocess.run([sys.executable, "-m", "gvac", *cmd, "--lockstep", "--lockstep-wait", wait],
                       capture_output=True, text=True, cwd=tmp_path, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "command line: --lockstep-wait: " in r.stderr and why in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()
