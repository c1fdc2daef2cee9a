"""Issue 20 item 2, socket-free (the plant's time is the clock): the faults each autopilot's
simulator takes on the wire (ArduPilot's SIM_* parameters, PX4's MAV_CMD_INJECT_FAILURE) change
the running plant as declared, and each autopilot's own protection acts as its source has it
(PX4 v1.15's failure detector and failsafe, ArduCopter's crash check)."""
import math

import pytest

from flight_common import frames
from flight_common.environment import FaultParams
from flight_common.px4_loops import Px4Gains
from flight_common.types import RateSetpoint
from flight_common.vehicle import VehicleParams
from mavlink_bridge.link import mavlink2 as mavlink
from sitl_plant.autopilot import ardupilot as ardu
from sitl_plant.autopilot.arducopter import ArduCopterPersonality
from sitl_plant.autopilot.commander import OFFBOARD, CommanderSettings
from sitl_plant.autopilot.crash_check import CrashCheck
from sitl_plant.autopilot.failure_detector import CBRK_FLIGHTTERM_KEY
from sitl_plant.autopilot.params import REAL32, int_to_wire
from sitl_plant.autopilot.px4 import Px4Personality
from sitl_plant.physics.plant import Plant

M = mavlink
HOME = (47.397742, 8.545594, 488.0)


class Vehicle:
    """A personality's commander, onboard loops and parameters on a plant, no sockets."""

    def __init__(self, personality, altitude_m=10.0, faults=()):
        self.plant = p = Plant(VehicleParams(), faults=faults)
        self.texts = []
        hooks = dict(now=lambda: p.t, where=p.true_state, text=lambda sev, t: self.texts.append(t),
                     announce=lambda: None)
        self.c = personality.commander(CommanderSettings(), hooks)
        self.ob = personality.onboard(p, Px4Gains(), self.c)
        self.params = personality.params(self.c, self.ob, 1)
        p.x[2] = -altitude_m
        p.landed = altitude_m == 0.0

    def set(self, name, value):
        d = self.params.defs[self.params.find(name)]
        wire = value if d.ptype == REAL32 or self.params.c_cast else int_to_wire(int(value))
        self.params.set(name, wire, d.ptype)

    def arm_in_air(self):
        assert self.c.arm(1.0, 21196.0, landed=False) == M.MAV_RESULT_ACCEPTED

    def step(self, setpoint=None, n=1, tilt_rad=None):
        """n physics steps; ``tilt_rad``: the vehicle held at that roll, at rest, where it is."""
        for _ in range(n):
            if tilt_rad is not None:
                x = self.plant.x
                x[6:10] = list(frames.euler_to_quat(tilt_rad, 0.0, 0.0))
                x[3] = x[4] = x[5] = x[10] = x[11] = x[12] = 0.0
            if setpoint is not None:
                self.c.setpoint_received()          # as the server does for each setpoint
            self.ob.control(setpoint)
            self.plant.step()
            self.c.update(self.plant.landed)


def px4():
    return Vehicle(Px4Personality())


# ---------------------------------------------------------------------- PX4's failure detector
def test_px4_tilt_beyond_60_deg_for_0_3_s_right_after_arming_disarms():
    v = px4()
    v.arm_in_air()
    v.step(n=10)                                   # hold (position control: attitude control on)
    v.step(n=290, tilt_rad=math.radians(70.0))     # 0.29 s beyond: not yet
    assert v.c.armed
    v.step(n=20, tilt_rad=math.radians(70.0))
    assert not v.c.armed and "Critical failure detected: lockdown" in v.texts


def test_px4_default_only_warns_and_cleared_breaker_terminates():
    for cbrk, armed_after in ((CBRK_FLIGHTTERM_KEY, True), (0, True)):
        v = px4()
        v.set("CBRK_FLIGHTTERM", cbrk)
        v.arm_in_air()
        v.step(n=4100)                             # past COM_SPOOLUP_TIME + COM_LKDOWN_TKO (4 s)
        v.step(n=400, tilt_rad=math.radians(70.0))
        assert v.c.armed == armed_after
        if cbrk == CBRK_FLIGHTTERM_KEY:
            assert v.texts[-1] == "Critical failure detected" and v.plant.motor_cmd != [0.0] * 4
        else:
            # terminated: armed as PX4 keeps it, the motors stopped
            assert v.texts[-1] == "Critical failure detected: terminate flight"
            assert v.plant.motor_cmd == [0.0] * 4


