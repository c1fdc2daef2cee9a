"""The offboard process flies one vehicle: the source lock (``gvac.offboard.sources``), on the
fake link (``tests/offboard_fake.py``: each frame carries its sender's address), without
sockets or the wall clock."""
from __future__ import annotations

import numpy as np
import pytest

from mavlink_bridge.link import mavlink2 as mavlink
from mavlink_bridge.messages import MAIN_AUTO, SUB_AUTO_LOITER

from gvac.offboard.machine import Event, Phase
from gvac.offboard.sources import EXIT_SECOND_SOURCE, SOLE_LISTEN_S, Source, SourceLock
from offboard_fake import AUTOPILOT_ADDR, DURATION_S, OtherSource, arm_hook, events, fly, make, when

E, P = Event, Phase
PX4_START = [E.HEARTBEAT, E.START, E.STREAMS_SET, E.PRESTREAMED, E.MODE_SET, E.ARMED]
PX4_FLIGHT = PX4_START + [E.SCENARIO_DONE, E.LAND_ACCEPTED, E.DISARMED]
TWIN_ADDR = ("127.0.0.1", 14581)
VEHICLE = f"system 1 at {AUTOPILOT_ADDR[0]}:{AUTOPILOT_ADDR[1]}"
TWIN = f"system 1 at {TWIN_ADDR[0]}:{TWIN_ADDR[1]}"


def changing(ap):
    """The commands sent that change the vehicle (AUTOPILOT_VERSION's REQUEST_MESSAGE does not)."""
    return [c for c, _ in ap.commands if c != mavlink.MAV_CMD_REQUEST_MESSAGE]


def other_lines(node):
    return [t for t in node.said if "another source on the link" in t]


def unread_from(node, addr) -> int:
    """Frames from ``addr`` still on their way when the node closed (sent, never read)."""
    link = node.link
    return sum(a == addr for a, _ in link.ap.out) + sum(getattr(m, "_rx_addr", None) == addr for m in link._msgs)


# ---------------------------------------------------------------- before the arming: refused
def test_two_sources_claiming_system_1_before_arming_are_refused_and_both_named(tmp_path):
    node, ap = make(tmp_path)
    ap.others = [OtherSource(1, TWIN_ADDR, from_ms=4)]     # a second SITL left running, heard next
    code, why = fly(node)
    assert code == EXIT_SECOND_SOURCE == 6
    assert events(node) == [E.HEARTBEAT, E.SECOND_SOURCE]
    assert f"two sources claim system 1 on udpin:0.0.0.0:14540: {VEHICLE} (heard first) and {TWIN}" in why
    assert changing(ap) == [] and ap.setpoints == [] and not ap.armed     # nothing armed, nothing set
    assert other_lines(node) == [f"[offboard] another source on the link: {TWIN} (HEARTBEAT) claims the "
                                 f"system id of the vehicle flown ({VEHICLE}): counted, never used"]


@pytest.mark.parametrize("phase, hold", [
    (P.STREAMS, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL), (P.PRESTREAM, None),
    (P.MODE_REQUESTED, mavlink.MAV_CMD_DO_SET_MODE), (P.ARMING, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)])
def test_a_second_source_in_any_phase_before_the_arming_is_refused(tmp_path, phase, hold):
    """``hold``: the command the autopilot leaves unanswered, so that the phase lasts."""
    node, ap = make(tmp_path)
    if hold is not None:
        ap.answer[hold] = None
    arm_hook(node, ap, when(phase, lambda a: a.others.append(OtherSource(1, TWIN_ADDR))))
    code, why = fly(node)
    assert code == 6 and node.machine.history[-1] == (phase, E.SECOND_SOURCE, P.ABORTED), why
    assert TWIN in why and VEHICLE in why
    assert not ap.armed and mavlink.MAV_CMD_NAV_LAND not in [c for c, _ in ap.commands]


def test_nothing_is_asked_before_the_lock_was_held_alone_for_a_heartbeat_period(tmp_path):
    """A rival that sends only its 1 Hz HEARTBEAT, first 1.2 s after the lock: refused in the
    survey (SOLE_LISTEN_S = 1.5 s), where the survey alone (everything known by 0.1 s) had
    gone on to the streams."""
    node, ap = make(tmp_path)
    ap.others = [OtherSource(1, TWIN_ADDR, from_ms=1200, telemetry=False)]     # HEARTBEAT only
    code, why = fly(node)
    assert code == 6 and events(node) == [E.HEARTBEAT, E.SECOND_SOURCE] and TWIN in why
    assert changing(ap) == []
    node2, ap2 = make(tmp_path)                       # alone: the first stream asked right after
    assert fly(node2)[0] == 0
    t_first = ap2.command_times[[c for c, _ in ap2.commands].index(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)]
    assert SOLE_LISTEN_S <= t_first < SOLE_LISTEN_S + 0.1            # the lock came at clock 0


