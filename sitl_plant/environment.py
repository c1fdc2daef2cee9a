"""Disturbances (forces and torques) and sensor noise, all from a seeded generator."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavlink_bridge import frames
from mavlink_bridge.types import VehicleState

from .params import param

_ZERO3 = (0.0, 0.0, 0.0)
DISTURBANCE_KINDS = ("constant", "sinusoid", "step", "turbulence")


@dataclass(frozen=True)
class DisturbanceParams:
    """One disturbance. ``force_ned_n`` / ``torque_frd_nm`` mean, by kind:
    constant: the value; sinusoid: the amplitude; step: the gust value during
    [start_s, start_s + duration_s); turbulence: the standard deviation of a Dryden-style
    first-order (Gauss–Markov) shaping filter with ``correlation_time_s`` (L/V)."""
    kind: str = param("constant", doc="one of " + ", ".join(DISTURBANCE_KINDS))
    force_ned_n: tuple[float, float, float] = param((0.0, 0.0, 0.0), "N")
    torque_frd_nm: tuple[float, float, float] = param((0.0, 0.0, 0.0), "N·m")
    start_s: float = param(0.0, "s", 0.0)
    duration_s: float = param(1e9, "s", 0.0)
    frequency_hz: float = param(0.5, "Hz", 0.0)
    phase_rad: float = param(0.0, "rad")
    correlation_time_s: float = param(0.5, "s", 0.0, None, lo_open=True)

    def __post_init__(self):
        if self.kind not in DISTURBANCE_KINDS:
            raise ValueError(f"kind must be one of {', '.join(DISTURBANCE_KINDS)}, got {self.kind!r}")

    def active(self, t: float) -> bool:
        return self.start_s <= t < self.start_s + self.duration_s


@dataclass(frozen=True)
class NoiseParams:
    """Standard deviations of white Gaussian noise added to what telemetry reports."""
    attitude_rad: float = param(0.0, "rad", 0.0, 1.0)
    rate_radps: float = param(0.0, "rad/s", 0.0, 10.0)
    position_m: float = param(0.0, "m", 0.0, 10.0)
    velocity_mps: float = param(0.0, "m/s", 0.0, 10.0)


class Disturbances:
    """Sum of disturbances; ``wrench(t)`` is called once per physics step, in time order."""

    def __init__(self, items: tuple[DisturbanceParams, ...], rng: np.random.Generator, dt: float):
        self.items = tuple(items)
        self.rng = rng
        self.dt = dt
        self._turb = [np.zeros(6) for d in self.items if d.kind == "turbulence"]
        self._turb_a = [math.exp(-dt / d.correlation_time_s) for d in self.items if d.kind == "turbulence"]

    def wrench(self, t: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """External force (NED) [N] and torque (FRD) [N·m] at time t [s]."""
        if not self.items:
            return _ZERO3, _ZERO3
        f = [0.0, 0.0, 0.0]
        tau = [0.0, 0.0, 0.0]
        k = 0
        for d in self.items:
            if d.kind == "turbulence":
                a = self._turb_a[k]
                s = self._turb[k]
                s *= a
                s += math.sqrt(1.0 - a * a) * self.rng.standard_normal(6)
                k += 1
                if not d.active(t):
                    continue
                scale = np.concatenate((d.force_ned_n, d.torque_frd_nm)) * s
                for i in range(3):
                    f[i] += float(scale[i])
                    tau[i] += float(scale[3 + i])
                continue
            if not d.active(t):
                continue
            w = 1.0
            if d.kind == "sinusoid":
                w = math.sin(2.0 * math.pi * d.frequency_hz * (t - d.start_s) + d.phase_rad)
            for i in range(3):
                f[i] += w * d.force_ned_n[i]
                tau[i] += w * d.torque_frd_nm[i]
        return (f[0], f[1], f[2]), (tau[0], tau[1], tau[2])

    def gust_windows(self) -> list[tuple[float, float]]:
        """The [start, end) intervals of step gusts [s]."""
        return [(d.start_s, d.start_s + d.duration_s) for d in self.items if d.kind == "step"]


class Sensors:
    """Adds seeded white noise to the true state; the attitude noise is a small rotation."""

    def __init__(self, noise: NoiseParams, rng: np.random.Generator):
        self.noise = noise
        self.rng = rng
        self.enabled = any(v > 0.0 for v in (noise.attitude_rad, noise.rate_radps,
                                            noise.position_m, noise.velocity_mps))

    def measure(self, t: float, x, landed: bool) -> VehicleState:
        p = (x[0], x[1], x[2])
        v = (x[3], x[4], x[5])
        q = (x[6], x[7], x[8], x[9])
        w = (x[10], x[11], x[12])
        if self.enabled:
            n = self.noise
            e = self.rng.standard_normal(12)
            p = tuple(a + n.position_m * float(b) for a, b in zip(p, e[0:3]))
            v = tuple(a + n.velocity_mps * float(b) for a, b in zip(v, e[3:6]))
            w = tuple(a + n.rate_radps * float(b) for a, b in zip(w, e[6:9]))
            dq = (1.0, 0.5 * n.attitude_rad * float(e[9]), 0.5 * n.attitude_rad * float(e[10]),
                  0.5 * n.attitude_rad * float(e[11]))
            q = frames.quat_normalize(frames.quat_multiply(q, dq))
        return VehicleState(t, p, v, q, w, landed)