def test_px4_detector_is_off_in_offboard_rates_and_torque():
    v = px4()
    v.arm_in_air()
    v.c.setpoint_received()
    v.c.set_mode(*OFFBOARD)
    sp = RateSetpoint(0.0, 17.5, (0.0, 0.0, 0.0))
    v.step(sp, n=10)
    v.step(sp, n=2000, tilt_rad=math.radians(80.0))       # 2 s at 80°: nothing
    assert v.c.armed and not any("Critical" in t for t in v.texts)


def test_px4_detector_thresholds_are_parameters():
    v = px4()
    v.set("FD_FAIL_R", 85)
    v.arm_in_air()
    v.step(n=10)
    v.step(n=1000, tilt_rad=math.radians(70.0))
    assert v.c.armed
    v.set("FD_FAIL_R_TTRI", 0.05)
    v.set("FD_FAIL_R", 60)
    v.step(n=49, tilt_rad=math.radians(70.0))
    assert v.c.armed
    v.step(n=2, tilt_rad=math.radians(70.0))
    assert not v.c.armed


# ---------------------------------------------------------------------- PX4's failure injection
def inject(v, unit, kind, instance):
    return v.ob.inject_failure([float(unit), float(kind), float(instance), 0.0, 0.0, 0.0, 0.0])


def test_inject_failure_denied_unless_sys_failure_en_then_a_motor_is_off():
    v = px4()
    assert inject(v, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 1) == M.MAV_RESULT_DENIED
    v.step()
    assert v.plant.rotor_effectiveness is None
    v.set("SYS_FAILURE_EN", 1)
    assert inject(v, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 2) == M.MAV_RESULT_ACCEPTED
    v.step()
    assert v.plant.rotor_effectiveness == [1.0, 0.0, 1.0, 1.0]
    assert inject(v, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 0) == M.MAV_RESULT_ACCEPTED
    v.step()
    assert v.plant.rotor_effectiveness == [0.0] * 4
    assert inject(v, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OK, 0) == M.MAV_RESULT_ACCEPTED
    v.step()
    assert v.plant.rotor_effectiveness is None


@pytest.mark.parametrize("unit, kind, instance", [
    (M.FAILURE_UNIT_SENSOR_ACCEL, M.FAILURE_TYPE_OFF, 0), (M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_WRONG, 0),
    (M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_SLOW, 1), (M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, 5),
    (M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_TYPE_OFF, 2)])
def test_combinations_not_implemented_are_unsupported_and_change_nothing(unit, kind, instance):
    v = px4()
    v.set("SYS_FAILURE_EN", 1)
    assert inject(v, unit, kind, instance) == M.MAV_RESULT_UNSUPPORTED
    w = v.plant.faults
    assert w.scales() is None and not w.hold_rates and not w.hold_position


def test_a_non_finite_injection_is_invalid_and_changes_nothing():
    from sitl_plant.autopilot.commander import InvalidCommand
    v = px4()
    v.set("SYS_FAILURE_EN", 1)
    with pytest.raises(InvalidCommand):
        inject(v, M.FAILURE_UNIT_SYSTEM_MOTOR, M.FAILURE_TYPE_OFF, math.nan)
    assert v.plant.faults.scales() is None


def test_gyro_stuck_holds_the_measured_rate_and_gps_off_the_position():
    v = px4()
    v.set("SYS_FAILURE_EN", 1)
    v.plant.x[10] = 0.3
    assert inject(v, M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_TYPE_STUCK, 1) == M.MAV_RESULT_ACCEPTED
    assert inject(v, M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_TYPE_OFF, 0) == M.MAV_RESULT_ACCEPTED
    first = v.plant.measure()
    v.plant.x[10], v.plant.x[0] = -0.5, 4.0
    later = v.plant.measure()
    assert later.omega_frd_radps == first.omega_frd_radps and first.omega_frd_radps[0] == 0.3
    assert later.p_ned_m == first.p_ned_m
    assert inject(v, M.FAILURE_UNIT_SENSOR_GYRO, M.FAILURE_TYPE_OK, 0) == M.MAV_RESULT_ACCEPTED
    assert v.plant.measure().omega_frd_radps[0] == -0.5


# ---------------------------------------------------------------------- ArduPilot's SIM_*
def ardupilot(**kw):
    pers = ArduCopterPersonality()
    pers.home = HOME
    return Vehicle(pers, **kw)


