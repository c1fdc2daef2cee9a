"""``gvac offboard --setpoints``, without sockets or the wall clock: the one decoder held to
PX4's offboard inputs, the join that makes a setpoint a path continuous through snap, the
stream's staleness and hold, and a node on the fake autopilot (tests/offboard_fake.py) fed
by a fake planner link (real pymavlink frames both ways)."""
import dataclasses
import math
from collections import deque

import numpy as np
import pytest

from flight_common import position_targets as targets
from flight_common.types import FlatReference, VehicleState
from mavlink_bridge.link import codec, mavlink2 as mavlink

from gvac.common.metrics import LOG_COLUMNS, PATH_COLUMNS
from gvac.common.trajectories import Hover
from gvac.offboard.setpoints import SetpointStream
from gvac.offboard.setpoints_path import JoinLimits, SetpointPath
import gvac.common.config as config
from gvac.offboard.node import OffboardNode, OffboardOptions
from tests.offboard_fake import FakeAutopilot, FakeClock, FakeLink, fly, scenario

M = mavlink
PLANNER = codec(42, 1)
NAN3 = (math.nan,) * 3
IGN_P, IGN_V, IGN_A = 0b111, 0b111 << 3, 0b111 << 6
IGN_YAW, IGN_RATE = 1024, 2048
MASKS = {"position": IGN_V | IGN_A, "velocity": IGN_P | IGN_A, "acceleration": IGN_P | IGN_V,
         "position+velocity": IGN_A, "position+velocity+acceleration": 0}


def parsed(msg):
    """``msg`` through its bytes: what a link would hand over."""
    p = mavlink.MAVLink(None)
    return p.parse_buffer(bytes(msg.pack(PLANNER)))[0]


def local(mask, p=(0.0, 0.0, -2.0), v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), yaw=0.0, rate=0.0,
          frame=M.MAV_FRAME_LOCAL_NED, target=0):
    return parsed(PLANNER.set_position_target_local_ned_encode(0, target, 1, frame, mask, *p, *v, *a, yaw, rate))


# ---------------------------------------------------------------- the decoder, PX4's inputs
@pytest.mark.parametrize("name", list(MASKS))
def test_each_input_of_px4s_offboard_page_is_taken_with_and_without_yaw(name):
    for extra in (0, IGN_YAW, IGN_RATE, IGN_YAW | IGN_RATE):
        msg = local(MASKS[name] | extra, p=(1.0, 2.0, -3.0), v=(0.5, -0.5, 0.1), a=(0.2, 0.3, -0.1), yaw=0.7,
                    rate=0.1)
        assert targets.combination(msg) == name
        sp = targets.decode_local_ned(msg, (1.0, 0.0, 0.0, 0.0))
        assert all(math.isfinite(c) for c in sp.p_ned_m) == ("position" in name)
        assert all(math.isfinite(c) for c in sp.a_ned_mps2) == name.endswith("acceleration")
        assert math.isfinite(sp.yaw_rad) == (not extra & IGN_YAW)
        assert math.isfinite(sp.yaw_rate_radps) == (not extra & IGN_RATE)


@pytest.mark.parametrize("mask, frame, why", [
    (IGN_A | 0b001, M.MAV_FRAME_LOCAL_NED, "some axes only"),            # x ignored, y and z not
    (IGN_P, M.MAV_FRAME_LOCAL_NED, r"velocity\+acceleration is not one of"),
    (IGN_P | IGN_V | IGN_A, M.MAV_FRAME_LOCAL_NED, "nothing is not one of"),
    (IGN_V | IGN_A, M.MAV_FRAME_BODY_NED, "MAV_FRAME_BODY_NED"),        # a position in the body frame
])
def test_other_combinations_are_refused_naming_the_mask(mask, frame, why):
    with pytest.raises(targets.Refused, match=why) as e:
        targets.combination(local(mask, frame=frame))
    assert f"0x{mask:04x}" in str(e.value) or frame == M.MAV_FRAME_BODY_NED


