"""The offboard process as a state machine, without sockets or the wall clock: every phase and
every transition of ``gvac.offboard.machine.TRANSITIONS``, against a fake autopilot that speaks
real pymavlink frames (``tests/offboard_fake.py``) on an injected clock."""
from __future__ import annotations

import dataclasses
import re
import signal
from pathlib import Path

import pytest

import gvac.common.config as config
from mavlink_bridge.link import mavlink2 as mavlink
from mavlink_bridge.messages import (
    MAIN_AUTO, MAIN_OFFBOARD, MAIN_POSCTL, SUB_AUTO_LOITER, InvalidMessage, StateAssembler)

from gvac.common.scenario import reference_at
import gvac.offboard.ardupilot as ardu
from gvac.offboard.machine import (
    EXIT_CODES, TRANSITIONS, Event, Machine, Phase, TransitionError, mermaid, parse_mermaid)
from gvac.offboard.node import OffboardNode, OffboardOptions
from gvac.offboard.sequences import Px4Sequence
from gvac.offboard.supervise import HEARTBEAT_FLOWING, IMPLAUSIBLE_RUN, LawWatch, LinkWatch, RateMeter, needed_rate_hz
from offboard_fake import (
    DURATION_S, GUIDED, LAND, FakeAutopilot, FakeClock, FakeLink, OtherSource, arm_hook, dead_law, events, poisoned_law, finite, fly,
    chain, make, scenario, when)

ROOT = Path(__file__).resolve().parent.parent
E, P = Event, Phase
PX4_START = [E.HEARTBEAT, E.START, E.STREAMS_SET, E.PRESTREAMED, E.MODE_SET, E.ARMED]
PX4_FLIGHT = PX4_START + [E.SCENARIO_DONE, E.LAND_ACCEPTED, E.DISARMED]
def changing(ap):
    """The commands sent that change the vehicle (AUTOPILOT_VERSION's REQUEST_MESSAGE does not)."""
    return [c for c, _ in ap.commands if c != mavlink.MAV_CMD_REQUEST_MESSAGE]


ARDU_START = [E.HEARTBEAT, E.START, E.STREAMS_SET, E.PRESTREAMED, E.MODE_SET, E.ARMED_ON_GROUND,
              E.TAKEOFF_ACCEPTED, E.AT_ALTITUDE]


# ---------------------------------------------------------------- whole flights
def test_px4_flight_goes_through_every_start_and_land_phase(tmp_path):
    node, ap = make(tmp_path)
    code, res = fly(node)
    assert code == 0, node.said
    assert events(node) == PX4_FLIGHT
    assert [p for p, _, _ in node.machine.history] == [
        P.WAITING, P.SURVEY, P.STREAMS, P.PRESTREAM, P.MODE_REQUESTED, P.ARMING, P.FLYING,
        P.LAND_REQUESTED, P.LANDING]
    # one log row per 4 ms sample over the scenario, t = 0 … duration − 4 ms
    assert res.log.shape[0] == round(DURATION_S * 250)
    assert res.log[0, 0] == 0.0 and res.log[-1, 0] == pytest.approx(DURATION_S - 0.004, abs=1e-9)
    assert res.metrics["telemetry_rate_hz"] == pytest.approx(250.0, rel=1e-12)
    sent = [c for c, _ in ap.commands]
    assert sent == [mavlink.MAV_CMD_REQUEST_MESSAGE] + [mavlink.MAV_CMD_SET_MESSAGE_INTERVAL] * 3 + [
        mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, mavlink.MAV_CMD_NAV_LAND]
    assert ap.commands[0][1][0] == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION     # asked once, answered
    assert [p[1] for c, p in ap.commands[1:3]] == [4000.0, 4000.0]          # 1e6 / 250 Hz [µs]
    assert "[offboard] PX4 v1.13.3" in node.said
    assert ap.setpoints and all(m.get_type() == "SET_ACTUATOR_CONTROL_TARGET" for _, m in ap.setpoints)
    assert "[offboard] landed and disarmed" in node.said and node.link.closed


def test_ardupilot_takes_off_then_the_law_flies_and_lands_in_land_mode(tmp_path):
    node, ap = make(tmp_path, ardupilot=True)
    code, res = fly(node)
    assert code == 0, node.said
    assert events(node) == ARDU_START + [E.SCENARIO_DONE, E.LAND_ACCEPTED, E.DISARMED]
    modes = [p[1] for c, p in ap.commands if c == mavlink.MAV_CMD_DO_SET_MODE]
    assert modes == [GUIDED, LAND]
    takeoff = [p[6] for c, p in ap.commands if c == mavlink.MAV_CMD_NAV_TAKEOFF]
    start_alt = reference_at(scenario().reference, 0.0).altitude_m
    assert takeoff == [pytest.approx(max(start_alt, ardu.MIN_TAKEOFF_M), abs=1e-6)]   # float32 param7
    # no setpoint before the law: one per sample from the hand-over at the altitude on
    assert res.log.shape[0] == round(DURATION_S * 250)
    assert len(ap.setpoints) == round(DURATION_S * 250) + 1   # + the sample that asked for LAND
    assert all(m.get_type() == "SET_ATTITUDE_TARGET" for _, m in ap.setpoints)
    assert ap.params["GUID_OPTIONS"] == 0.0          # bit 3 set for the flight, restored at close


def test_ardupilot_from_the_ground_flies_the_law_from_the_arming(tmp_path):
    node, ap = make(tmp_path, ardupilot=True, from_ground=True)
    code, _ = fly(node)
    assert code == 0, node.said
    assert events(node) == [E.HEARTBEAT, E.START, E.STREAMS_SET, E.PRESTREAMED, E.MODE_SET, E.ARMED,
                            E.SCENARIO_DONE, E.LAND_ACCEPTED, E.DISARMED]
    assert mavlink.MAV_CMD_NAV_TAKEOFF not in [c for c, _ in ap.commands]


