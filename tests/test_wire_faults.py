"""Issue 20 item 2, the offboard process's side: a vehicle nobody can fly (a rotor off) is told
by its own state, not by its error from the reference (gvac.offboard.supervise.ControlWatch
.uncontrolled): its body rate or tilt beyond a limit for 0.2 s of telemetry; the process then
forces a disarm (a land would not land it), says why and exits with its own status."""
import dataclasses
import math

import numpy as np
import pytest

import gvac.common.config as config
from flight_common.environment import FaultParams
from gvac.common.metrics import LOG_COLUMNS
from gvac.sim.flight import simulate

from flight_common import frames
from flight_common.types import VehicleState
from mavlink_bridge.link import mavlink2 as mavlink
from gvac.offboard.machine import Event as E, Phase as P
from gvac.offboard.supervise import (FORCE_MAGIC, UNCONTROLLED_FALL_MPS, UNCONTROLLED_FOR_S, UNCONTROLLED_RATE_RADPS,
                                     ControlWatch)
from offboard_fake import arm_hook, events, fly, make, when

COL = {n: i for i, n in enumerate(LOG_COLUMNS)}
V = config.load("vehicle", "default")


def state(t, roll=0.0, rates=(0.0, 0.0, 0.0)):
    return VehicleState(t, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), frames.euler_to_quat(roll, 0.0, 0.0), rates)


def test_uncontrolled_needs_rate_or_tilt_beyond_for_its_time():
    w = ControlWatch()
    fast = (UNCONTROLLED_RATE_RADPS + 0.1, 0.0, 0.0)                      # a roll tumble
    assert w.uncontrolled(state(0.0, rates=(5.0, 5.0, 0.0))) is None     # 7.07 rad/s: within
    assert w.uncontrolled(state(0.0, rates=fast)) is None
    assert w.uncontrolled(state(UNCONTROLLED_FOR_S - 0.01, rates=fast)) is None and not w.kill
    assert w.uncontrolled(state(0.21, rates=(0.0, 0.0, 0.0))) is None           # back: restarts
    assert w.uncontrolled(state(0.3, rates=fast)) is None
    why = w.uncontrolled(state(0.3 + UNCONTROLLED_FOR_S, rates=fast))
    assert "body rate 8.1 rad/s (roll-pitch 8.1" in why and w.kill
    tilt = ControlWatch()
    assert tilt.uncontrolled(state(0.0, roll=2.0)) is None and tilt.uncontrolled(state(1.0, roll=2.0)) is None
    tilt.uncontrolled(state(2.0, roll=2.2))
    assert "tilt 2.20 rad" in tilt.uncontrolled(state(2.2, roll=2.2)) and tilt.kill
    nan = ControlWatch()                                    # not finite: not judged (stale's part)
    nan.uncontrolled(state(0.0, rates=(math.nan, 0.0, 0.0)))
    assert nan.uncontrolled(state(0.2, rates=(math.nan, 0.0, 0.0))) is None and not nan.kill


def test_a_level_yaw_spin_is_landed_and_a_falling_one_is_disarmed():
    """A spin about yaw alone beyond the limit: level and holding its height it still flies (a
    land, not a kill); falling faster than UNCONTROLLED_FALL_MPS it does not (a kill)."""
    spin = (0.0, 0.0, UNCONTROLLED_RATE_RADPS + 1.0)
    level = ControlWatch()
    level.uncontrolled(state(0.0, rates=spin))
    why = level.uncontrolled(state(UNCONTROLLED_FOR_S, rates=spin))
    assert "not tumbling, turned over or falling" in why and not level.kill
    falling = ControlWatch()
    s0, s1 = (dataclasses.replace(state(t, rates=spin), v_ned_mps=(0.0, 0.0, UNCONTROLLED_FALL_MPS + 0.5))
              for t in (0.0, UNCONTROLLED_FOR_S))
    falling.uncontrolled(s0)
    assert "descending at 3.0 m/s" in falling.uncontrolled(s1) and falling.kill


