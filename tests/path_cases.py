"""The paths the position-loop tests and ``bench/bench_paths.py`` fly, and the scenarios they
fly them in: the trajectories of ``gvac.common.trajectories`` (the scenario reference kinds'
own code) at ``ALTITUDE_M``, named as these tests know them, and one thing that module has
not: ``Step``, a position jump (what no path is).

Frames: NED, SI; the paths fly at ``ALTITUDE_M`` above the take-off point (down = −2 m).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, replace

import numpy as np

from flight_common.environment import DisturbanceParams, NoiseParams
from flight_common.types import FlatReference
from gvac.common import trajectories
from gvac.common.metrics import LOG_COLUMNS
from gvac.common.scenario import MismatchParams, ReferenceParams, ScenarioParams

ALTITUDE_M = 2.0


def Hover(north_m: float = 0.0, east_m: float = 0.0, yaw_rad: float = 0.0, duration_s: float = 15.0):
    """A fixed point (north, east) at ALTITUDE_M with a fixed yaw."""
    return trajectories.Hover((north_m, east_m, -ALTITUDE_M), yaw_rad, duration_s)


def Circle(radius_m: float = 1.0, speed_mps: float = 1.0, duration_s: float = 15.0):
    """p = (r cos ωt − r, r sin ωt, −h), ω = speed / r: centred a radius south of the take-off
    point, so it starts above it, north → east; yaw 0."""
    return trajectories.Circle(radius_m, speed_mps, ALTITUDE_M, duration_s=duration_s,
                               centre_ne_m=(-radius_m, 0.0), start_angle_rad=0.0, clockwise=True)


def Figure8(amplitude_m: float = 2.0, peak_speed_mps: float = 2.0, duration_s: float = 15.0):
    """A Lissajous 1:2: north = A sin ωt, east = (A/2) sin 2ωt, down = −h; yaw 0. Its peak
    speed √2·A·ω is at the crossing (t = 0), so ω = peak / (√2 A); its peak acceleration
    ≈ 2Aω² = peak²/A (east, at the lobes)."""
    return trajectories.Figure8((amplitude_m, 0.5 * amplitude_m), peak_speed_mps, ALTITUDE_M,
                                duration_s=duration_s)


def Entered(path, hold_s: float = 4.0, ramp_s: float = 2.0):
    """``path`` entered from rest: at its start point until ``hold_s`` (the take-off), then its
    phase rate ramped from 0 to 1 over ``ramp_s`` (the trajectories' own ``start_s``/``ramp_s``:
    acceleration, jerk and snap continuous). A hover is entered as it is."""
    if not hasattr(path, "ramp_s"):
        return path
    out = copy.copy(path)
    out.start_s, out.ramp_s = float(hold_s), float(ramp_s)
    return out


NOISE = NoiseParams(attitude_rad=0.0005, rate_radps=0.002, position_m=0.0005, velocity_mps=0.002)
# wind as force for now (issue 19 item 3 makes it air): a 5 m/s steady wind from the south
# on this vehicle's drag (0.25 N/(m/s) + 0.05 N/(m/s)²: 2.5 N north), a step gust and turbulence
# (from t = 2.5 s, once airborne: a vehicle on the ground cannot lean into a wind)
WIND = (DisturbanceParams("constant", force_ned_n=(2.5, 0.0, 0.0), start_s=2.5),
        DisturbanceParams("step", force_ned_n=(1.5, -1.0, 0.5), start_s=8.0, duration_s=1.0),
        DisturbanceParams("turbulence", force_ned_n=(0.8, 0.8, 0.8), torque_frd_nm=(0.02, 0.02, 0.01),
                          correlation_time_s=0.5, start_s=2.5))
FLAT_REFERENCE = ReferenceParams(altitude_m=ALTITUDE_M, attitude_amplitude_rad=(0.0, 0.0, 0.0))


def path_scenario(duration_s: float = 15.0, settle_after_s: float = 7.0, *, wind: bool = False,
                  mismatch: bool = False, noise: bool = True, seed: int = 3) -> ScenarioParams:
    """The scenario a path is flown in (its article reference is replaced by the path)."""
    sc = ScenarioParams(duration_s=duration_s, settle_after_s=settle_after_s, seed=seed,
                        reference=FLAT_REFERENCE, noise=NOISE if noise else NoiseParams())
    if wind:
        sc = replace(sc, disturbances=WIND)
    if mismatch:      # as the `mismatch` preset: mass +30 %, inertia +20/−20/+20 %
        sc = replace(sc, mismatch=MismatchParams(mass_scale=1.3, inertia_scale=(1.2, 0.8, 1.2)))
    return sc


_COL = {n: i for i, n in enumerate(LOG_COLUMNS)}


def position_errors(log: np.ndarray, path) -> np.ndarray:
    """(n, 3) true position − path at each logged sample [m] (NED), from the log's true state
    and the path's own evaluation (not from the project's metrics)."""
    t = log[:, _COL["t"]]
    flown = log[:, [_COL["north_m"], _COL["east_m"], _COL["down_m"]]]
    want = np.array([path.at(float(ti)).p_ned_m for ti in t])
    return flown - want


def rmse_3d_after(log: np.ndarray, path, settle_after_s: float) -> float:
    """3-D position RMSE [m] over the samples at t ≥ settle_after_s."""
    e = position_errors(log, path)[log[:, _COL["t"]] >= settle_after_s]
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1))))


@dataclass(frozen=True)
class Step:
    """Hover at the origin, then at ``after_s`` a jump of ``north_m`` north (a step in
    position: the loops' limits, not their feed-forward, fly it)."""
    north_m: float = 1.0
    after_s: float = 5.0
    duration_s: float = 15.0

    def at(self, t_s: float) -> FlatReference:
        return FlatReference((self.north_m if t_s >= self.after_s else 0.0, 0.0, -ALTITUDE_M))
