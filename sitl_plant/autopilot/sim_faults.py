"""Faults set on the wire, the way each autopilot's simulator takes them (docs/faults.md,
"Faults on the wire"), applied to the running plant's fault state.

``WireFaults`` takes the place of ``plant.faults`` (``WireFaults.install``): it keeps the
scenario's faults (``Faults``) and adds what the wire set. With nothing set it returns the
scenario's numbers unchanged (the same objects), so a flight without wire faults is the flight
before, to the bit.

- ArduPilot (ArduCopter 4.5's SITL, ``ardupilot_defs``): ``SIM_ENGINE_FAIL`` the 0-based index
  of the motor (4.5: one motor, not the bitmask of later versions; output 1 is motor 1, the same
  front-right rotor as PX4's motor 1 on a quad X), ``SIM_ENGINE_MUL`` that motor's PWM above
  1000 µs × mul (SITL_State: (pwm − 1000)·mul + 1000). This SITL's PWM is linear in the rotor's
  thrust (``mavlink_bridge.messages.thrust_to_pwm``, what SERVO_OUTPUT_RAW reports), so the
  scaled PWM is exactly mul × the thrust: a rotor effectiveness k = mul. (ArduPilot's own
  SIM_Motor curves thrust by the frame's expo 0.65; that is not this SITL's motor.)
  ``SIM_BATT_VOLTAGE`` the pack's resting voltage now [V] (the vehicle's 4-cell pack: the charge
  is (V/4 − 3.3)/0.9), ``SIM_BATT_CAP_AH`` its capacity; the first of the two set puts the pack
  in (``faults.Battery``; before, the rotors are whole). ``SIM_GYR1_BIAS_X/Y/Z`` [rad/s, FRD]
  added to the measured body rate; ``SIM_GPS1_GLTCH_X/Y/Z`` as SIM_GPS.cpp adds them: X degrees
  of latitude, Y degrees of longitude, Z metres of altitude, here the measured position's
  offset in NED about home.
- PX4 (``inject_failure``): MAV_CMD_INJECT_FAILURE (param1 the unit, param2 the type, param3 the
  1-based instance, 0 = all), DENIED unless SYS_FAILURE_EN = 1. Motor off / ok (the rotor's
  thrust 0 / back); gyro off or stuck (the measured body rate held at its value then), GPS off
  or stuck (the measured position held), ok clears them; every other combination UNSUPPORTED.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from flight_common import frames
from flight_common.environment import CELL_EMPTY_V, CELL_FULL_V, FaultParams
from flight_common.types import VehicleState
from mavlink_bridge.link import mavlink2 as mavlink

from sitl_plant.autopilot.commander import InvalidCommand
from sitl_plant.autopilot.params import INT32, REAL32, ParamDef
from sitl_plant.physics.faults import Battery

CELLS = 4                                   # the vehicle's pack (its thrust is calibrated on it)
MOTORS = 4


class WireFaults:
    """The plant's faults: the scenario's (``inner``) and those set on the wire."""

    def __init__(self, inner, home=(0.0, 0.0, 0.0)):
        self.inner, self.home = inner, home
        self.engine_fail, self.engine_mul = 0, 1.0         # SIM_ENGINE_FAIL, SIM_ENGINE_MUL
        self.motors_off = 0                                # PX4: bit i, motor i + 1 off
        self.gyro_bias = (0.0, 0.0, 0.0)                   # FRD [rad/s]
        self.glitch_deg_m = (0.0, 0.0, 0.0)                # lat [deg], lon [deg], alt [m]
        self.rates_held: tuple | None = None               # PX4 gyro off/stuck: the held rate
        self.position_held: tuple | None = None            # PX4 GPS off/stuck: the held position
        self.hold_rates = self.hold_position = False
        self.pack: Battery | None = None                   # a pack put in on the wire
        self.pack_v, self.pack_ah = CELLS * CELL_FULL_V, FaultParams().capacity_ah

    @classmethod
    def install(cls, plant, home=(0.0, 0.0, 0.0)) -> "WireFaults":
        if not isinstance(plant.faults, cls):
            plant.faults = cls(plant.faults, home)
        return plant.faults

    @property
    def battery(self):
        return self.inner.battery if self.inner.battery is not None else self.pack

    # ------------------------------------------------------------------ the plant's interface
    def constants(self, t: float):
        return self.inner.constants(t)

    def scales(self) -> list[float] | None:
        """Each rotor's factor from the wire (None: all whole)."""
        s = [1.0] * MOTORS
        if self.engine_mul != 1.0:
            s[self.engine_fail] = self.engine_mul
        for i in range(MOTORS):
            if self.motors_off >> i & 1:
                s[i] = 0.0
        return None if s == [1.0] * MOTORS else s

    def rotor_effectiveness(self, t: float, motors, dt: float):
        eff = self.inner.rotor_effectiveness(t, motors, dt)
        s = self.scales()
        if s is not None:
            eff = s if eff is None else [a * b for a, b in zip(eff, s)]
        if self.pack is not None:
            k = self.pack.step(motors, eff, dt)
            eff = [k] * MOTORS if eff is None else [e * k for e in eff]
        return eff

    def measured(self, t: float, s: VehicleState) -> VehicleState:
        s = self.inner.measured(t, s)
        w, p = s.omega_frd_radps, s.p_ned_m
        if self.gyro_bias != (0.0, 0.0, 0.0):
            w = tuple(a + b for a, b in zip(w, self.gyro_bias))
        if self.glitch_deg_m != (0.0, 0.0, 0.0):
            p = tuple(a + b for a, b in zip(p, self.glitch_ned_m()))
        if self.hold_rates:
            w = self.rates_held = self.rates_held if self.rates_held is not None else w
        if self.hold_position:
            p = self.position_held = self.position_held if self.position_held is not None else p
        if w is s.omega_frd_radps and p is s.p_ned_m:
            return s
        return VehicleState(s.time_s, p, s.v_ned_mps, s.q_ned_frd, w, s.landed)

    def glitch_ned_m(self) -> tuple[float, float, float]:
        """SIM_GPS1_GLTCH as a NED offset [m] about home (frames.global_to_ned)."""
        lat, lon, alt = self.home
        dlat, dlon, dalt = self.glitch_deg_m
        return frames.global_to_ned(lat + dlat, lon + dlon, alt + dalt, self.home)

    # ------------------------------------------------------------------ the pack
    def set_pack(self, volts: float | None = None, amp_hours: float | None = None) -> None:
        """SIM_BATT_VOLTAGE / SIM_BATT_CAP_AH: the pack (the scenario's, or one put in now) at
        that resting voltage (its charge from V_oc = 4·(3.3 + 0.9·SoC)) and capacity."""
        self.pack_v = self.pack_v if volts is None else volts
        self.pack_ah = self.pack_ah if amp_hours is None else amp_hours
        soc = min(max((self.pack_v / CELLS - CELL_EMPTY_V) / (CELL_FULL_V - CELL_EMPTY_V), 0.0), 1.0)
        b = self.battery
        if b is None:
            self.pack = b = Battery(FaultParams(kind="battery", cells=CELLS, capacity_ah=self.pack_ah,
                                                state_of_charge=soc))
        b.f = replace(b.f, capacity_ah=self.pack_ah)
        b.soc = soc if volts is not None else b.soc