def test_force_set_other_frames_and_bad_numbers_are_refused_or_invalid():
    q = (1.0, 0.0, 0.0, 0.0)
    with pytest.raises(targets.Refused, match="force not supported"):       # bit 9 with an acceleration
        targets.decode_local_ned(local(IGN_P | IGN_V | targets.FORCE), q)
    with pytest.raises(targets.Refused, match="coordinate frame 7 unsupported"):
        targets.decode_local_ned(local(MASKS["position"], frame=M.MAV_FRAME_LOCAL_OFFSET_NED), q)
    with pytest.raises(targets.Invalid, match="x = nan"):
        targets.decode_local_ned(local(MASKS["position"], p=(math.nan, 0.0, -1.0)), q)
    with pytest.raises(targets.Invalid, match="beyond"):
        targets.decode_local_ned(local(MASKS["velocity"], v=(0.0, 101.0, 0.0)), q)


def test_a_body_velocity_is_turned_by_the_heading():
    """Heading east (yaw 90°): 1 m/s forward and 2 m/s right are 1 m/s east and 2 m/s south."""
    q = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))
    sp = targets.decode_local_ned(local(MASKS["velocity"], v=(1.0, 2.0, 0.5), frame=M.MAV_FRAME_BODY_NED), q)
    assert sp.v_ned_mps == pytest.approx((-2.0, 1.0, 0.5), abs=1e-12)


def test_the_sitl_decodes_with_the_same_decoder():
    from mavlink_bridge.messages import InvalidMessage
    from sitl_plant.autopilot import px4_setpoints
    from sitl_plant.autopilot.intake import RefusedSetpoint
    q = (1.0, 0.0, 0.0, 0.0)
    msg = local(MASKS["position+velocity"], p=(1.0, 2.0, -3.0), v=(0.1, 0.2, 0.3))
    assert px4_setpoints.decode_local_ned(msg, q) == targets.decode_local_ned(msg, q)
    with pytest.raises(RefusedSetpoint):
        px4_setpoints.decode_local_ned(local(0, frame=9), q)
    with pytest.raises(InvalidMessage):
        px4_setpoints.decode_local_ned(local(MASKS["position"], p=(0.0, math.inf, 0.0)), q)


# ---------------------------------------------------------------- the join
def _sp(p=NAN3, v=NAN3, a=NAN3, yaw=math.nan, rate=math.nan):
    return FlatReference(p, v, a, yaw_rad=yaw, yaw_rate_radps=rate)


def _vec(f: FlatReference) -> np.ndarray:
    return np.array([*f.p_ned_m, *f.v_ned_mps, *f.a_ned_mps2, *f.j_ned_mps3, *f.s_ned_mps4,
                     f.yaw_rad, f.yaw_rate_radps, f.yaw_acc_radps2])


def test_a_step_is_joined_continuous_through_snap_within_px4s_limits():
    path = SetpointPath(Hover((0.0, 0.0, -2.0), 0.0, 60.0))
    path.take(1.0, _sp(p=(5.0, -3.0, -4.0), yaw=1.0))
    t0, T = path.joins[-1]
    assert t0 == 1.0 and 2.0 < T < 30.0
    assert _vec(path.at(1.0)) == pytest.approx(_vec(Hover((0.0, 0.0, -2.0), 0.0, 1.0).at(0.0)), abs=1e-12)
    end = path.at(t0 + T)
    assert _vec(end) == pytest.approx([5.0, -3.0, -4.0] + [0.0] * 12 + [1.0, 0.0, 0.0], abs=1e-9)
    ts = np.linspace(t0, t0 + T, 4001)
    f = [path.at(t) for t in ts]
    lim = JoinLimits()
    assert max(math.hypot(*x.v_ned_mps[:2]) for x in f) <= lim.speed_mps + 1e-9
    assert max(abs(x.v_ned_mps[2]) for x in f) <= lim.vertical_speed_mps + 1e-9
    assert max(np.linalg.norm(x.a_ned_mps2) for x in f) <= lim.accel_mps2 + 1e-9
    assert max(np.linalg.norm(x.j_ned_mps3) for x in f) <= lim.jerk_mps3 + 1e-9
    assert max(abs(x.yaw_rate_radps) for x in f) <= lim.yaw_rate_radps + 1e-9
    # each derivative is the derivative of the one before (central differences)
    h = 1e-5
    for t in (t0 + 0.3 * T, t0 + 0.7 * T):
        d = (_vec(path.at(t + h)) - _vec(path.at(t - h))) / (2 * h)
        x = _vec(path.at(t))
        assert d[:12] == pytest.approx(x[3:15], abs=1e-5)
        assert d[15:17] == pytest.approx(x[16:18], abs=1e-5)


