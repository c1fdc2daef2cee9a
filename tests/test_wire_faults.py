"""Issue 20 item 2, the offboard process's side: a vehicle nobody can fly (a rotor off) is told
by its own state, not by its error from the reference (gvac.offboard.supervise.ControlWatch
.uncontrolled): its body rate or tilt beyond a limit for 0.2 s of telemetry; the process then
forces a disarm (a land would not land it), says why and exits with its own status."""
import dataclasses
import math

import pytest

from flight_common import frames
from flight_common.types import VehicleState
from mavlink_bridge.link import mavlink2 as mavlink
from gvac.offboard.machine import Event as E, Phase as P
from gvac.offboard.supervise import (FORCE_MAGIC, UNCONTROLLED_FOR_S, UNCONTROLLED_RATE_RADPS,
                                     UNCONTROLLED_TILT_RAD, ControlWatch)
from offboard_fake import arm_hook, events, fly, make, when


def state(t, roll=0.0, rates=(0.0, 0.0, 0.0)):
    return VehicleState(t, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), frames.euler_to_quat(roll, 0.0, 0.0), rates)


def test_the_limits_lie_between_legitimate_flights_and_a_rotor_off():
    # measured in process (docs/faults.md): legitimate ≤ 5.12 rad/s and 1.84 rad (pid, aggressive);
    # motor 1 off on hover passes 8 rad/s 0.9–2.2 s after the fault (tuned, pid, tuned-rates)
    assert 5.12 * 1.5 <= UNCONTROLLED_RATE_RADPS and 1.84 < UNCONTROLLED_TILT_RAD < math.pi


def test_uncontrolled_needs_rate_or_tilt_beyond_for_its_time():
    w = ControlWatch()
    fast = (0.0, 0.0, UNCONTROLLED_RATE_RADPS + 0.1)
    assert w.uncontrolled(state(0.0, rates=(5.0, 5.0, 0.0))) is None     # 7.07 rad/s: within
    assert w.uncontrolled(state(0.0, rates=fast)) is None
    assert w.uncontrolled(state(UNCONTROLLED_FOR_S - 0.01, rates=fast)) is None and not w.kill
    assert w.uncontrolled(state(0.21, rates=(0.0, 0.0, 0.0))) is None           # back: restarts
    assert w.uncontrolled(state(0.3, rates=fast)) is None
    why = w.uncontrolled(state(0.3 + UNCONTROLLED_FOR_S, rates=fast))
    assert "body rate 8.1 rad/s" in why and w.kill
    tilt = ControlWatch()
    assert tilt.uncontrolled(state(0.0, roll=2.0)) is None and tilt.uncontrolled(state(1.0, roll=2.0)) is None
    tilt.uncontrolled(state(2.0, roll=2.2))
    assert "tilt 2.20 rad" in tilt.uncontrolled(state(2.2, roll=2.2))
    nan = ControlWatch()                                                  # NaN counts as beyond
    nan.uncontrolled(state(0.0, rates=(math.nan, 0.0, 0.0)))
    assert nan.uncontrolled(state(0.2, rates=(math.nan, 0.0, 0.0))) is not None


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
