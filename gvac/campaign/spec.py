"""A campaign file: what to fly (controllers, scenario, draws) and what to disperse.

Every controller flies the same draws (a paired comparison). Draw i's values come only from
the campaign seed and i: each dispersion has its own stream
``SeedSequence(seed, spawn_key=(i, 2, k))`` (k: the dispersion's place in ``DISPERSIONS``),
random controller sweeps ``(i, 3, j)`` (j: the sweep's place in the file), and the plant's own seed (disturbances and sensor
noise) is drawn from ``(i, 1)``; so no result depends on how the draws are cut into chunks,
on the number of workers, or on which other dispersions the file names.

Keys (a bad or unknown one is refused with the file and the key named):

    seed: 1                       # campaign seed (integer ≥ 0)
    draws: 12                     # number of draws; runs = draws × controllers
    chunk_size: 4                 # draws per Dask task (default 250)
    scenario: gust                # preset name or path, or a list of them (and vehicle: default)
    duration_s: 10                # optional: override the scenario's duration
    controllers: [tuned, static, pid]     # preset names or paths
    sweeps:                       # optional, over controller parameters (dotted YAML keys)
      - {controller: tuned, param: defaults.l1, grid: [0.3, 0.5]}      # new controllers
      - {controller: tuned, param: roll.gain_v1.p1, dist: uniform, low: 100, high: 500}  # per draw
    dispersions:                  # each {dist: …, bounds}; see DISPERSIONS and DISTRIBUTIONS
      mass_scale: {dist: normal, mean: 1.0, std: 0.05, low: 0.85, high: 1.15}
    claim: {tuned: tuned, static: static}  # the pair of the gust-peak comparison
    ablation: {base: tuned, variants: [no-adaptation]}   # paired changes variant − base

With a list of scenarios every scenario flies every controller on the same draws (the same
values of draw i in each); the faults' dispersions (``fault_spec.FAULT_DISPERSIONS``) set the
fields of the scenarios' faults.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flight_common.vehicle import VehicleParams

import gvac.common.config as config
from gvac.sim.batch import Flight
from gvac.common.config import ConfigError
from gvac.common.scenario import ScenarioParams
from gvac.campaign.dists import DISTRIBUTIONS, Dist, _fail, _number, parse_dist  # noqa: F401
from gvac.campaign.fault_spec import (FAULT_DISPERSIONS, dispersed_faults, fault_draw_values,
                                      parse_fault_dispersion)

# name → (what it does, default value when not dispersed, integer?)
DISPERSIONS = {
    "mass_scale": ("true mass = nominal × value (the controller keeps the nominal)", 1.0, False),
    "inertia_scale": ("true Jx, Jy, Jz = nominal × value, one value per axis", 1.0, False),
    "motor_time_constant_s": ("the rotors' first-order lag [s]", None, False),
    "motor_thrust_max_n": ("the rotors' maximum thrust [N] (the controller keeps the nominal)", None, False),
    "gust_scale": ("every step gust's force and torque × value", 1.0, False),
    "gust_time_shift_s": ("every step gust starts value [s] later", 0.0, False),
    "gust_direction_rad": ("every step gust's force turned by value [rad] about NED down", 0.0, False),
    "turbulence_scale": ("the turbulence's σ × value", 1.0, False),
    "noise_scale": ("every sensor-noise σ × value", 1.0, False),
    "latency_steps": ("control latency in control steps (integer ≥ 0)", 0, True),
}
MINIMUM = {"mass_scale": (0.0, True), "inertia_scale": (0.0, True), "motor_time_constant_s": (0.0, True),
           "motor_thrust_max_n": (0.0, True), "gust_scale": (0.0, False), "turbulence_scale": (0.0, False),
           "noise_scale": (0.0, False), "latency_steps": (0, False)}    # (least value, excluded?)
TOP_KEYS = ("seed", "draws", "chunk_size", "scenario", "vehicle", "duration_s", "controllers",
            "sweeps", "dispersions", "claim", "ablation")


@dataclass(frozen=True)
class Sweep:
    controller: str
    param: str
    grid: tuple | None = None
    dist: Dist | None = None
    index: int = 0               # its place in the file's sweeps: its random stream

    @property
    def column(self) -> str:
        return f"param:{self.controller}:{self.param}"


@dataclass(frozen=True)
class Campaign:
    source: str
    seed: int
    draws: int
    chunk_size: int
    vehicle: VehicleParams
    scenario: ScenarioParams
    controllers: dict            # label → (params, random sweeps of that label)
    dispersions: dict = field(default_factory=dict)   # name → Dist
    claim: tuple[str, str] | None = None
    scenario_name: str = ""
    scenarios: dict = field(default_factory=dict)     # name → ScenarioParams, in the file's order
    ablation: tuple[str, tuple[str, ...]] | None = None   # (base, variants)

    def chunks(self) -> list[tuple[str, str, int, int]]:
        """(scenario, controller label, first draw, end draw) of every Dask task, in a fixed order."""
        return [(s, c, a, min(a + self.chunk_size, self.draws)) for s in self.scenarios
                for c in self.controllers for a in range(0, self.draws, self.chunk_size)]


def _dotted(param: str, value) -> dict:
    out = value
    for part in reversed(param.split(".")):
        out = {part: out}
    return out


def controller_variant(name: str, overrides: dict, source: str, key: str):
    """The controller preset ``name`` with dotted-key overrides, built and validated."""
    path = config.resolve("controller", name)
    if not path.is_file():
        _fail(source, key, f"no such controller {name!r} (presets: {', '.join(config.preset_names('controller'))})")
    data = config._read_with_extends("controller", path, ())
    for p, v in overrides.items():
        data = config._merge(data, _dotted(p, v))
    try:
        return config.build("controller", data, f"{source}: {key} ({name})")
    except ConfigError as e:
        raise ConfigError(str(e)) from None


def load_campaign(path: str | Path) -> Campaign:
    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise ConfigError(f"{src}: no such campaign file")
    data = config.read_yaml(path)
    for k in data:
        if k not in TOP_KEYS:
            _fail(src, k, f"unknown key (allowed: {', '.join(TOP_KEYS)})")
    for k in ("draws", "controllers", "scenario"):
        if k not in data:
            _fail(src, k, "missing")
    seed = _number(src, "seed", data.get("seed", 0), integer=True, lo=0)
    draws = _number(src, "draws", data["draws"], integer=True, lo=1)
    chunk = _number(src, "chunk_size", data.get("chunk_size", 250), integer=True, lo=1)
    vehicle = config.load("vehicle", str(data.get("vehicle", "default")))
    scens = _scenarios(src, data)
    controllers = _controllers(src, data)
    disp = _dispersions(src, data, min(s.duration_s for s in scens.values()))
    claim = _claim(src, data, controllers)
    first = next(iter(scens))
    return Campaign(src, seed, draws, chunk, vehicle, scens[first], controllers, disp, claim, first,
                    scens, _ablation(src, data, controllers))


def _scenarios(src: str, data: dict) -> dict:
    """label → scenario of the file's ``scenario`` (one name or a list); a preset's label is its
    name, a file's its stem (the rows' ``scenario`` column: not where the file lies)."""
    names = data["scenario"] if isinstance(data["scenario"], list) else [data["scenario"]]
    if not names or not all(isinstance(n, str) and n for n in names):
        _fail(src, "scenario", f"expected a scenario name or a list of names, got {data['scenario']!r}")
    labels = [Path(n).stem if n.endswith((".yaml", ".yml")) else n for n in names]
    if len(set(labels)) != len(labels):
        _fail(src, "scenario", f"two scenarios have one name ({', '.join(labels)}): the rows could not tell them apart")
    return {lab: _scenario(src, data, n) for lab, n in zip(labels, names)}


def _ablation(src: str, data: dict, controllers: dict):
    """(base, variants) of the ablation's paired comparison, or None."""
    ab = data.get("ablation")
    if ab is None:
        return None
    if not isinstance(ab, dict) or set(ab) != {"base", "variants"} or not isinstance(ab["variants"], list):
        _fail(src, "ablation", "expected {base: CONTROLLER, variants: [CONTROLLER, …]}")
    for k, c in [("base", ab["base"])] + [(f"variants[{i}]", c) for i, c in enumerate(ab["variants"])]:
        if c not in controllers:
            _fail(src, f"ablation.{k}", f"must be one of the controllers, got {c!r}")
    return (ab["base"], tuple(ab["variants"]))