# ---------------------------------------------------------------------- ArduPilot's SIM_*
def _attr(wf: WireFaults, name: str, index: int | None = None, kind=float):
    def get():
        v = getattr(wf, name)
        return float(v[index] if index is not None else v)

    def set_(value):
        if index is None:
            setattr(wf, name, kind(value))
        else:
            t = list(getattr(wf, name))
            t[index] = value
            setattr(wf, name, tuple(t))
    return get, set_


def ardupilot_defs(wf: WireFaults) -> list[ParamDef]:
    """ArduCopter 4.5's SITL fault parameters bound to ``wf`` (flown from the next step)."""
    lo_v, hi_v = CELLS * CELL_EMPTY_V, CELLS * CELL_FULL_V
    defs = [
        ParamDef("SIM_ENGINE_FAIL", INT32, 0, MOTORS - 1, *_attr(wf, "engine_fail", kind=int)),
        ParamDef("SIM_ENGINE_MUL", REAL32, 0.0, 1.0, *_attr(wf, "engine_mul")),
        ParamDef("SIM_BATT_VOLTAGE", REAL32, lo_v, hi_v, lambda: wf.pack_v, lambda v: wf.set_pack(volts=v)),
        ParamDef("SIM_BATT_CAP_AH", REAL32, 0.001, 1000.0, lambda: wf.pack_ah, lambda v: wf.set_pack(amp_hours=v)),
    ]
    for i, ax in enumerate("XYZ"):
        defs.append(ParamDef(f"SIM_GYR1_BIAS_{ax}", REAL32, -10.0, 10.0, *_attr(wf, "gyro_bias", i)))
    for i, (ax, hi) in enumerate((("X", 1.0), ("Y", 1.0), ("Z", 1000.0))):
        defs.append(ParamDef(f"SIM_GPS1_GLTCH_{ax}", REAL32, -hi, hi, *_attr(wf, "glitch_deg_m", i)))
    return defs