def _flying(ap, mode):
    ap.armed, ap.landed_state, ap.applied_thrust = True, mavlink.MAV_LANDED_STATE_IN_AIR, 0.55
    ap.p[2] = -1.0
    ap.set_mode(*mode)


def test_a_vehicle_flying_in_offboard_is_taken_over_without_mode_or_arming(tmp_path):
    node, ap = make(tmp_path)
    _flying(ap, (MAIN_OFFBOARD, 0))
    code, res = fly(node)
    assert code == 0, node.said
    assert events(node) == [E.HEARTBEAT, E.TAKEOVER, E.IN_MODE, E.SCENARIO_DONE, E.LAND_ACCEPTED, E.DISARMED]
    assert [c for c, _ in ap.commands][4:] == [mavlink.MAV_CMD_NAV_LAND]     # after REQUEST_MESSAGE, 3 streams
    # the streams were set before the first sample: the law's setpoint is the first sent; what
    # would have bridged until then is the thrust the autopilot applied (ATTITUDE_TARGET)
    thrust_max = config.load("vehicle", "default").thrust_max_n
    assert node.bridge[0] == pytest.approx(0.55 * thrust_max, rel=1e-6)
    assert len(ap.setpoints) == round(DURATION_S * 250) + 1 and res.log.shape[0] == round(DURATION_S * 250)


def test_a_vehicle_in_the_failsafe_hold_is_taken_over_through_offboard(tmp_path):
    node, ap = make(tmp_path)
    _flying(ap, (MAIN_AUTO, SUB_AUTO_LOITER))
    ap.system_status = mavlink.MAV_STATE_CRITICAL
    code, _ = fly(node)
    assert code == 0, node.said
    assert events(node)[:5] == [E.HEARTBEAT, E.TAKEOVER, E.STREAMS_SET, E.PRESTREAMED, E.MODE_SET_ARMED]
    assert mavlink.MAV_CMD_COMPONENT_ARM_DISARM not in [c for c, _ in ap.commands]


# ---------------------------------------------------------------- refusals at the start
def test_no_heartbeat(tmp_path):
    node, ap = make(tmp_path, heartbeat_timeout_s=2.0)
    ap.heartbeats = False
    code, why = fly(node)
    assert code == 1 and "no autopilot HEARTBEAT" in why and events(node) == [E.NO_HEARTBEAT]
    assert node.clock() == pytest.approx(2.0, abs=0.25)


def test_a_vehicle_in_a_pilots_mode_is_refused(tmp_path):
    node, ap = make(tmp_path)
    _flying(ap, (MAIN_POSCTL, 0))
    code, why = fly(node)
    assert code == 4 and "never taken over" in why and events(node) == [E.HEARTBEAT, E.REFUSED]
    assert changing(ap) == [] and ap.setpoints == []


def test_ardupilot_refuses_the_torque_path(tmp_path):
    clock = FakeClock()
    ap = FakeAutopilot(clock, ardupilot=True)
    node = OffboardNode(config.load("vehicle", "default"), config.load("controller", "tuned"), scenario(),
                        OffboardOptions(output="torque", state_dir=tmp_path), 250.0, log=lambda s: None,
                        link=FakeLink(ap), clock=clock)
    code, why = fly(node)
    assert code == 2 and "no torque input" in why and events(node) == [E.HEARTBEAT, E.BAD_SETUP]


def test_ardupilot_without_parameter_answers_is_not_flown(tmp_path):
    node, ap = make(tmp_path, ardupilot=True)
    ap.answers_params = False
    code, why = fly(node)
    assert code == 1 and "GUID_OPTIONS: no PARAM_VALUE" in why
    assert events(node) == [E.HEARTBEAT, E.COMMAND_FAILED]


# ---------------------------------------------------------------- commands refused or lost
def test_a_refused_mode_says_what_the_autopilot_said(tmp_path):
    node, ap = make(tmp_path)
    ap.answer[mavlink.MAV_CMD_DO_SET_MODE] = mavlink.MAV_RESULT_DENIED
    code, why = fly(node)
    assert code == 1 and why == "OFFBOARD: refused, MAV_RESULT_DENIED"
    assert events(node) == PX4_START[:4] + [E.COMMAND_FAILED]


@pytest.mark.parametrize("command, phase", [
    (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, P.ARMING), (mavlink.MAV_CMD_NAV_LAND, P.LAND_REQUESTED)])
def test_a_command_never_answered_fails_at_its_deadline(tmp_path, command, phase):
    node, ap = make(tmp_path, command_deadline_s=2.0)
    ap.answer[command] = None
    code, why = fly(node)
    # an aborted flight's close asks PX4 to land once more, LAND_TRIES times, unawaited
    after = Px4Sequence.LAND_TRIES if command == mavlink.MAV_CMD_NAV_LAND else 0
    tries = sum(c == command for c, _ in ap.commands) - after
    assert code == 1 and f"no COMMAND_ACK within 2 s ({tries} tries)" in why
    assert node.machine.history[-1][:2] == (phase, E.COMMAND_FAILED)
    # resent every 0.3 s (ack_timeout_s) for 2 s: the first try and 6 resends
    assert tries == 7


def test_a_refused_take_off_is_not_flown(tmp_path):
    node, ap = make(tmp_path, ardupilot=True)
    ap.answer[mavlink.MAV_CMD_NAV_TAKEOFF] = mavlink.MAV_RESULT_FAILED
    code, why = fly(node)
    assert code == 1 and "take-off" in why and "MAV_RESULT_FAILED" in why
    assert node.machine.history[-1][:2] == (P.TAKEOFF_REQUESTED, E.COMMAND_FAILED)
    assert ap.commands[-1][0] == mavlink.MAV_CMD_DO_SET_MODE and ap.commands[-1][1][1] == LAND   # landed at close