def _scenario(src: str, data: dict, name: str):
    """Scenario ``name``, with the file's ``duration_s`` if it sets one."""
    scen = config.load("scenario", name)
    if "duration_s" in data:
        dur = _number(src, "duration_s", data["duration_s"], lo=0)
        if dur <= scen.settle_after_s:
            _fail(src, "duration_s", f"must exceed the scenario's settle_after_s ({scen.settle_after_s} s)")
        scen = dataclasses.replace(scen, duration_s=float(dur))
    return scen


def _controllers(src: str, data: dict) -> dict:
    """label → (controller parameters, its random sweeps): the named controllers, then one
    variant per grid value of each grid sweep."""
    ctrls = data["controllers"]
    if not isinstance(ctrls, list) or not ctrls or not all(isinstance(c, str) for c in ctrls):
        _fail(src, "controllers", "expected a non-empty list of controller preset names or paths")
    if len(set(ctrls)) != len(ctrls):
        _fail(src, "controllers", "a controller is named twice")
    controllers = {c: (controller_variant(c, {}, src, f"controllers[{i}]"), ()) for i, c in enumerate(ctrls)}
    for i, sw in enumerate(data.get("sweeps") or []):
        _add_sweep(src, i, sw, ctrls, controllers)
    return controllers


def _add_sweep(src: str, i: int, sw, ctrls: list, controllers: dict) -> None:
    """Sweep ``i`` of the file checked and added to ``controllers``."""
    key = f"sweeps[{i}]"
    if not isinstance(sw, dict):
        _fail(src, key, "expected a mapping")
    for k in sw:
        if k not in ("controller", "param", "grid", "dist", "low", "high", "mean", "std", "values"):
            _fail(src, f"{key}.{k}", "unknown key (allowed: controller, param, grid, or a dist)")
    c, p = sw.get("controller"), sw.get("param")
    if c not in controllers:
        _fail(src, f"{key}.controller", f"must be one of the controllers ({', '.join(ctrls)}), got {c!r}")
    if not isinstance(p, str) or not p:
        _fail(src, f"{key}.param", "expected a dotted controller key, e.g. defaults.l1")
    if ("grid" in sw) == ("dist" in sw):
        _fail(src, key, "give either grid: [values] or dist: … with its bounds")
    if "grid" in sw:
        grid = sw["grid"]
        if not isinstance(grid, list) or not grid:
            _fail(src, f"{key}.grid", "expected a non-empty list")
        for v in grid:
            label = f"{c}[{p}={v}]"
            controllers[label] = (controller_variant(c, {p: v}, src, f"{key}.grid"), ())
        return
    dist = parse_dist(src, key, {k: v for k, v in sw.items() if k not in ("controller", "param")})
    for bound in ("low", "high"):           # both ends must build
        if bound in dist.args:
            controller_variant(c, {p: dist.args[bound]}, src, f"{key}.{bound}")
    params, sweeps = controllers[c]
    controllers[c] = (params, sweeps + (Sweep(c, p, dist=dist, index=i),))