# ---------------------------------------------------------------------- PX4's failure injection
@dataclass
class Px4FaultSettings:
    sys_failure_en: int = 0          # SYS_FAILURE_EN: failure injection off by default
    ca_failure_mode: int = 0         # CA_FAILURE_MODE: 0 ignore, 1 remove the first failed motor


def px4_defs(settings: Px4FaultSettings) -> list[ParamDef]:
    def field(name):
        return (lambda: getattr(settings, name), lambda v: setattr(settings, name, int(v)))
    return [ParamDef("SYS_FAILURE_EN", INT32, 0, 1, *field("sys_failure_en")),
            ParamDef("CA_FAILURE_MODE", INT32, 0, 1, *field("ca_failure_mode"))]


_M = mavlink
SENSOR_HOLDS = {_M.FAILURE_UNIT_SENSOR_GYRO: "hold_rates", _M.FAILURE_UNIT_SENSOR_GPS: "hold_position"}
HELD = {"hold_rates": "rates_held", "hold_position": "position_held"}


def inject_failure(wf: WireFaults, settings: Px4FaultSettings, p, text) -> int:
    """MAV_CMD_INJECT_FAILURE as PX4's failure injection answers it (the MAV_RESULT)."""
    if not all(math.isfinite(v) for v in p[:3]):
        raise InvalidCommand(f"MAV_CMD_INJECT_FAILURE({p[0]}, {p[1]}, {p[2]}): not finite")
    if settings.sys_failure_en != 1:
        text(_M.MAV_SEVERITY_WARNING, "Failure injection disabled (SYS_FAILURE_EN)")
        return _M.MAV_RESULT_DENIED
    unit, kind, inst = (int(v + 0.5) for v in p[:3])
    if unit == _M.FAILURE_UNIT_SYSTEM_MOTOR and kind in (_M.FAILURE_TYPE_OK, _M.FAILURE_TYPE_OFF):
        if not 0 <= inst <= MOTORS:
            return _M.MAV_RESULT_UNSUPPORTED
        bits = (1 << MOTORS) - 1 if inst == 0 else 1 << (inst - 1)
        wf.motors_off = wf.motors_off | bits if kind == _M.FAILURE_TYPE_OFF else wf.motors_off & ~bits
        text(_M.MAV_SEVERITY_WARNING, f"CMD_INJECT_FAILURE, motor {inst or 'all'} "
             f"{'off' if kind == _M.FAILURE_TYPE_OFF else 'ok'}")
        return _M.MAV_RESULT_ACCEPTED
    hold = SENSOR_HOLDS.get(unit)
    if hold is None or inst > 1 or kind not in (_M.FAILURE_TYPE_OK, _M.FAILURE_TYPE_OFF, _M.FAILURE_TYPE_STUCK):
        return _M.MAV_RESULT_UNSUPPORTED      # one gyro and one GPS here; instance 0 or 1
    setattr(wf, hold, kind != _M.FAILURE_TYPE_OK)
    setattr(wf, HELD[hold], None)
    return _M.MAV_RESULT_ACCEPTED
