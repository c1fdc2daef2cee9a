"""Scenario references and the controller's vehicle model."""
from __future__ import annotations

import math

from sitl_plant.params import VehicleParams

from .config import ReferenceParams
from .controller import Reference
from .params import VehicleModel


def reference_at(p: ReferenceParams, t: float) -> Reference:
    """The article's references at time t [s]: Z_d constant, attitude sinusoids."""
    w = 2.0 * math.pi / p.attitude_period_s
    s, c = math.sin(w * t), math.cos(w * t)
    a, o = p.attitude_amplitude_rad, p.attitude_offset_rad
    w2s = -w * w * s
    return Reference(p.altitude_m, 0.0,
                     (o[0] + a[0] * s, o[1] + a[1] * s, o[2] + a[2] * s),
                     (a[0] * w * c, a[1] * w * c, a[2] * w * c),
                     0.0, (a[0] * w2s, a[1] * w2s, a[2] * w2s))


def vehicle_model(v: VehicleParams) -> VehicleModel:
    """What the controller knows of a vehicle: mass, inertia, g and actuator limits."""
    return VehicleModel(v.mass_kg, tuple(v.inertia_kgm2), v.gravity_mps2, v.thrust_max_n,
                        v.torque_max_nm, v.thrust_min_n)