def _dispersions(src: str, data: dict, duration_s: float) -> dict:
    disp = {}
    for k, d in (data.get("dispersions") or {}).items():
        if k in FAULT_DISPERSIONS:
            disp[k] = parse_fault_dispersion(src, k, d, duration_s)
            continue
        if k not in DISPERSIONS:
            _fail(src, f"dispersions.{k}", "unknown dispersion (allowed: "
                  f"{', '.join((*DISPERSIONS, *FAULT_DISPERSIONS))})")
        disp[k] = parse_dist(src, f"dispersions.{k}", d, integer=DISPERSIONS[k][2])
        lo = disp[k].args.get("low", min(disp[k].args.get("values", (0,))))
        least, open_ = MINIMUM.get(k, (-math.inf, False))
        if lo < least or (open_ and lo == least):
            _fail(src, f"dispersions.{k}.low", f"must be {'>' if open_ else '≥'} {least:g}, got {lo}")
    return disp


def _claim(src: str, data: dict, controllers: dict):
    """(tuned, static) labels of the claim's pair, or None."""
    if "claim" not in data:
        return ("tuned", "static") if "tuned" in controllers and "static" in controllers else None
    cl = data["claim"]
    if not isinstance(cl, dict) or set(cl) != {"tuned", "static"}:
        _fail(src, "claim", "expected {tuned: CONTROLLER, static: CONTROLLER}")
    for k in ("tuned", "static"):
        if cl[k] not in controllers:
            _fail(src, f"claim.{k}", f"must be one of the controllers, got {cl[k]!r}")
    return (cl["tuned"], cl["static"])


def plant_seed(seed: int, i: int) -> int:
    return int(np.random.SeedSequence(seed, spawn_key=(i, 1)).generate_state(1, np.uint64)[0] >> 1)