@pytest.mark.parametrize("result", [mavlink.MAV_RESULT_DENIED, None])
def test_refused_stream_requests_fly_with_what_the_autopilot_streams(tmp_path, result):
    """SET_MESSAGE_INTERVAL refused (or never answered): not an abort; the rate measured decides."""
    node, ap = make(tmp_path, command_deadline_s=1.0)
    ap.answer[mavlink.MAV_CMD_SET_MESSAGE_INTERVAL] = result
    code, res = fly(node)
    assert code == 0, node.said
    refusals = [s for s in node.said if "streams by default" in s]
    assert len(refusals) == 2 and "ATTITUDE_QUATERNION 50 Hz, LOCAL_POSITION_NED 30 Hz" in refusals[0]
    assert any("without the vehicle's saturation" in s for s in node.said)      # ACTUATOR_OUTPUT_STATUS
    assert res.metrics["telemetry_rate_hz"] == pytest.approx(250.0, rel=1e-12)


def test_a_telemetry_rate_below_what_the_law_needs_is_refused(tmp_path):
    """Streams refused, and the autopilot's default 50 Hz state rate for a 250 Hz law."""
    node, ap = make(tmp_path, rate_hz=50.0)
    ap.answer[mavlink.MAV_CMD_SET_MESSAGE_INTERVAL] = mavlink.MAV_RESULT_DENIED
    code, why = fly(node)
    assert code == 5 == EXIT_CODES[E.RATE_LOW]
    assert "telemetry rate 50.0 states/s" in why and "below the 125.0" in why
    assert events(node)[-1] is E.RATE_LOW and ap.setpoints and not any(
        c == mavlink.MAV_CMD_DO_SET_MODE for c, _ in ap.commands)


def test_a_lower_control_rate_flies_at_the_rate_the_autopilot_gives(tmp_path):
    node, ap = make(tmp_path, rate_hz=50.0, control_rate_hz=50.0)
    code, res = fly(node)
    assert code == 0, node.said
    assert res.metrics["telemetry_rate_hz"] == pytest.approx(50.0, rel=1e-12)
    assert res.log.shape[0] == round(DURATION_S * 50)


# ---------------------------------------------------------------- faults in every phase
# the faults, and how each phase is held long enough to be hit in it
FAULTS = {"stale": (E.STALE, lambda ap: setattr(ap, "telemetry", False)),
          "link": (E.LINK_LOST, lambda ap: ap.__dict__.update(heartbeats=False, telemetry=False)),
          "reboot": (E.REBOOTED, lambda ap: ap.reboot())}
HOLD = {P.STREAMS: (False, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL), P.PRESTREAM: (False, None),
        P.MODE_REQUESTED: (False, mavlink.MAV_CMD_DO_SET_MODE),
        P.ARMING: (False, mavlink.MAV_CMD_COMPONENT_ARM_DISARM),
        P.TAKEOFF_REQUESTED: (True, mavlink.MAV_CMD_NAV_TAKEOFF), P.CLIMBING: (True, "no climb"),
        P.FLYING: (False, None), P.LAND_REQUESTED: (False, mavlink.MAV_CMD_NAV_LAND),
        P.LANDING: (False, "no disarm"), P.SAFETY_LAND: (False, "dead law"),
        P.STOPPING: (False, "stopping")}


def _hold(node, ap, how):
    if how == "no climb":
        ap.climbs = False
    elif how == "no disarm":
        ap.disarms = False
    elif how == "dead law":
        dead_law(node)
        ap.answer[mavlink.MAV_CMD_NAV_LAND] = None
    elif how == "stopping":                 # SIGINT in flight, its land never answered
        ap.answer[mavlink.MAV_CMD_NAV_LAND] = None
        chain(ap, when(P.FLYING, lambda a: node.request_stop(signal.SIGINT), after_ms=20), node)
    elif how is not None:
        ap.answer[how] = None


@pytest.mark.parametrize("fault", FAULTS)
@pytest.mark.parametrize("phase", HOLD, ids=lambda p: p.value)
def test_a_fault_in_any_phase_stops_commanding(tmp_path, phase, fault):
    ardupilot, how = HOLD[phase]
    node, ap = make(tmp_path, ardupilot=ardupilot, command_deadline_s=30.0, land_timeout_s=30.0,
                    heartbeat_lost_s=0.3)
    ap.hb_period_ms = 100             # heartbeats at 10 Hz, lost after 0.3 s: within every phase
    _hold(node, ap, how)
    event, action = FAULTS[fault]
    chain(ap, when(phase, action, after_ms=20), node)
    code, why = fly(node)
    assert node.machine.history[-1] == (phase, event, P.ABORTED), (events(node), node.said)
    assert code == 3 and "stopped commanding" in why
    n = len(ap.setpoints)
    t_fault = node.clock()
    if fault == "stale":           # 0.5 s without a state (the autopilot's clock runs in real time)
        assert "telemetry stale for 0.5" in why
    elif fault == "link":          # 0.3 s of silence, no HEARTBEAT (three missed at 10 Hz), judged at
        silent = float(re.search(r"for ([0-9.]+) s", why).group(1))   # the next idle turn (≤ 0.1 s)
        assert why.startswith("no HEARTBEAT from the autopilot") and 0.3 <= silent <= 0.45
    else:
        assert "rebooted" in why or "disarmed during the flight" in why
    assert len(ap.setpoints) == n and node.clock() == t_fault      # nothing after the stop


def test_heartbeats_are_judged_lost_at_3_s_on_a_silent_link_and_at_9_s_while_telemetry_flows():
    """MAVSDK's 3 s on a link gone quiet; three times that while the vehicle's telemetry still
    arrives (a lossy link misses three 1 Hz heartbeats in a row once in 125 windows at 20 %)."""
    clock = FakeClock()
    watch = LinkWatch(0.5, 3.0, clock)
    watch.heartbeat.heard()
    for ms in range(0, 9001, 4):                 # telemetry at 250 Hz, no HEARTBEAT after t = 0
        clock.t = ms / 1000
        watch.telemetry.heard()
        assert (watch.link_lost() is not None) == (clock.t > 3.0 * HEARTBEAT_FLOWING), clock.t
    clock.t = 9.01
    assert "9.0 s while its telemetry still arrives" in watch.link_lost()
    quiet = LinkWatch(0.5, 3.0, clock)
    clock.t = 0.0
    quiet.heartbeat.heard()
    quiet.telemetry.heard()
    clock.t = 3.0
    assert quiet.link_lost() is None
    clock.t = 3.01                                # telemetry as quiet as the heartbeats: lost
    assert quiet.link_lost().startswith("no HEARTBEAT from the autopilot for 3.0 s (link lost")