def test_a_small_position_step_is_a_join_and_a_fully_set_streamed_point_is_filtered():
    """Only a point that sets position, velocity, acceleration and yaw is a stream's next point
    (no new join: the target swapped, the difference decaying through the five-pole filter);
    a position-only 0.2 m step is joined within PX4's limits, as before the filter."""
    hold = (0.0, 0.0, -2.0)
    path = SetpointPath(Hover(hold, 0.0, 60.0))
    path.take(1.0, _sp(p=hold, yaw=0.0))
    path.take(20.0, _sp(p=(0.2, 0.0, -2.0)))                   # position only
    t0, T = path.joins[-1]
    assert t0 == 20.0 and path.swaps == 0
    f = [path.at(t) for t in np.linspace(t0, t0 + T, 2001)]
    lim = JoinLimits()
    assert max(np.linalg.norm(x.a_ned_mps2) for x in f) <= lim.accel_mps2 + 1e-9
    assert max(np.linalg.norm(x.j_ned_mps3) for x in f) <= lim.jerk_mps3 + 1e-9
    # a stream: p, v, a, yaw all set, 0.1 m from the point flown (within STREAM_TOL)
    t1, joins = t0 + T + 1.0, len(path.joins)
    before = _vec(path.at(t1))
    path.take(t1, _sp(p=(0.3, 0.0, -2.0), v=(0.0, 0.0, 0.0), a=(0.0, 0.0, 0.0), yaw=0.0))
    assert len(path.joins) == joins and path.swaps == 1
    assert _vec(path.at(t1)) == pytest.approx(before, abs=1e-12)          # no step at the swap
    # five poles at −15 rad/s: the 0.1 m left after τ is 0.1·e^(−15τ)·Σ_{k<5}(15τ)^k/k!
    for tau in (0.2, 0.5, 1.0):
        w = 15.0 * tau
        left = 0.1 * math.exp(-w) * sum(w ** k / math.factorial(k) for k in range(5))
        assert 0.3 - path.at(t1 + tau).p_ned_m[0] == pytest.approx(left, rel=1e-9, abs=1e-12)


def test_a_velocity_setpoint_moves_from_where_the_reference_is_and_a_hold_stops_it_there():
    path = SetpointPath(Hover((1.0, 2.0, -2.0), 0.3, 60.0))
    path.take(0.0, _sp(v=(1.0, 0.0, 0.0)))          # 1 m/s north, from (1, 2)
    t0, T = path.joins[-1]
    f = path.at(T + 2.0)                              # past the join: the target, extrapolated
    assert f.v_ned_mps == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)
    ahead = path.at(T + 3.0).p_ned_m[0] - f.p_ned_m[0]
    assert ahead == pytest.approx(1.0, abs=1e-12) and f.yaw_rad == pytest.approx(0.3, abs=1e-12)
    where = path.at(T + 2.0)
    path.hold(T + 2.0)
    t1, T1 = path.joins[-1]
    rest = path.at(t1 + T1)
    # it brakes from 1 m/s without turning back: at rest where a smooth stop over T1 takes it,
    # 1 m/s · T1/2 further on, and north only ever increases on the way
    stop = (where.p_ned_m[0] + 0.5 * T1, where.p_ned_m[1], where.p_ned_m[2])
    assert rest.p_ned_m == pytest.approx(stop, abs=1e-9) and rest.v_ned_mps == pytest.approx((0, 0, 0), abs=1e-9)
    north = [path.at(t).p_ned_m[0] for t in np.linspace(t1, t1 + T1 + 1.0, 300)]
    assert all(b >= a - 1e-12 for a, b in zip(north, north[1:])) and north[-1] == pytest.approx(stop[0], abs=1e-9)
    assert _vec(path.at(t1)) == pytest.approx(_vec(where), abs=1e-12)     # no step at the hold


def test_a_yaw_rate_alone_turns_from_the_references_yaw():
    path = SetpointPath(Hover((0.0, 0.0, -2.0), 0.5, 60.0))
    path.take(0.0, _sp(p=(0.0, 0.0, -2.0), rate=0.2))
    _, T = path.joins[-1]
    f = path.at(T + 1.0)
    assert f.yaw_rate_radps == pytest.approx(0.2, abs=1e-12)
    # turned from where the reference is: the rate's smooth start leaves 0.2·T/2 behind
    assert f.yaw_rad == pytest.approx(0.5 + 0.2 * (T + 1.0 - T / 2), abs=1e-9)