def draw_values(camp: Campaign, i: int) -> dict:
    """The dispersed values of draw i (the default of every dispersion not named)."""
    v0 = camp.vehicle
    out = {"seed": plant_seed(camp.seed, i)}
    for k_idx, (name, (_, default, integer)) in enumerate(DISPERSIONS.items()):
        dist = camp.dispersions.get(name)
        size = 3 if name == "inertia_scale" else None
        if dist is None:
            if name == "motor_time_constant_s":
                default = v0.motor_time_constant_s
            elif name == "motor_thrust_max_n":
                default = v0.motor_thrust_max_n
            val = [default] * 3 if size else default
        else:
            rng = np.random.default_rng(np.random.SeedSequence(camp.seed, spawn_key=(i, 2, k_idx)))
            val = dist.sample(rng, size)
            val = [float(x) for x in val] if size else (int(val) if integer else float(val))
        if size:
            out.update({f"{name}_{ax}": float(x) for ax, x in zip("xyz", val)})
        else:
            out[name] = val
    return {**out, **fault_draw_values(camp.seed, camp.dispersions, i)}


def sweep_values(camp: Campaign, label: str, i: int) -> dict:
    """column → value of the random controller sweeps of ``label`` in draw i."""
    out = {}
    for sw in camp.controllers[label][1]:
        rng = np.random.default_rng(np.random.SeedSequence(camp.seed, spawn_key=(i, 3, sw.index)))
        v = sw.dist.sample(rng)
        out[sw.column] = int(v) if sw.dist.kind == "integers" else float(v)
    return out


def _turn(f, angle: float):
    c, s = math.cos(angle), math.sin(angle)
    return (c * f[0] - s * f[1], s * f[0] + c * f[1], f[2])


def dispersed_flight(camp: Campaign, params, values: dict, scenario: str | None = None) -> Flight:
    """The flight of one draw (``draw_values``) in ``scenario`` (default: the first) with
    controller ``params``."""
    scen, v0 = camp.scenarios[scenario or camp.scenario_name], camp.vehicle
    g, ts, ang, tb = (values["gust_scale"], values["gust_time_shift_s"], values["gust_direction_rad"],
                      values["turbulence_scale"])
    dist = []
    for d in scen.disturbances:
        if d.kind == "step":
            d = dataclasses.replace(d, force_ned_n=tuple(g * x for x in _turn(d.force_ned_n, ang)),
                                    torque_frd_nm=tuple(g * x for x in d.torque_frd_nm),
                                    start_s=max(0.0, d.start_s + ts))
        elif d.kind == "turbulence":
            d = dataclasses.replace(d, force_ned_n=tuple(tb * x for x in d.force_ned_n),
                                    torque_frd_nm=tuple(tb * x for x in d.torque_frd_nm))
        dist.append(d)
    ns = values["noise_scale"]
    noise = dataclasses.replace(scen.noise, **{f.name: ns * getattr(scen.noise, f.name)
                                               for f in dataclasses.fields(scen.noise)})
    s = dataclasses.replace(scen, disturbances=tuple(dist), noise=noise, seed=values["seed"],
                            faults=dispersed_faults(scen.faults, values),
                            latency_s=values["latency_steps"] / scen.control_rate_hz)
    mm = scen.mismatch
    inertia = tuple(a * values[f"inertia_scale_{ax}"] for a, ax in zip(mm.inertia_scale, "xyz"))
    true = dataclasses.replace(v0.scaled(mm.mass_scale * values["mass_scale"], inertia),
                               motor_time_constant_s=values["motor_time_constant_s"],
                               motor_thrust_max_n=values["motor_thrust_max_n"])
    return Flight(v0, params, s, true_vehicle=true)


def chunk_flights(camp: Campaign, label: str, a: int, b: int,
                  scenario: str | None = None) -> tuple[list[Flight], list[dict]]:
    """The flights of draws a..b−1 of ``scenario`` (default: the first) for one controller,
    and each draw's values (row columns)."""
    scenario = scenario or camp.scenario_name
    params, sweeps = camp.controllers[label]
    base_name = sweeps[0].controller if sweeps else None
    flights, rows = [], []
    for i in range(a, b):
        values = draw_values(camp, i)
        sv = sweep_values(camp, label, i)
        p = params
        if sv:
            p = controller_variant(base_name, {sw.param: sv[sw.column] for sw in sweeps},
                                   camp.source, f"sweeps ({label})")
        flights.append(dispersed_flight(camp, p, values, scenario))
        rows.append({"draw": i, "scenario": scenario, "controller": label, **values, **sv})
    return flights, rows