def test_a_lossy_links_missed_heartbeats_do_not_end_a_flight_whose_telemetry_flows(tmp_path):
    """Heartbeats at 10 Hz of which four in five are lost (0.5 s gaps, beyond the 0.3 s limit of
    a quiet link, within its 0.9 s while telemetry flows): the flight is flown to the end."""
    node, ap = make(tmp_path, heartbeat_lost_s=0.3)
    ap.hb_period_ms = 100

    def lossy(a, ms):
        a.heartbeats = (ms // 100) % 5 == 0
    ap.on_tick = lossy
    code, res = fly(node)
    assert code == 0, res
    assert events(node) == PX4_FLIGHT


def test_ten_implausible_samples_in_a_row_are_stale_telemetry(tmp_path):
    """The state assembler's plausibility gate (mavlink_bridge.envelope) refuses samples at
    1e30 m and counts them (``implausible_run``); ten in a row stop the flight."""
    node, ap = make(tmp_path)
    arm_hook(node, ap, when(P.FLYING, lambda a: a.teleport(2, 1e30), after_ms=40))
    code, why = fly(node)
    assert code == 3 and f"{IMPLAUSIBLE_RUN} implausible samples in a row" in why
    assert node.machine.history[-1] == (P.FLYING, E.STALE, P.ABORTED)
    assert node.assembler.implausible_run == IMPLAUSIBLE_RUN      # judged at the tenth, not later
    assert all(finite(*m.controls[:4]) for _, m in ap.setpoints)


def test_a_pilot_taking_the_mode_ends_the_flight(tmp_path):
    node, ap = make(tmp_path)
    arm_hook(node, ap, when(P.FLYING, lambda a: (a.set_mode(MAIN_POSCTL), a.heartbeat()), after_ms=40))
    code, why = fly(node)
    assert code == 1 and why.startswith("autopilot left OFFBOARD during the flight")
    assert node.machine.history[-1] == (P.FLYING, E.MODE_TAKEN, P.ABORTED)


@pytest.mark.parametrize("ardupilot", [False, True])
def test_a_disarm_in_flight_is_a_reboot(tmp_path, ardupilot):
    node, ap = make(tmp_path, ardupilot=ardupilot)
    arm_hook(node, ap, when(P.FLYING, lambda a: (setattr(a, "armed", False), a.heartbeat()), after_ms=40))
    code, why = fly(node)
    assert code == 3 and "disarmed during the flight" in why
    assert node.machine.history[-1] == (P.FLYING, E.REBOOTED, P.ABORTED)


@pytest.mark.parametrize("phase", [P.TAKEOFF_REQUESTED, P.CLIMBING], ids=lambda p: p.value)
def test_a_take_off_that_does_not_end_times_out(tmp_path, phase):
    """NAV_TAKEOFF never ACKed (its deadline longer), or ACKed and no climb: 30 s of telemetry."""
    node, ap = make(tmp_path, ardupilot=True, rate_hz=50.0, control_rate_hz=50.0, command_deadline_s=60.0)
    _hold(node, ap, HOLD[phase][1])
    code, why = fly(node)
    assert code == 1 and "not steady at" in why and "30 s after NAV_TAKEOFF" in why
    assert node.machine.history[-1] == (phase, E.TIMEOUT, P.ABORTED)


def test_a_land_that_never_disarms_times_out(tmp_path):
    node, ap = make(tmp_path, land_timeout_s=2.0)
    ap.disarms = False
    code, why = fly(node)
    assert code == 1 and why == "not disarmed 2 s after NAV_LAND"
    assert node.machine.history[-1] == (P.LANDING, E.TIMEOUT, P.ABORTED)


# ---------------------------------------------------------------- the law gives up
@pytest.mark.parametrize("ardupilot", [False, True])
def test_a_law_non_finite_for_0_1_s_lands_and_says_why(tmp_path, ardupilot):
    node, ap = make(tmp_path, ardupilot=ardupilot)
    dead_law(node, after_s=0.1)
    code, why = fly(node)
    assert code == 3 and "not finite for 0.1 s" in why and "accepted its land" in why
    assert events(node)[-2:] == [E.LAW_DEAD, E.LAND_ACCEPTED]
    assert node.machine.history[-2][0] is P.FLYING
    last = ap.commands[-1]
    if ardupilot:
        assert last[0] == mavlink.MAV_CMD_DO_SET_MODE and last[1][1] == LAND
    else:
        assert last[0] == mavlink.MAV_CMD_NAV_LAND
    # the last finite setpoint was held for the 0.1 s (25 samples at 250 Hz, the first at 0.1 s
    # included), then nothing: 0.1 s of good ones, then 0.1 s of the held one
    assert node.guard.counts["non_finite"] == 26
    assert all(finite(*(m.controls[:4] if not ardupilot else (m.thrust, m.body_roll_rate)))
               for _, m in ap.setpoints)


@pytest.mark.parametrize("ardupilot", [False, True])
def test_a_law_that_holds_its_own_command_for_0_1_s_lands(tmp_path, ardupilot):
    """The real law, fed NaN, returns its last finite command (never a non-finite one): its
    count of held commands is what the watch sees, so it still lands after 0.1 s."""
    node, ap = make(tmp_path, ardupilot=ardupilot)
    poisoned_law(node, after_s=0.1)
    code, why = fly(node)
    assert code == 3 and "not finite for 0.1 s" in why and "accepted its land" in why
    assert events(node)[-2:] == [E.LAW_DEAD, E.LAND_ACCEPTED]
    assert node.guard.counts["non_finite"] == 0          # nothing non-finite reached the guard
    assert all(finite(*(m.controls[:4] if not ardupilot else (m.thrust, m.body_roll_rate)))
               for _, m in ap.setpoints)


def test_a_law_dead_while_the_land_is_asked_waits_for_that_land(tmp_path):
    node, ap = make(tmp_path)
    ap.answer[mavlink.MAV_CMD_NAV_LAND] = None
    dead_law(node, after_s=DURATION_S + 0.05)
    arm_hook(node, ap, when(P.SAFETY_LAND, lambda a: a.answer.pop(mavlink.MAV_CMD_NAV_LAND), after_ms=0))
    code, why = fly(node)
    assert code == 3 and "accepted its land" in why
    assert node.machine.history[-2] == (P.LAND_REQUESTED, E.LAW_DEAD, P.SAFETY_LAND)
    assert [c for c, _ in ap.commands].count(mavlink.MAV_CMD_DO_SET_MODE) == 1   # no second command kind


def test_a_refused_safety_land_is_said(tmp_path):
    node, ap = make(tmp_path)
    dead_law(node)
    ap.answer[mavlink.MAV_CMD_NAV_LAND] = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    code, why = fly(node)
    assert code == 3 and "not finite" in why and "land: refused, MAV_RESULT_TEMPORARILY_REJECTED" in why
    assert node.machine.history[-1] == (P.SAFETY_LAND, E.LAND_REFUSED, P.ABORTED)


# ---------------------------------------------------------------- the table and its parts
def test_every_transition_of_the_table_is_exercised_by_these_tests():
    """The paths these tests assert, replayed through the table, cover it whole."""
    seen = set()

    def walk(path):
        phase = P.WAITING
        for e in path:
            seen.add((phase, e))
            phase = TRANSITIONS[(phase, e)]
    for path in (PX4_FLIGHT, ARDU_START + [E.SCENARIO_DONE, E.LAND_ACCEPTED, E.DISARMED],
                 [E.HEARTBEAT, E.START, E.STREAMS_SET, E.PRESTREAMED, E.MODE_SET, E.ARMED],
                 [E.HEARTBEAT, E.TAKEOVER, E.IN_MODE], PX4_START[:4] + [E.MODE_SET_ARMED],
                 [E.NO_HEARTBEAT], [E.HEARTBEAT, E.REFUSED], [E.HEARTBEAT, E.BAD_SETUP],
                 [E.HEARTBEAT, E.COMMAND_FAILED], PX4_START[:4] + [E.COMMAND_FAILED],
                 PX4_START[:5] + [E.COMMAND_FAILED], PX4_FLIGHT[:7] + [E.COMMAND_FAILED],
                 ARDU_START[:6] + [E.COMMAND_FAILED], PX4_START[:3] + [E.RATE_LOW],
                 PX4_START + [E.MODE_TAKEN], ARDU_START[:6] + [E.TIMEOUT], ARDU_START[:7] + [E.TIMEOUT],
                 PX4_FLIGHT[:8] + [E.TIMEOUT], PX4_START + [E.LAW_DEAD, E.LAND_ACCEPTED],
                 PX4_START + [E.LAW_DEAD, E.LAND_REFUSED], PX4_FLIGHT[:7] + [E.LAW_DEAD],
                 PX4_START + [E.SIGNAL, E.STOPPED], PX4_FLIGHT[:7] + [E.SIGNAL], ARDU_START[:6] + [E.SIGNAL],
                 ARDU_START[:7] + [E.SIGNAL], [E.SIGNAL], [E.HEARTBEAT, E.SIGNAL],
                 [E.HEARTBEAT, E.TAKEOVER, E.STREAMS_SET, E.PRESTREAMED, E.SIGNAL_ARMED, E.STOPPED],
                 PX4_START[:5] + [E.SIGNAL_ARMED, E.STOPPED],
                 *(PX4_START[:k] + [E.SECOND_SOURCE] for k in range(1, 6))):    # test_offboard_sources
        walk(path)
    for phase in SIGNAL_ON_GROUND:                    # a signal before (or after) the flight
        ardupilot, _ = HOLD[phase]
        prefix = {P.SAFETY_LAND: PX4_START + [E.LAW_DEAD]}.get(phase)
        start = ARDU_START if ardupilot else PX4_FLIGHT
        if prefix is None:
            prefix = start[:next(i for i, e in enumerate(start) if TRANSITIONS[_at(start, i)] is phase) + 1]
        walk(prefix + [E.SIGNAL])
    for phase, (ardupilot, _) in HOLD.items():        # the fault matrix: each fault in each phase
        start = ARDU_START if ardupilot else PX4_FLIGHT
        prefix = {P.SAFETY_LAND: PX4_START + [E.LAW_DEAD], P.STOPPING: PX4_START + [E.SIGNAL]}.get(phase)
        if prefix is None:
            prefix = start[:next(i for i, e in enumerate(start) if TRANSITIONS[_at(start, i)] is phase) + 1]
        for event, _ in FAULTS.values():
            walk(prefix + [event])
    assert seen == set(TRANSITIONS)


def _at(path, i):
    phase = P.WAITING
    for e in path[:i]:
        phase = TRANSITIONS[(phase, e)]
    return phase, path[i]


def test_an_event_the_phase_does_not_expect_is_a_bug():
    m = Machine(say=lambda s: None)
    with pytest.raises(TransitionError, match="phase waiting: event 'armed' not in the table"):
        m.fire(E.ARMED)
    assert m.phase is P.WAITING and m.history == []


def test_every_abort_has_an_exit_status():
    for (_, e), nxt in TRANSITIONS.items():
        if nxt is P.ABORTED:
            assert EXIT_CODES[e] in (1, 2, 3, 4, 5, 6)


def test_the_docs_draw_the_table():
    text = (ROOT / "docs" / "offboard.md").read_text()
    block = re.search(r"```mermaid\n(.*?)```", text, re.S).group(1)
    assert parse_mermaid(block) == TRANSITIONS
    assert block.strip() == mermaid().strip()


def test_the_rate_rule():
    meter = RateMeter()
    assert meter.rate_hz() == 0.0
    for k in range(126):
        meter.add(1.0 + 0.004 * k)
    assert meter.rate_hz() == pytest.approx(250.0, rel=1e-12)
    tuned = config.load("controller", "tuned")
    assert needed_rate_hz(tuned, 250.0) == 125.0                          # half the control rate
    assert needed_rate_hz(tuned, 30.0) == pytest.approx(1.0 / tuned.dt_max_s)   # 1/dt_max_s = 20 Hz
    assert needed_rate_hz(None, 30.0) == 15.0


def test_the_law_watch_counts_telemetry_time_not_samples():
    w = LawWatch(0.1)
    assert not w.dead(False, 1.0) and not w.dead(False, 1.096)
    assert w.dead(False, 1.1)
    assert not w.dead(True, 1.2) and not w.dead(False, 1.25) and w.dead(False, 1.35)


# ---------------------------------------------------------------- what else the link carries
def test_the_link_carries_more_than_the_machine_needs(tmp_path, vehicle):
    """Another vehicle's frames, the autopilot's TIMESYNC requests, IN_PROGRESS before an ACK,
    the motor outputs: counted, answered or used, and the flight is the same flight."""
    node, ap = make(tmp_path)
    ap.others, ap.timesync = [OtherSource(2, from_ms=4)], True       # heard after the autopilot
    ap.in_progress = {mavlink.MAV_CMD_NAV_LAND}
    ap.outputs_n = ([vehicle.mass_kg * vehicle.gravity_mps2 / 4] * 4, vehicle.motor_thrust_max_n)
    delivered = []
    real = node.ctrl.update
    node.ctrl.update = lambda s, r, d=None: (delivered.append(d), real(s, r, d))[1]
    code, res = fly(node)
    assert code == 0 and events(node) == PX4_FLIGHT, node.said
    assert res.metrics["other_sources"]["system 2 at 127.0.0.1:14581"] > DURATION_S * 250
    assert [t for t in node.said if "another source" in t] == [
        "[offboard] another source on the link: system 2 at 127.0.0.1:14581 (HEARTBEAT) not the vehicle "
        "flown (system 1 at 127.0.0.1:14580): counted, never used"]
    assert res.log.shape[0] == round(DURATION_S * 250)
    # the outputs stamped with the sample arrive before the setpoint of that sample: each step
    # sees the wrench of the hover outputs (4 × m g / 4) or none yet
    seen = [d for d in delivered if d is not None]
    assert seen and all(d.thrust_n == pytest.approx(vehicle.mass_kg * vehicle.gravity_mps2, rel=1e-5) for d in seen)


def test_a_repeated_sample_is_answered_again(tmp_path):
    """The lockstep beacon: the same stamp again gets the last setpoint again, and keeps the
    telemetry alive (no new state)."""
    node, ap = make(tmp_path)

    def beacon(a, ms):
        if hook.node.machine.phase is P.FLYING and ms % 40 == 0:
            a.send(a.mav.attitude_quaternion_encode(a.now_ms() - 4, *a.q, 0.0, 0.0, 0.0))
    hook = beacon
    arm_hook(node, ap, hook)
    code, res = fly(node)
    assert code == 0, node.said
    stamps = [m.time_usec for _, m in ap.setpoints]
    repeats = len(stamps) - len(set(stamps))
    assert repeats == DURATION_S * 1000 // 40 - 1 or repeats == DURATION_S * 1000 // 40
    assert res.log.shape[0] == round(DURATION_S * 250)


def test_a_fixed_delay_is_compensated_by_the_predictor(tmp_path, tuned):
    node, ap = make(tmp_path, controller=dataclasses.replace(tuned, delay_compensation=0.01))
    code, res = fly(node)
    assert code == 0, node.said
    dc = res.metrics["link"]["delay_compensation"]
    assert dc["setting"] == 0.01 and dc["horizon_ms_p50"] == pytest.approx(10.05) and dc["horizon_ms_mean"] == pytest.approx(10.0)


def test_a_law_non_finite_from_its_first_step_sends_nothing(tmp_path):
    """ArduCopter from the ground: no setpoint before the law, so no good one to hold."""
    node, ap = make(tmp_path, ardupilot=True, from_ground=True)
    dead_law(node, after_s=0.0)
    code, why = fly(node)
    assert code == 3 and "not finite" in why
    assert ap.setpoints == [] and node.guard.counts == {"sent": 0, "limited": 0, "non_finite": 26}


def test_a_control_rate_above_the_millisecond_stamps_is_refused(tmp_path):
    with pytest.raises(ValueError, match="control rate 1001 Hz: above 1000 Hz"):
        make(tmp_path, control_rate_hz=1001.0)


def test_samples_stamped_in_the_past_are_not_a_reboot_unless_a_clock_runs_from_there(tmp_path):
    """Two lone samples 3 s in the past (a lying or replaying link), and two that do not follow
    each other: refused by the state assembler, the flight goes on; three in a row that run on
    from the past: the autopilot booted again."""
    from gvac.offboard.supervise import RebootWatch
    node, ap = make(tmp_path)

    def lie(a, ms):
        if hook.node.machine.phase is P.FLYING and ms % 80 == 0:
            t = a.now_ms() - 3000 + (ms % 160) * 5          # back, but not a running clock
            a.send(a.mav.attitude_quaternion_encode(t, *a.q, 0.0, 0.0, 0.0))
    hook = lie
    arm_hook(node, ap, hook)
    code, res = fly(node)
    assert code == 0 and events(node) == PX4_FLIGHT, node.said
    assert res.log.shape[0] == round(DURATION_S * 250)
    w, asm = RebootWatch(), StateAssembler()
    asm.last_stamp_ms = 9000
    mav = ap.mav
    q = [mav.attitude_quaternion_encode(t, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) for t in (100, 400, 404, 408)]
    said = [w.check(asm, m) for m in q]
    assert said[:3] == [None, None, None]                   # 400 broke the run 100 had started
    assert "from 9.000 s to 0.400 s (3 samples in a row" in said[3]
    assert w.check(asm, ap.mav.local_position_ned_encode(8000, 0, 0, 0, 0, 0, 0)) is None


def test_a_pre_stream_whose_telemetry_stands_still_ends_on_the_clock(tmp_path):
    """A lockstep autopilot that never gets our setpoints re-sends its sample (the beacon, which
    keeps the link alive): the pre-stream ends after ``prestream_deadline_s`` of the clock with
    the rate it measured, 0 states/s, and the flight is refused."""
    node, ap = make(tmp_path, prestream_deadline_s=2.0)
    t0 = []
    arm_hook(node, ap, when(P.PRESTREAM, lambda a: (t0.append(a.clock.t), setattr(a, "frozen_ms", a.now_ms()))))
    code, why = fly(node)
    assert code == 5 and "telemetry rate 0.0 states/s measured in the pre-stream" in why
    assert node.clock() - t0[0] == pytest.approx(2.0, abs=0.01)


# ---------------------------------------------------------------- stopped by a signal
SIGNAL_ON_GROUND = (P.STREAMS, P.PRESTREAM, P.MODE_REQUESTED, P.ARMING, P.LANDING, P.SAFETY_LAND)


@pytest.mark.parametrize("ardupilot, on_stop, signum, command, mode", [
    (False, "land", signal.SIGINT, mavlink.MAV_CMD_NAV_LAND, None),
    (False, "hold", signal.SIGTERM, mavlink.MAV_CMD_DO_SET_MODE, (MAIN_AUTO, SUB_AUTO_LOITER)),
    (True, "land", signal.SIGTERM, mavlink.MAV_CMD_DO_SET_MODE, (LAND, 0)),
    (True, "hold", signal.SIGINT, mavlink.MAV_CMD_DO_SET_MODE, (ardu.LOITER, 0))])
def test_a_signal_in_flight_asks_for_the_on_stop_command_and_reports_its_answer(
        tmp_path, ardupilot, on_stop, signum, command, mode):
    node, ap = make(tmp_path, ardupilot=ardupilot, on_stop=on_stop, log_csv=tmp_path / "log.csv")
    arm_hook(node, ap, when(P.FLYING, lambda a: node.request_stop(signum), after_ms=200))
    code, why = fly(node)
    assert code == 128 + signum and events(node)[-2:] == [E.SIGNAL, E.STOPPED]
    assert why.startswith(f"{signal.Signals(signum).name} in flight: asking the autopilot for its {on_stop}: ")
    assert why.endswith(": accepted")
    c, params = ap.commands[-1] if not ardupilot else [x for x in ap.commands if x[0] == command][-1]
    assert c == command
    if mode is not None:
        assert (params[1], params[2]) == mode
    # the part flown: 0.2 s of rows (50 samples, the first at t = 0; ArduCopter: + the sample
    # of the hand-over, flown as it arrives), in log.csv, closed
    rows = 50 + ardupilot
    assert node.rows.n == rows and (tmp_path / "log.csv").read_text().count("\n") == rows + 1


def test_on_stop_none_asks_for_nothing(tmp_path):
    node, ap = make(tmp_path, on_stop="none")
    arm_hook(node, ap, when(P.FLYING, lambda a: node.request_stop(signal.SIGINT), after_ms=100))
    code, why = fly(node)
    assert code == 130 and "nothing asked (--on-stop none)" in why
    assert [c for c, _ in ap.commands][-1] == mavlink.MAV_CMD_COMPONENT_ARM_DISARM


def test_a_signal_while_the_land_is_asked_waits_for_that_land(tmp_path):
    node, ap = make(tmp_path, command_deadline_s=1.0)
    ap.answer[mavlink.MAV_CMD_NAV_LAND] = None
    arm_hook(node, ap, when(P.LAND_REQUESTED, lambda a: node.request_stop(signal.SIGINT), after_ms=100))
    code, why = fly(node)
    assert code == 130 and why.endswith("land no COMMAND_ACK within 1 s (4 tries)")
    assert node.machine.history[-2:] == [(P.LAND_REQUESTED, E.SIGNAL, P.STOPPING),
                                         (P.STOPPING, E.STOPPED, P.INTERRUPTED)]


def test_a_signal_during_the_take_off_drops_it_and_lands(tmp_path):
    node, ap = make(tmp_path, ardupilot=True)
    ap.answer[mavlink.MAV_CMD_NAV_TAKEOFF] = None
    arm_hook(node, ap, when(P.TAKEOFF_REQUESTED, lambda a: node.request_stop(signal.SIGINT), after_ms=100))
    code, why = fly(node)
    assert code == 130 and why.endswith("asking the autopilot for its land: accepted")
    modes = [p[1] for c, p in ap.commands if c == mavlink.MAV_CMD_DO_SET_MODE]
    assert modes == [GUIDED, LAND]                   # LAND once: not again at close
    assert node.rows.n == 0 and not (tmp_path / "log.csv").exists()


def test_a_second_signal_does_not_wait_for_the_answer(tmp_path):
    node, ap = make(tmp_path)
    ap.answer[mavlink.MAV_CMD_NAV_LAND] = None
    arm_hook(node, ap, when(P.FLYING, lambda a: node.request_stop(signal.SIGINT), after_ms=100))
    chain(ap, when(P.STOPPING, lambda a: node.request_stop(signal.SIGINT), after_ms=100), node)
    code, why = fly(node)
    assert code == 130 and why.endswith("SIGINT again, not waiting for the answer")


@pytest.mark.parametrize("phase", SIGNAL_ON_GROUND, ids=lambda p: p.value)
def test_a_signal_outside_the_flight_stops_at_once(tmp_path, phase):
    ardupilot, how = HOLD[phase]
    node, ap = make(tmp_path, ardupilot=ardupilot, command_deadline_s=30.0)
    _hold(node, ap, how)
    chain(ap, when(phase, lambda a: node.request_stop(signal.SIGTERM), after_ms=20), node)
    code, why = fly(node)
    assert node.machine.history[-1] == (phase, E.SIGNAL, P.INTERRUPTED)
    landing = phase in (P.LANDING, P.SAFETY_LAND)
    assert code == 143 and why == f"SIGTERM: stopped {'while the autopilot lands' if landing else 'before the flight'}"


@pytest.mark.parametrize("on_tick, path", [
    (False, [E.SIGNAL]), (True, [E.HEARTBEAT, E.SIGNAL])], ids=["waiting", "survey"])
def test_a_signal_before_the_flight_leaves_no_flight_files(tmp_path, on_tick, path):
    node, ap = make(tmp_path, log_csv=tmp_path / "log.csv")
    if on_tick:                                       # while it looks at the vehicle
        arm_hook(node, ap, when(P.SURVEY, lambda a: node.request_stop(signal.SIGINT)))
    else:
        node.request_stop(signal.SIGINT)
    code, why = fly(node)
    assert code == 130 and events(node) == path and changing(ap) == []
    assert not (tmp_path / "log.csv").exists()
    assert (node.link.log_started_at is None) == (not on_tick)


def test_waiting_for_a_heartbeat_is_said_at_once_and_every_5_s(tmp_path):
    node, ap = make(tmp_path, heartbeat_timeout_s=12.0, log_csv=tmp_path / "log.csv")
    ap.heartbeats = False
    code, why = fly(node)
    waits = [s for s in node.said if s.startswith("[offboard] waiting for an autopilot HEARTBEAT on udpin:0.0.0.0:14540 …")]
    assert [w.rpartition("…")[2] for w in waits] == ["", " (5 s)", " (10 s)"]
    assert code == 1 and "is the autopilot sending to this address and port" in why
    assert node.link.log_started_at is None and not (tmp_path / "log.csv").exists()


def test_an_unknown_on_stop_is_refused(tmp_path):
    with pytest.raises(ValueError, match="--on-stop 'hover': expected one of land, hold, none"):
        make(tmp_path, on_stop="hover")


def test_a_signal_while_taking_over_an_armed_vehicle_asks_for_its_land(tmp_path):
    """Taken over in the failsafe hold: armed in the air while OFFBOARD is asked for. A signal
    then is a signal in flight: the land is asked for (not an exit that leaves it uncommanded)."""
    node, ap = make(tmp_path)
    _flying(ap, (MAIN_AUTO, SUB_AUTO_LOITER))
    ap.system_status = mavlink.MAV_STATE_CRITICAL
    ap.answer[mavlink.MAV_CMD_DO_SET_MODE] = None              # OFFBOARD not answered: it waits
    arm_hook(node, ap, when(P.MODE_REQUESTED, lambda a: node.request_stop(signal.SIGINT), after_ms=1100))
    code, why = fly(node)
    assert code == 130 and events(node)[-2:] == [E.SIGNAL_ARMED, E.STOPPED], why
    assert why.startswith("SIGINT while armed: asking the autopilot for its land") and why.endswith(": accepted")
    assert ap.commands[-1][0] == mavlink.MAV_CMD_NAV_LAND


def test_a_repeated_signal_does_not_cut_the_stop_command_short(tmp_path):
    """Two signals in one turn (systemd signals the whole group, gvac fly forwards one): the
    second waits until the land has gone out; the land is sent and its answer reported."""
    node, ap = make(tmp_path)

    def twice(a):
        node.request_stop(signal.SIGTERM)
        node.request_stop(signal.SIGTERM)
    arm_hook(node, ap, when(P.FLYING, twice, after_ms=100))
    code, why = fly(node)
    assert code == 143 and mavlink.MAV_CMD_NAV_LAND in [c for c, _ in ap.commands]
    assert events(node)[-2:] == [E.SIGNAL, E.STOPPED]


def test_a_signal_after_an_arm_whose_ack_is_late_asks_for_the_land(tmp_path):
    """The arm took effect (the HEARTBEAT says armed) but its ACK has not come: a signal then
    asks for the --on-stop command, as in flight, rather than leaving an armed vehicle."""
    node, ap = make(tmp_path)
    ap.answer[mavlink.MAV_CMD_COMPONENT_ARM_DISARM] = None

    def armed_without_ack(a):
        a.armed = True
    arm_hook(node, ap, when(P.ARMING, armed_without_ack, after_ms=0))
    chain(ap, when(P.ARMING, lambda a: node.request_stop(signal.SIGINT), after_ms=1500), node)
    code, why = fly(node)
    assert code == 130 and events(node)[-2:] == [E.SIGNAL_ARMED, E.STOPPED], why
    assert ap.commands[-1][0] == mavlink.MAV_CMD_NAV_LAND


@pytest.mark.parametrize("fault, lands", [("stale", True), ("mode", False)])
def test_an_abort_in_the_air_asks_px4_to_land_unless_a_pilot_took_over(tmp_path, fault, lands):
    """Stale telemetry in flight: NAV_LAND ×3, unawaited (not PX4's Position-mode hover for
    ever); a pilot's mode switch: nothing (the pilot flies it)."""
    node, ap = make(tmp_path)

    def break_it(a):
        if fault == "stale":
            a.telemetry = False
        else:
            a.set_mode(MAIN_POSCTL, 0)
            a.heartbeat()                 # announced at once, as the SITL announces a mode change
    arm_hook(node, ap, when(P.FLYING, break_it, after_ms=200))
    code, why = fly(node)
    assert code in (1, 3) and node.machine.phase is P.ABORTED, why
    lands_sent = sum(c == mavlink.MAV_CMD_NAV_LAND for c, _ in ap.commands)
    assert lands_sent == (Px4Sequence.LAND_TRIES if lands else 0)
