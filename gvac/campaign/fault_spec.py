"""Dispersions of the faults a campaign's scenarios declare (issue 20, docs/campaign.md).

A fault dispersion sets one field of the scenario's faults of its kind, per draw; a scenario
without a fault of that kind is flown as declared (so one campaign can disperse the rotor of
``rotor-loe`` and the payload of ``payload`` on the same draws). Not dispersed: the scenario's
own value. Each has its own random stream ``SeedSequence(seed, spawn_key=(i, 4, k))`` (k: its
place in ``FAULT_DISPERSIONS``), apart from the plant's dispersions' ``(i, 2, k)``: adding one
changes no other value of a draw.

Decisions (the issue is silent): ``fault_start_s`` moves every fault but a battery (a pack is
on from take-off) and keeps its duration (the payload is dropped as long after as declared);
a fault's start must lie inside the flight, a rotor 1–4 (PX4's order), k and a charge in
[0, 1], a mass scale in [0.1, 10] (``FaultParams``' own bounds).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from gvac.campaign.dists import Dist, _fail, parse_dist

# name → (what it sets, fault kinds it applies to, FaultParams field, integer?, (least, most))
FAULT_DISPERSIONS = {
    "fault_motor": ("the failing rotor (PX4 order, 1–4)", ("rotor_loe",), "motor", True, (1, 4)),
    "fault_effectiveness": ("the rotor's k: thrust and drag torque × k", ("rotor_loe",),
                            "effectiveness", False, (0.0, 1.0)),
    "fault_start_s": ("the start [s] of every fault but a battery", ("rotor_loe", "payload", "gyro_bias",
                                                                      "position_glitch"), "start_s", False,
                      (0.0, None)),
    "payload_mass_scale": ("the payload's mass × value (1.3: +30 %)", ("payload",), "mass_scale", False,
                           (0.1, 10.0)),
    "battery_state_of_charge": ("the pack's charge at take-off (0–1)", ("battery",), "state_of_charge",
                                False, (0.0, 1.0)),
}


def parse_fault_dispersion(src: str, name: str, d, duration_s: float) -> Dist:
    """The distribution of fault dispersion ``name``, every value it can draw within bounds."""
    _, _, _, integer, (least, most) = FAULT_DISPERSIONS[name]
    key = f"dispersions.{name}"
    dist = parse_dist(src, key, d, integer=integer)
    if dist.kind == "normal":
        _fail(src, f"{key}.dist", "a fault's value: uniform, loguniform, integers or choice, got 'normal'")
    most = duration_s if most is None else most
    ends = dist.args["values"] if dist.kind == "choice" else (dist.args["low"], dist.args["high"])
    names = ("values",) * len(ends) if dist.kind == "choice" else ("low", "high")
    for k, v in zip(names, ends):
        if v < least or v > most or (name == "fault_start_s" and v >= most):
            _fail(src, f"{key}.{k}", f"must be in [{least:g}, {most:g}{')' if name == 'fault_start_s' else ']'}"
                  f"{' (the flight)' if name == 'fault_start_s' else ''}, got {v!r}")
    return dist


def fault_draw_values(seed: int, dispersions: dict, i: int) -> dict:
    """name → value of draw i, for the fault dispersions the file names (in table order)."""
    out = {}
    for k, (name, spec) in enumerate(FAULT_DISPERSIONS.items()):
        dist = dispersions.get(name)
        if dist is None:
            continue
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i, 4, k)))
        v = dist.sample(rng)
        out[name] = int(v) if spec[3] else float(v)
    return out


def dispersed_faults(faults, values: dict) -> tuple:
    """The scenario's faults with the draw's fault values applied."""
    out = []
    for f in faults:
        changes = {field: values[name] for name, (_, kinds, field, _, _) in FAULT_DISPERSIONS.items()
                   if name in values and f.kind in kinds}
        out.append(dataclasses.replace(f, **changes) if changes else f)
    return tuple(out)