@pytest.mark.parametrize("speed", [1.0, 5.0, 10.0])
def test_a_velocity_setpoint_is_reached_without_overshoot(speed):
    """From a hover, one velocity setpoint: the reference's speed rises to the setpoint's and
    never beyond it (no position to win back: nobody set one)."""
    path = SetpointPath(Hover((1.0, 2.0, -2.0), 0.3, 60.0))
    path.take(0.0, _sp(v=(speed, 0.0, 0.0)))
    _, T = path.joins[-1]
    speeds = [math.hypot(*path.at(t).v_ned_mps[:2]) for t in np.linspace(0.0, T + 1.0, 400)]
    assert max(speeds) <= speed * (1 + 1e-9) and speeds[-1] == pytest.approx(speed, rel=1e-12)


def test_a_streamed_velocity_setpoint_is_one_join_and_is_flown_at_its_speed():
    """2 m/s sent at 20 Hz for 8 s: the same target each time (its position is the join's), so
    one join, and the speed reaches 2 m/s without overshoot."""
    path = SetpointPath(Hover((1.0, 2.0, -2.0), 0.3, 60.0))
    for k in range(160):
        path.take(0.05 * k, _sp(v=(2.0, 0.0, 0.0)))
    speeds = [math.hypot(*path.at(t).v_ned_mps[:2]) for t in np.linspace(0.0, 8.0, 800)]
    assert len(path.joins) == 1 and max(speeds) <= 2.0 * (1 + 1e-9) and speeds[-1] == pytest.approx(2.0, rel=1e-9)


# ---------------------------------------------------------------- the stream
class FakeUpstream:
    """The planner's side of the link: ``queue`` what it sends; what the node sends is parsed into ``got``."""

    def __init__(self):
        self.mav = mavlink.MAVLink(self, srcSystem=255, srcComponent=191)
        self.parser = mavlink.MAVLink(None)
        self.waiting: deque = deque()
        self.got: list = []
        self.closed = False

    def write(self, buf) -> None:
        self.got.extend(self.parser.parse_buffer(bytes(buf)) or [])

    def queue(self, msg) -> None:
        self.waiting.append(msg)

    def recv_all(self) -> list:
        out = list(self.waiting)
        self.waiting.clear()
        return out

    def close(self) -> None:
        self.closed = True


