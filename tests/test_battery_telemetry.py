"""The battery as SYS_STATUS and BATTERY_STATUS report it (sitl_plant.autopilot.streams): the
pack of a battery fault, its voltage under load, current, charge and what was drawn; without
one, PX4 SITL's fixed 16.2 V pack, as before."""
import math
from types import SimpleNamespace

import pytest

import gvac.common.config as config
from flight_common.environment import FaultParams
from mavlink_bridge.link import codec, mavlink2 as mavlink
from sitl_plant.autopilot.streams import Telemetry
from sitl_plant.physics.plant import Plant

V = config.load("vehicle", "default")
HOME = (47.397742, 8.545594, 488.0)
IDLE = SimpleNamespace(armed=True, failsafe=False)


def _messages(plant):
    tel = Telemetry(plant, IDLE, None, HOME, None)
    mav = codec(1, 1)
    (sys_status,) = tel.messages(mav, mavlink.MAVLINK_MSG_ID_SYS_STATUS)
    (battery,) = tel.messages(mav, mavlink.MAVLINK_MSG_ID_BATTERY_STATUS)
    return sys_status, battery


def test_without_a_battery_fault_the_pack_is_px4_sitls_fixed_one():
    s, b = _messages(Plant(V))
    assert (s.voltage_battery, s.current_battery, s.battery_remaining) == (16200, 1000, 100)
    assert list(b.voltages[:4]) == [4050] * 4 and b.voltages[4] == 65535
    assert b.current_consumed == -1 and b.battery_remaining == 100


def test_a_sagging_pack_is_reported_as_its_formula_gives_it():
    """4S, 5 A·h, 0.05 Ω at 80 %: open circuit 4·(3.3 + 0.9·0.8) = 16.08 V. Two seconds of the
    hover thrust split over the four rotors: V = (V_oc + √(V_oc² − 4Rp))/2 at p = c·Σ T^1.5
    (c the fault's power_w_per_n1p5; T each rotor's thrust × the pack's (V/V_full)² scale),
    I = p/V, the charge drawn ≈ I·2 s."""
    f = FaultParams(kind="battery", cells=4, capacity_ah=5.0, internal_resistance_ohm=0.05, state_of_charge=0.8)
    plant = Plant(V, faults=(f,))
    hover = V.mass_kg * 9.80665 / 4
    steps = int(round(2.0 / plant.dt))
    for _ in range(steps):
        plant.command_rotors([hover] * 4)
        plant.step()
    pack = plant.faults.battery
    t = hover * pack.scale                    # each rotor's thrust under the sagged pack
    p = f.power_w_per_n1p5 * 4 * t ** 1.5
    v_oc = 4 * (3.3 + 0.9 * pack.soc)
    v = (v_oc + math.sqrt(v_oc * v_oc - 4 * f.internal_resistance_ohm * p)) / 2
    s, b = _messages(plant)
    assert 15.0 < v < 16.08
    assert s.voltage_battery == pytest.approx(v * 1000, abs=2)        # 1 mV of rounding, 1 of the model's step
    assert s.current_battery == pytest.approx(p / v * 100, abs=1)
    assert s.battery_remaining == b.battery_remaining == round(100 * pack.soc) and pack.soc < 0.8
    assert all(abs(c - v * 250) <= 1 for c in b.voltages[:4]) and b.voltages[4] == 65535    # mV per cell
    assert b.current_consumed == pytest.approx(p / v * 2.0 / 3.6, rel=0.02)   # mA·h


def test_a_pack_of_more_than_ten_cells_reports_the_rest_in_voltages_ext():
    f = FaultParams(kind="battery", cells=12, capacity_ah=5.0, internal_resistance_ohm=0.05, state_of_charge=1.0)
    _, b = _messages(Plant(V, faults=(f,)))
    assert list(b.voltages) == [4200] * 10 and list(b.voltages_ext) == [4200, 4200, 0, 0]   # 12 × 4.2 V at rest
