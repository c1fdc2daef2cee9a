"""The quadrotor controller: four channels of the law composed (altitude, roll, pitch, yaw).

Pure: state and reference in, command and status out. No I/O, no clock: time comes from
the state's timestamp.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from flight_common import frames
from flight_common.types import VehicleState

from .adaptive import delta_schedule
from .channel import Channel, ChannelStatus
from .params import ControllerParams, VehicleModel
from .stepclock import StepClock

CHANNELS = ("z", "roll", "pitch", "yaw")


@dataclass(frozen=True)
class Reference:
    """Altitude Z (up) [m] and ZYX Euler angles [rad], with their rates (and accelerations,
    which GVAC does not use; the geometric baseline does)."""
    altitude_m: float
    altitude_rate_mps: float
    euler_rad: tuple[float, float, float]
    euler_rate_radps: tuple[float, float, float]
    altitude_acc_mps2: float = 0.0
    euler_acc_radps2: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Command:
    """Collective thrust [N] and body torques FRD [N·m], plus the attitude virtual controls
    as body rates FRD [rad/s] (the setpoint of the rates output path)."""
    time_s: float
    thrust_n: float
    torque_frd_nm: tuple[float, float, float]
    rates_frd_radps: tuple[float, float, float]


@dataclass(frozen=True)
class ControllerStatus:
    time_s: float          # controller time (since the first update) [s]
    delta: float
    channels: tuple[ChannelStatus, ChannelStatus, ChannelStatus, ChannelStatus]

    @property
    def saturated(self) -> bool:
        return any(c.saturated for c in self.channels)


class QuadrotorController:
    """GVAC on the SPEC §1 channel model.

    b_1 = cosφcosθ/m (guarded at ``max_tilt_rad``), b_2..4 = 1/J, k_1 = −g; Euler rates from
    the body rates by the ZYX kinematics; yaw error wrapped to (−π, π]. Thrust is limited to
    [thrust_min, thrust_max] and torques to ±torque_max of the vehicle model.
    """

    def __init__(self, params: ControllerParams, model: VehicleModel, output: str = "torque"):
        """``output``: "torque" (thrust and torques are applied) or "rates" (thrust and the
        attitude virtual controls are applied; an autopilot's rate loop makes the torques, so
        the attitude channels' own u is computed for the log only and never saturates)."""
        if output not in ("torque", "rates"):
            raise ValueError(f"output must be torque or rates, got {output!r}")
        self.params = params
        self.model = model
        self.output = output
        self.channels = (Channel(params.altitude), Channel(params.roll), Channel(params.pitch),
                         Channel(params.yaw, wrap=True))
        self._cos_min = math.cos(params.max_tilt_rad)
        self.reset()

    def reset(self) -> None:
        for c in self.channels:
            c.reset()
        self.clock = StepClock(self.params.nominal_dt_s, self.params.dt_max_s)

    def start_from(self, state: VehicleState) -> None:
        """Reset, with each channel's command filter at the measured rate (x_c = x2, ẋ_c = 0),
        so that a take-over of a moving vehicle starts with z2 = 0 instead of the kick of a
        filter at rest."""
        self.reset()
        roll, pitch, _ = frames.quat_to_euler(state.q_ned_frd)
        rates = frames.body_to_euler_rates(roll, pitch, state.omega_frd_radps)
        _, alt_rate = frames.ned_to_altitude(state.p_ned_m[2], state.v_ned_mps[2])
        for ch, x2 in zip(self.channels, (alt_rate, *rates)):
            ch.filter.reset(x2)

    def update(self, state: VehicleState, ref: Reference) -> tuple[Command, ControllerStatus]:
        p, model = self.params, self.model
        t, dt = self.clock.tick(state.time_s)
        delta = delta_schedule(p.delta, t)

        roll, pitch, yaw = frames.quat_to_euler(state.q_ned_frd)
        rates = frames.body_to_euler_rates(roll, pitch, state.omega_frd_radps)
        alt, alt_rate = frames.ned_to_altitude(state.p_ned_m[2], state.v_ned_mps[2])
        cc = max(math.cos(roll) * math.cos(pitch), self._cos_min)
        ch_z, ch_r, ch_p, ch_y = self.channels
        tq = model.torque_max_nm if self.output == "torque" else (math.inf, math.inf, math.inf)
        sz = ch_z.update(alt, alt_rate, ref.altitude_m, ref.altitude_rate_mps, cc / model.mass_kg,
                         -model.gravity_mps2, delta, dt, model.thrust_min_n, model.thrust_max_n)
        e, ed = ref.euler_rad, ref.euler_rate_radps
        j = model.inertia_kgm2
        sr = ch_r.update(roll, rates[0], e[0], ed[0], 1.0 / j[0], 0.0, delta, dt, -tq[0], tq[0])
        sp = ch_p.update(pitch, rates[1], e[1], ed[1], 1.0 / j[1], 0.0, delta, dt, -tq[1], tq[1])
        sy = ch_y.update(yaw, rates[2], e[2], ed[2], 1.0 / j[2], 0.0, delta, dt, -tq[2], tq[2])
        body_rates = frames.euler_rates_to_body(roll, pitch, (
            self._limited_alpha(ch_r, sr), self._limited_alpha(ch_p, sp), self._limited_alpha(ch_y, sy)))
        cmd = Command(state.time_s, sz.u_sat, (sr.u_sat, sp.u_sat, sy.u_sat), body_rates)
        return cmd, ControllerStatus(t, delta, (sz, sr, sp, sy))

    @staticmethod
    def _limited_alpha(ch: Channel, s: ChannelStatus) -> float:
        """The Euler-rate setpoint of the rates output: α (limited), plus the lead term."""
        lim = ch.p.alpha_limit
        a = s.alpha + ch.p.rate_lead_s * ch.filter.x_c_dot if ch.p.rate_lead_s else s.alpha
        return min(max(a, -lim), lim)