def _states(log):
    """The flight's states as telemetry gives them: attitude, body rates (from the logged Euler
    angles' rates, body frame), NED velocity."""
    t, roll, pitch, yaw = (log[:, COL[c]] for c in ("t", "state_roll", "state_pitch", "state_yaw"))
    ph, th, ps = np.unwrap(roll), np.unwrap(pitch), np.unwrap(yaw)
    dt = np.diff(t)
    dph, dth, dps = (np.diff(a) / dt for a in (ph, th, ps))
    ph, th = ph[1:], th[1:]
    p = dph - dps * np.sin(th)
    q = dth * np.cos(ph) + dps * np.sin(ph) * np.cos(th)
    r = -dth * np.sin(ph) + dps * np.cos(ph) * np.cos(th)
    for i in range(len(dt)):
        row = log[i + 1]
        yield VehicleState(float(t[i + 1]), tuple(row[COL[c]] for c in ("north_m", "east_m", "down_m")),
                           tuple(row[COL[c]] for c in ("v_north_mps", "v_east_mps", "v_down_mps")),
                           frames.euler_to_quat(ph[i], th[i], float(ps[i + 1])), (p[i], q[i], r[i]))


def _verdict(log):
    w = ControlWatch()
    for s in _states(log):
        why = w.uncontrolled(s)
        if why is not None:
            return s.time_s, w.kill, why
    return None


@pytest.mark.parametrize("scenario, controller, output", [
    ("aggressive", "pid", "torque"), ("aggressive", "tuned", "torque"), ("aggressive", "tuned-rates", "rates")])
def test_the_aggressive_flights_that_recover_are_never_judged_beyond_control(scenario, controller, output):
    """The hardest attitude flights flown in process (pid reaches 1.84 rad of tilt and 5 rad/s):
    the watch says nothing over the whole flight."""
    log = simulate(V, config.load("controller", controller), config.load("scenario", scenario), output=output).log
    assert _verdict(log) is None


@pytest.mark.parametrize("controller, output", [("tuned", "torque"), ("pid", "torque"), ("tuned-rates", "rates")])
def test_a_motor_off_in_a_hover_is_judged_beyond_control_within_3_s(controller, output):
    """Motor 1 off at 5 s of the 1 m hover: the vehicle falls to the ground in about half a
    second. `tuned` tumbles (roll-pitch rates beyond the limit: a kill); `pid` and `tuned-rates`
    stop the tumble and spin in yaw where they lie (a land: not a kill, since the watch cannot
    tell the ground from the air). Measured: 1.09 s (tuned), 1.81 s (pid), 2.44 s (tuned-rates)."""
    sc = dataclasses.replace(config.load("scenario", "hover"), duration_s=9.0, settle_after_s=4.0,
                             faults=(FaultParams(kind="rotor_loe", start_s=5.0, motor=1, effectiveness=0.0),))
    log = simulate(V, config.load("controller", controller), sc, output=output).log
    assert log[log[:, COL["t"]] >= 6.0, COL["down_m"]].min() > -0.05        # on the ground 1 s after
    t, kill, why = _verdict(log)
    assert 5.0 < t <= 8.0 and why.startswith("the vehicle is beyond control"), (t, why)
    assert kill == (controller == "tuned"), why


@pytest.mark.parametrize("ardupilot", [False, True])
def test_a_vehicle_turned_over_is_disarmed_by_force_and_the_process_says_why(tmp_path, ardupilot):
    node, ap = make(tmp_path, ardupilot=ardupilot)
    node.scenario = dataclasses.replace(node.scenario, duration_s=1.5)

    def turn_over(a):
        a.q = frames.euler_to_quat(3.0, 0.0, 0.0)
    arm_hook(node, ap, when(P.FLYING, turn_over, after_ms=100))
    code, why = fly(node)
    assert code == 3 and "the vehicle is beyond control" in why and "tilt 3.00 rad" in why
    assert "forced a disarm" in why and "accepted its forced disarm" in why
    assert events(node)[-2:] == [E.LAW_DEAD, E.LAND_ACCEPTED]
    disarms = [p for c, p in ap.commands if c == mavlink.MAV_CMD_COMPONENT_ARM_DISARM and p[0] == 0.0]
    assert disarms and disarms[0][1] == FORCE_MAGIC and not ap.armed
    print("after the forced disarm:", [c for c, p in ap.commands][-3:])