def test_ardupilot_is_refused_too(tmp_path):
    node, ap = make(tmp_path, ardupilot=True)
    ap.others = [OtherSource(1, TWIN_ADDR, from_ms=1200, telemetry=False)]
    code, why = fly(node)
    assert code == 6 and events(node) == [E.HEARTBEAT, E.SECOND_SOURCE] and TWIN in why
    assert changing(ap) == [] and ap.params["GUID_OPTIONS"] == 0.0     # nothing set, nothing armed


# ---------------------------------------------------------------- after the arming: ignored
def _twin_flight(tmp_path, twin: OtherSource | None):
    node, ap = make(tmp_path)
    if twin is not None:
        arm_hook(node, ap, when(P.FLYING, lambda a: a.others.append(twin)))
    code, res = fly(node)
    return node, ap, code, res


def test_a_second_source_after_the_arming_is_counted_and_ignored_and_the_flight_goes_on(tmp_path):
    """Its ATTITUDE_QUATERNION says 45° of roll at every tick: the law's log is the log of the
    same flight without it, to the bit."""
    twin = OtherSource(1, TWIN_ADDR)
    node, ap, code, res = _twin_flight(tmp_path, twin)
    assert code == 0 and events(node) == PX4_FLIGHT, node.said
    _, _, code0, alone = _twin_flight(tmp_path, None)
    assert code0 == 0 and np.array_equal(res.log, alone.log, equal_nan=True)   # path columns NaN
    assert res.log.shape[0] == round(DURATION_S * 250)
    assert res.metrics["other_sources"] == {TWIN: twin.sent - unread_from(node, TWIN_ADDR)}
    assert res.metrics["rx"]["wrong_source"] == res.metrics["other_sources"][TWIN]    # the fake has one component
    assert twin.sent > DURATION_S * 250                      # one attitude per tick, and heartbeats
    assert len(other_lines(node)) == 1 and TWIN in other_lines(node)[0]


def test_a_vehicle_taken_over_in_the_air_is_not_left_for_a_second_source(tmp_path):
    """A vehicle in the failsafe's hold, taken over (it is armed: nothing is armed by us); a
    twin shows up in the pre-stream: counted and named, and the take-over flies on."""
    node, ap = make(tmp_path)
    ap.armed, ap.landed_state, ap.applied_thrust = True, mavlink.MAV_LANDED_STATE_IN_AIR, 0.55
    ap.p[2] = -1.0
    ap.set_mode(MAIN_AUTO, SUB_AUTO_LOITER)
    ap.system_status = mavlink.MAV_STATE_CRITICAL
    arm_hook(node, ap, when(P.PRESTREAM, lambda a: a.others.append(OtherSource(1, TWIN_ADDR))))
    code, res = fly(node)
    assert code == 0, node.said
    assert events(node)[:5] == [E.HEARTBEAT, E.TAKEOVER, E.STREAMS_SET, E.PRESTREAMED, E.MODE_SET_ARMED]
    assert res.metrics["other_sources"][TWIN] > 0 and len(other_lines(node)) == 1


def test_a_second_sources_heartbeats_do_not_keep_the_link_alive(tmp_path):
    """The autopilot's HEARTBEATs stop in flight (its telemetry flows on, so the link is judged
    lost after 3 × 0.08 s, within the 0.4 s flight); the twin's go on every 50 ms: the link is
    lost all the same (exit 3). The same heartbeats from the vehicle's own address keep it."""
    for addr, expect in ((TWIN_ADDR, 3), (AUTOPILOT_ADDR, 0)):
        node, ap = make(tmp_path, heartbeat_lost_s=0.08)
        ap.hb_period_ms = 50

        def stop_heartbeats(a, addr=addr):     # the autopilot's own HEARTBEAT, sent by another
            a.heartbeats = False
            a.others.append(OtherSource(1, addr, hb_period_ms=50, telemetry=False, mirror=a))
        arm_hook(node, ap, when(P.FLYING, stop_heartbeats, after_ms=100))
        code, why = fly(node)
        assert code == expect, (addr, why)
        if expect:
            assert events(node)[-1] is E.LINK_LOST and "no HEARTBEAT" in why