def test_sim_engine_mul_on_a_motor_is_that_rotor_at_k_mul_exactly():
    """SIM_ENGINE_FAIL 2 (0-based: motor 3) and SIM_ENGINE_MUL 0.65: the plant flies as the one
    declaring rotor_loe motor 3 at 0.65, to the bit (this SITL's PWM is linear in thrust)."""
    v = ardupilot(altitude_m=5.0)
    twin = Plant(VehicleParams(), faults=(FaultParams(kind="rotor_loe", motor=3, effectiveness=0.65),))
    twin.x[2] = -5.0
    v.set("SIM_ENGINE_FAIL", 2)
    v.set("SIM_ENGINE_MUL", 0.65)
    for p in (v.plant, twin):
        for _ in range(500):
            p.command_rotors([4.4, 4.3, 4.5, 4.2])
            p.step()
    assert v.plant.x == twin.x and v.plant.rotor_effectiveness == [1.0, 1.0, 0.65, 1.0]


def test_nothing_set_on_the_wire_changes_nothing():
    v = ardupilot(altitude_m=5.0)
    plain = Plant(VehicleParams())
    plain.x[2] = -5.0
    for p in (v.plant, plain):
        for _ in range(300):
            p.command_rotors([4.4, 4.3, 4.5, 4.2])
            p.step()
    assert v.plant.x == plain.x and v.plant.measure() == plain.measure()


def test_gyro_bias_glitch_and_battery_parameters():
    v = ardupilot()
    truth = v.plant.measure()
    v.set("SIM_GYR1_BIAS_X", 0.02)
    v.set("SIM_GYR1_BIAS_Z", -0.01)
    v.set("SIM_GPS1_GLTCH_X", 1e-5)                 # degrees of latitude
    v.set("SIM_GPS1_GLTCH_Z", 2.0)                  # metres of altitude: up
    m = v.plant.measure()
    assert m.omega_frd_radps == pytest.approx((truth.omega_frd_radps[0] + 0.02, truth.omega_frd_radps[1],
                                               truth.omega_frd_radps[2] - 0.01), abs=1e-15)
    north = math.radians(1e-5) * frames.EARTH_RADIUS_M       # 1.112 m
    assert m.p_ned_m[0] - truth.p_ned_m[0] == pytest.approx(north, rel=1e-6)
    assert m.p_ned_m[2] - truth.p_ned_m[2] == pytest.approx(-2.0, abs=1e-9)
    assert v.plant.faults.battery is None
    v.set("SIM_BATT_VOLTAGE", 15.0)                 # 4 cells at 3.75 V: half charged
    b = v.plant.faults.battery
    assert b.soc == pytest.approx(0.5) and b.open_circuit() == pytest.approx(15.0)
    v.set("SIM_BATT_CAP_AH", 2.0)
    assert b.f.capacity_ah == 2.0 and b.soc == pytest.approx(0.5)
    v.step(n=10)                                    # the pack drawn: every rotor × (V/16.8)²
    assert v.plant.rotor_effectiveness[0] == pytest.approx((b.voltage / 16.8) ** 2, rel=1e-12)
    with pytest.raises(ValueError):
        v.set("SIM_ENGINE_FAIL", 4)                 # a quad: motors 0–3


# ---------------------------------------------------------------------- ArduCopter's crash check
def test_crash_check_branches():
    cc = CrashCheck()
    dt = 1e-3
    t = 0.0
    for i in range(1999):                           # 1.999 s beyond 30°: not yet
        assert not cc.step(t, dt, True, (0.0, 0.0, 0.0), math.radians(31.0))
        t += dt
    assert cc.step(t + dt, dt, True, (0.0, 0.0, 0.0), math.radians(31.0))
    assert not CrashCheck().step(0.0, dt, True, (0.0, 0.0, 0.0), math.radians(30.0))   # not beyond
    off = CrashCheck()
    off.enabled = 0
    assert not any(off.step(i * dt, dt, True, (0.0, 0.0, 0.0), 1.0) for i in range(3000))
    falling = CrashCheck()                          # free fall: 9.8 m/s², the 1 Hz filter ≥ 3 soon
    hits = [falling.step(i * dt, dt, True, (0.0, 0.0, 9.8 * i * dt), 1.0) for i in range(3000)]
    assert not any(hits) and math.hypot(*falling.accel) > 3.0


def test_crash_check_disarms_a_guided_vehicle_off_its_target_for_2_s_not_in_acro():
    for mode, disarms in ((ardu.GUIDED, True), (ardu.ACRO, False)):
        v = ardupilot()
        v.c.change_mode(mode)
        v.arm_in_air()
        if mode == ardu.GUIDED:
            v.c.setpoint_received()                 # in angle control: a level target
            sp = ardu.ArduTarget(0.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, False)
        else:
            sp = None
        v.step(sp, n=1990, tilt_rad=math.radians(45.0))
        assert v.c.armed
        v.step(sp, n=30, tilt_rad=math.radians(45.0))
        assert v.c.armed != disarms
        if disarms:
            assert any(t.startswith("Crash: Disarming: AngErr=45>30") for t in v.texts)