def _state(t, p=(0.0, 0.0, -2.0)):
    return VehicleState(t, p, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_stale_setpoints_hold_and_bad_ones_are_counted_never_flown():
    link, said = FakeUpstream(), []
    s = SetpointStream(link, timeout_s=0.5, say=said.append, vehicle=lambda: (1, 1), clock=lambda: 0.0)
    base = Hover((0.0, 0.0, -2.0), 0.0, 60.0)
    path = s.attach(base)
    for k in range(50):                                 # 1 s with no setpoint: the scenario's hover, no hold
        s.poll(k * 0.02, _state(k * 0.02))
    assert path.target is None and s.counts["stale"] == 0
    link.queue(local(MASKS["position"], p=(2.0, 0.0, -2.0)))
    link.queue(local(IGN_A | 0b001))                                   # some axes only: refused
    link.queue(local(MASKS["position"], p=(math.nan, 0.0, -2.0)))     # invalid
    link.queue(local(MASKS["position"], p=(9.0, 9.0, -9.0), target=7))  # another system's
    link.queue(PLANNER.heartbeat_encode(18, 8, 0, 0, 4))
    s.poll(1.0, _state(1.0))
    assert s.counts == {"received": 4, "accepted": 1, "refused": 1, "invalid": 1, "other_kind": 0,
                        "other_target": 1, "malformed": 0, "stale": 0, "send_failed": 0}
    assert path.joins == [(1.0, pytest.approx(path.T))] and path.target[0, :3].tolist() == [2.0, 0.0, -2.0]
    for k in range(1, 26):                              # 0.5 s more: not yet stale (older than, not as old as)
        s.poll(1.0 + k * 0.02, _state(1.0 + k * 0.02))
    assert s.counts["stale"] == 0
    s.poll(1.52, _state(1.52))
    assert s.counts["stale"] == 1 and any("holding the position" in x for x in said)
    where = path.joins[-1]
    assert where[0] == 1.52 and path.target[1].tolist() == [0.0] * 4      # at rest
    held = path.target[0, :3].copy()
    for k in range(1, 200):                             # still no setpoint: one hold, not one a sample
        s.poll(1.52 + k * 0.02, _state(1.52 + k * 0.02))
    assert s.counts["stale"] == 1 and path.at(10.0).p_ned_m == pytest.approx(tuple(held), abs=1e-9)
    assert sum("setpoint dropped" in x for x in said) == 3
    relayed = [m for m in link.got if m.get_type() == "LOCAL_POSITION_NED"]
    assert len(relayed) == pytest.approx(5.5 * 20, abs=2) and relayed[-1].z == pytest.approx(-2.0)


def test_a_node_flies_the_planners_setpoints_and_reports_them(tmp_path):
    """On the fake autopilot: a position setpoint, a refused one, then silence; metrics.json's
    "setpoints" counts them, and the law's reference moved to the setpoint."""
    link, clock, said = FakeUpstream(), FakeClock(), []
    ap = FakeAutopilot(clock)
    scen = dataclasses.replace(scenario(), duration_s=1.2)
    node = OffboardNode(config.load("vehicle", "default"), config.load("controller", "tuned"), scen,
                        OffboardOptions(state_dir=tmp_path), 250.0, log=said.append, link=FakeLink(ap),
                        clock=clock, upstream_link=link)

    first = []

    def planner(a, ms):                                 # 0.4 s of setpoints at 50 Hz once the law flies
        if node.t_start is not None:
            first.append(ms)
            if ms % 20 == 0 and ms - first[0] < 400:
                link.queue(local(MASKS["position"], p=(0.3, 0.0, -1.0), target=1))
                link.queue(local(IGN_P))                     # velocity+acceleration: refused
    ap.on_tick = planner
    code, res = fly(node)
    assert code == 0, said
    sp = res.metrics["setpoints"]
    assert sp["accepted"] > 0 and sp["refused"] == sp["accepted"] and sp["stale"] == 1
    assert sp["accepted_by_input"] == {"position": sp["accepted"]} and sp["accepted"] == pytest.approx(20, abs=1)
    north = res.log[:, LOG_COLUMNS.index(PATH_COLUMNS[0])]          # the path's reference, north
    assert north[0] == 0.0 and 0.0 < north.max() < 0.3 and np.all(np.diff(north) >= -1e-12)
    assert link.closed


def test_a_bad_timeout_and_setpoints_with_a_mission_are_refused_before_any_socket(tmp_path):
    from sitl_helpers import gvac
    r = gvac("offboard", "--setpoints", "udpin:127.0.0.1:0", "--setpoints-timeout", "0", "--out", str(tmp_path))
    assert r.returncode == 2 and "--setpoints-timeout: must be > 0 s, got 0.0" in r.stderr
    ap = FakeAutopilot(FakeClock())
    for opts, why in ((OffboardOptions(setpoints="udpin:127.0.0.1:0", mission=True), "--setpoints with --mission"),
                      (OffboardOptions(setpoints="udpin:127.0.0.1:0", setpoints_timeout_s=math.nan),
                       "--setpoints-timeout nan")):
        with pytest.raises(ValueError, match=why):
            OffboardNode(config.load("vehicle", "default"), config.load("controller", "tuned"), scenario(), opts,
                         250.0, log=lambda s: None, link=FakeLink(ap), clock=FakeClock())


def test_joined_in_the_air_the_vehicle_holds_where_it_is_until_the_first_setpoint():
    """A take-over (or ArduPilot's hand-over) with the article's hover: held where the law
    found the vehicle, not flown back to the hover over the origin; from the ground, the hover."""
    from flight_common import frames
    from gvac.law.params import vehicle_model
    from gvac.offboard.references import FlightReference
    q = frames.euler_to_quat(0.0, 0.0, 0.3)
    here = VehicleState(0.0, (5.0, 3.0, -4.0), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0))
    ref = FlightReference(scenario(), config.load("controller", "tuned"),
                          vehicle_model(config.load("vehicle", "default")),
                          upstream=SetpointStream(FakeUpstream(), clock=lambda: 0.0))
    ref.start(here, 3.0)
    f = ref.flown.at(1.0)
    assert f.p_ned_m == pytest.approx((5.0, 3.0, -4.0), abs=1e-12) and f.yaw_rad == pytest.approx(0.3, abs=1e-12)
    ref.start(None, 3.0)
    assert ref.flown.at(1.0).p_ned_m == (0.0, 0.0, -scenario().reference.altitude_m)