def test_a_second_sources_ack_is_not_an_ack(tmp_path):
    """The autopilot never answers NAV_LAND; the twin ACKs it ACCEPTED at every tick: the land
    fails at its deadline (exit 1). The same ACK from the vehicle's address is taken."""
    for addr, expect in ((TWIN_ADDR, 1), (AUTOPILOT_ADDR, 0)):
        node, ap = make(tmp_path, command_deadline_s=1.0, land_timeout_s=0.5)
        ap.answer[mavlink.MAV_CMD_NAV_LAND] = None
        arm_hook(node, ap, when(P.LAND_REQUESTED, lambda a, addr=addr: a.others.append(
            OtherSource(1, addr, acks=[mavlink.MAV_CMD_NAV_LAND], telemetry=False, hb_period_ms=10**9))))
        code, why = fly(node)
        if expect:
            assert code == 1 and "land: no COMMAND_ACK within 1 s" in why, why
        else:     # taken as the autopilot's: LANDING, where the fake, which never landed, does not disarm
            assert E.LAND_ACCEPTED in events(node), why


# ---------------------------------------------------------------- --sysid
def test_sysid_2_picks_system_2_among_1_and_2(tmp_path):
    node, ap = make(tmp_path, system=2, sysid=2)
    one = OtherSource(1, TWIN_ADDR)           # heard first at every tick, and never answers
    ap.others = [one]
    code, res = fly(node)
    assert code == 0 and events(node) == PX4_FLIGHT, node.said
    assert node.target == (2, 1) and res.log.shape[0] == round(DURATION_S * 250)
    assert other_lines(node) == [f"[offboard] another source on the link: {TWIN} (HEARTBEAT) not system 2 "
                                 "(--sysid): ignored"]
    assert res.metrics["other_sources"] == {TWIN: one.sent - unread_from(node, TWIN_ADDR)}
    assert "waiting for an autopilot HEARTBEAT of system 2 on" in node.said[0]


def test_without_sysid_the_first_autopilot_heard_is_the_one_locked(tmp_path):
    """The same link without --sysid: system 1, heard first, is locked (it answers nothing)."""
    node, ap = make(tmp_path, system=2, command_deadline_s=0.5)
    ap.others = [OtherSource(1, TWIN_ADDR)]
    code, why = fly(node)
    assert node.target == (1, 1) and code != 0, why
    assert ap.commands == []                  # system 2 was never addressed


def test_a_sysid_outside_1_to_255_is_refused(tmp_path):
    for bad in (0, 256):
        with pytest.raises(ValueError, match=f"--sysid {bad}: a MAVLink system id is 1–255"):
            make(tmp_path, sysid=bad)


# ---------------------------------------------------------------- the lock itself
class _Msg:
    def __init__(self, system, addr, kind="HEARTBEAT"):
        self.system, self._rx_addr, self.kind = system, addr, kind

    def get_srcSystem(self):
        return self.system

    def get_type(self):
        return self.kind


def test_the_lock_tells_sources_by_address_and_system_id():
    said = []
    lock = SourceLock(None, said.append)
    a, b = ("10.0.0.2", 14580), ("10.0.0.3", 14580)
    assert lock.admit(_Msg(7, a))                     # before the lock: anything
    lock.lock(_Msg(7, a))
    assert lock.admit(_Msg(7, a, "ATTITUDE_QUATERNION"))
    assert not lock.admit(_Msg(8, a)) and lock.rival is None      # another system at the same address
    assert not lock.admit(_Msg(7, b)) and lock.rival == Source(b, 7)
    assert not lock.admit(_Msg(7, b)) and not lock.admit(_Msg(7, b, "COMMAND_ACK"))
    assert lock.counts == {"system 8 at 10.0.0.2:14580": 1, "system 7 at 10.0.0.3:14580": 3}
    assert len(said) == 2
    tcp = SourceLock(None, said.append)               # TCP and serial: no address, the id alone
    tcp.lock(_Msg(1, None))
    assert tcp.admit(_Msg(1, None)) and not tcp.admit(_Msg(2, None)) and tcp.rival is None
    assert list(tcp.counts) == ["system 2 at the link"]
