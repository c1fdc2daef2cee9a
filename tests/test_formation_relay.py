"""The formation relay without sockets: the leader's GLOBAL_POSITION_INT (as the wire carries
it) into each follower's setpoint in its own local frame, against analytic values within the
messages' resolution; nothing forwarded when the leader does not fly its path or is silent;
and the loop with injected links and clock. One test over real loopback UDP sockets."""
from __future__ import annotations

import math

import pytest

from flight_common import frames
from mavlink_bridge.link import codec, mavlink2 as mavlink

from gvac.common.formation import Follower
from gvac.offboard.formation_link import RelayLinks, run_relay
from gvac.offboard.formation_relay import LEADER_HZ, LeaderTrack, Relay, encode_setpoint, slope

HOME0 = (47.397742, 8.545594, 488.0)
HOME1 = frames.ned_to_global((0.0, 2.0, 0.0), HOME0)          # follower 2 m east, as instance 1
OFFBOARD = (mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6 << 16)


def wire(sysid, name, *args):
    """A message as it arrives: encoded by system ``sysid`` and parsed back."""
    tx, rx = codec(sysid, 1), codec(254, 1)
    return rx.parse_buffer(getattr(tx, name + "_encode")(*args).pack(tx))[0]


def leader_gpi(t_s, p_ned, v_ned, yaw_rad, home=HOME0):
    lat, lon, alt = frames.ned_to_global(p_ned, home)
    return wire(1, "global_position_int", int(round(t_s * 1000)), int(round(lat * 1e7)), int(round(lon * 1e7)),
                int(round(alt * 1000)), int(-p_ned[2] * 1000), *(int(round(v * 100)) for v in v_ned),
                int(round(math.degrees(yaw_rad) % 360 * 100)))


def heartbeat(sysid, base_mode, custom_mode):
    return wire(sysid, "heartbeat", mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base_mode, custom_mode, 4)


def home_position(sysid, home):
    return wire(sysid, "home_position", int(round(home[0] * 1e7)), int(round(home[1] * 1e7)), int(round(home[2] * 1000)),
                0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0)


def flying_relay(followers):
    r = Relay(1, followers, say=lambda *a: None)
    for sysid in followers:
        r.take(home_position(sysid, HOME1 if sysid == 2 else frames.ned_to_global((0.0, 2.0 * (sysid - 1), 0.0), HOME0)))
    r.take(heartbeat(1, *OFFBOARD))
    return r


def test_a_leader_frame_offset_lands_in_the_followers_frame_within_the_resolution():
    yaw, p, v = 0.7, (3.0, -1.0, -2.0), (1.0, 0.5, -0.2)
    r = flying_relay({2: Follower((-1.5, 1.5, 0.0), "leader")})
    (sp,) = r.take(leader_gpi(5.0, p, v, yaw))
    c, s = math.cos(yaw), math.sin(yaw)
    want = (p[0] + c * -1.5 - s * 1.5, p[1] - 2.0 + s * -1.5 + c * 1.5, p[2])   # follower's home 2 m east
    # 1e-7 deg: 1.11 cm north, 0.75 cm east at 47.4 deg (each rounded: half of it), altitude 1 mm;
    # the heading's 0.01 deg turns the 2.1 m offset by at most 0.5 * 1.75e-4 rad * 2.12 m
    for got, w, res in zip(sp.p_ned_m, want, (0.0056 + 1.9e-4, 0.0038 + 1.9e-4, 0.0005)):
        assert abs(got - w) <= res, (sp.p_ned_m, want)
    assert sp.v_ned_mps == pytest.approx(v, abs=1e-12)          # ψ̇ = 0 from one sample
    assert sp.yaw_rad == pytest.approx(yaw, abs=0.5 * math.radians(0.01))
    assert sp.target_system == 2 and sp.time_boot_ms == 5000


def test_a_world_offset_is_not_turned_and_acceleration_and_yaw_rate_are_differenced():
    r = flying_relay({2: Follower((0.0, 3.0, -0.5), "world"), 3: Follower((2.0, 0.0, 0.0), "leader")})
    w, a = 0.5, 2.5                      # yaw rate [rad/s]; north acceleration [m/s²]
    for k in range(20):                  # 50 Hz, velocity in whole cm/s: 1 m/s + 5 cm/s per sample
        t = 1.0 + k / LEADER_HZ
        sps = r.take(leader_gpi(t, (0.0, 0.0, -2.0), (1.0 + a * (k / LEADER_HZ), 0.0, 0.0), w * (t - 1.0)))
    world, lead = sps
    assert world.a_ned_mps2 == pytest.approx((a, 0.0, 0.0), abs=1e-9)       # exact: the steps are whole cm/s
    assert world.yaw_rate_radps == pytest.approx(w, abs=2e-3)               # 0.01° steps over 0.2 s
    assert world.p_ned_m[1] == pytest.approx(3.0 - 2.0, abs=0.004)          # not turned by the 0.19 rad yaw
    yaw = world.yaw_rad
    ro = (2.0 * math.cos(yaw), 2.0 * math.sin(yaw))
    # ω × offset and −ω²·offset on top of the leader's (v, a), for the leader-frame follower
    assert lead.v_ned_mps[0] - world.v_ned_mps[0] == pytest.approx(-lead.yaw_rate_radps * ro[1], abs=1e-12)
    assert lead.v_ned_mps[1] - world.v_ned_mps[1] == pytest.approx(lead.yaw_rate_radps * ro[0], abs=1e-12)
    assert lead.a_ned_mps2[0] - a == pytest.approx(-lead.yaw_rate_radps ** 2 * ro[0], abs=1e-9)


def test_the_accel_filter_noise_and_lag_on_a_quantized_ramp():
    """A velocity ramp of 1 m/s² quantized to cm/s: the window's slope within the σ of the docstring."""
    tr, errs = LeaderTrack(), []
    for k in range(200):
        t = k / LEADER_HZ
        tr.take(leader_gpi(t, (0, 0, -2), (round(0.3 + 1.0 * t + 0.0037 * k % 0.01, 2), 0, 0), 0.0))
        if k > 10:
            errs.append(tr.accel()[0] - 1.0)
    rms = math.sqrt(sum(e * e for e in errs) / len(errs))
    assert rms < 3 * 0.014, rms               # 1 cm/s steps: σ ≈ 1.4 cm/s² over 0.2 s at 50 Hz
    assert slope([(0.0, 1.0), (1.0, 3.0), (2.0, 5.0)]) == 2.0 and slope([(0.0, 1.0)]) == 0.0


@pytest.mark.parametrize("base_mode, custom, rel_alt_m, why", [
    (0, 6 << 16, 2.0, "disarmed"),
    (OFFBOARD[0], (4 << 16) | (3 << 24), 2.0, "AUTO.LOITER: the failsafe hold of a leader whose controller died"),
    (OFFBOARD[0], (4 << 16) | (6 << 24), 2.0, "AUTO.LAND"),
    (*OFFBOARD, 0.4, "below 0.5 m: on the ground"),
])
def test_nothing_is_forwarded_while_the_leader_does_not_fly_its_path(base_mode, custom, rel_alt_m, why):
    said = []
    r = Relay(1, {2: Follower((0.0, 2.0, 0.0), "leader")}, say=said.append)
    r.take(home_position(2, HOME1))
    r.take(heartbeat(1, *OFFBOARD))
    assert len(r.take(leader_gpi(1.0, (0, 0, -2.0), (0, 0, 0), 0.0))) == 1
    r.take(heartbeat(1, base_mode, custom))
    assert r.take(leader_gpi(1.02, (0, 0, -rel_alt_m), (0, 0, 0), 0.0)) == [], why
    assert "nothing forwarded" in said[-1] and r.counts["withheld_not_flying"] == 1


def test_a_follower_without_its_home_gets_nothing_and_strangers_are_counted():
    r = Relay(1, {2: Follower((0.0, 2.0, 0.0), "leader"), 3: Follower((0.0, 4.0, 0.0), "leader")}, say=lambda *a: None)
    r.take(home_position(3, HOME1))
    r.take(heartbeat(1, *OFFBOARD))
    r.take(heartbeat(9, *OFFBOARD))
    r.take(home_position(9, HOME0))          # not a follower: not a home of anyone
    sps = r.take(leader_gpi(1.0, (0, 0, -2.0), (0, 0, 0), 0.0))
    assert [s.target_system for s in sps] == [3] and r.counts["withheld_no_home"] == 1 and r.counts["other"] == 2


def test_the_wire_setpoint_decodes_to_what_was_meant():
    from flight_common import position_targets as targets
    r = flying_relay({2: Follower((-1.0, 0.0, 0.0), "leader")})
    (sp,) = r.take(leader_gpi(2.0, (1.0, 1.0, -2.0), (0.5, 0.0, 0.0), 0.3))
    tx = codec(250, 190)
    msg = codec(2, 1).parse_buffer(encode_setpoint(tx, sp).pack(tx))[0]
    assert targets.combination(msg) == "position+velocity+acceleration"
    got = targets.decode_local_ned(msg, (1.0, 0.0, 0.0, 0.0))
    assert got.p_ned_m == pytest.approx(sp.p_ned_m, abs=1e-6) and got.yaw_rad == pytest.approx(sp.yaw_rad, abs=1e-6)


class FakeLinks:
    def __init__(self, batches):
        self.batches, self.sent, self.commands, self.beats = list(batches), [], [], 0

    def receive(self, timeout_s):
        return self.batches.pop(0) if self.batches else []

    def send_setpoint(self, sp):
        self.sent.append(sp)

    def send_command(self, sysid, command, params):
        self.commands.append((sysid, command, params))

    def send_heartbeats(self):
        self.beats += 1


class Steps:
    """A stop event that is set after ``n`` passes, and a clock that advances 0.25 s a pass."""
    def __init__(self, n):
        self.n, self.t = n, 0.0

    def is_set(self):
        self.n -= 1
        return self.n < 0

    def clock(self):
        self.t += 0.25
        return self.t


def test_the_loop_forwards_asks_the_rate_until_acked_and_sends_nothing_when_the_leader_is_silent():
    r = Relay(1, {2: Follower((0.0, 2.0, 0.0), "leader")}, say=lambda *a: None)
    batches = [[home_position(2, HOME1), heartbeat(1, *OFFBOARD)],
               [leader_gpi(1.0, (0, 0, -2.0), (0, 0, 0), 0.0)], [leader_gpi(1.02, (0, 0, -2.0), (0, 0, 0), 0.0)],
               [wire(1, "command_ack", mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 0, 0)]]
    links, st = FakeLinks(batches + [[]] * 12), Steps(16)     # then 12 passes (3 s) of silence
    run_relay(r, links, st, clock=st.clock)
    assert len(links.sent) == 2                               # two leader messages, two setpoints; none after
    asks = [c for c in links.commands if c[1] == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL]
    assert asks and all(c[0] == 1 and c[2][0] == 33 and c[2][1] == 1e6 / LEADER_HZ for c in asks)
    assert len(asks) == 1 and links.beats == 4                # 4 s: one a second; asked before the ack only


def test_real_sockets_carry_a_setpoint_to_the_follower_port():
    import socket
    follower = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    follower.bind(("127.0.0.1", 0))
    follower.settimeout(2.0)
    links = RelayLinks({2: follower.getsockname()})
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        r = Relay(1, {2: Follower((0.0, 2.0, 0.0), "world")}, say=lambda *a: None)
        tx = codec(1, 1)
        for m in (home_position(2, HOME1), heartbeat(1, *OFFBOARD), leader_gpi(1.0, (0, 0, -2.0), (0, 0, 0), 0.0)):
            src = m.get_srcSystem()
            vehicle.sendto(codec(src, 1).parse_buffer(m.get_msgbuf())[0].get_msgbuf(), ("127.0.0.1", links.port))
        got = []
        for _ in range(20):
            for m in links.receive(0.1):
                for sp in r.take(m):
                    links.send_setpoint(sp)
                got.append(m.get_type())
            if "GLOBAL_POSITION_INT" in got:
                break
        data = follower.recv(1024)
        msg = codec(2, 1).parse_buffer(data)[0]
        assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and msg.target_system == 2
        assert (msg.x, msg.y, msg.z) == pytest.approx((0.0, 0.0, -2.0), abs=0.006)     # leader + (0, 2) − 2 m east
        links.send_heartbeats()
        assert 1 in links.addr and links.counts["datagrams"] == 3
        del tx
    finally:
        links.close()
        follower.close()
        vehicle.close()


def test_a_leader_beyond_its_paths_envelope_is_not_forwarded():
    from gvac.common import config
    from gvac.common.scenario import trajectory_of
    from gvac.offboard.formation_relay import envelope_of
    env = envelope_of(trajectory_of(config.load("scenario", "figure8")))
    assert env[0] == pytest.approx(1.2 * 2.0 + 0.5, abs=1e-4)          # the figure eight's 2 m/s peak
    assert env[2] == pytest.approx(0.6, abs=1e-9) and env[3] == pytest.approx(1.5, abs=1e-9)   # flat: no vertical
    assert envelope_of(None) is None
    said = []
    r = Relay(1, {2: Follower((0.0, 2.0, 0.0), "leader")}, say=said.append, envelope=(4.0, 4.0, 0.6, 1.5))
    r.take(home_position(2, HOME1))
    r.take(heartbeat(1, *OFFBOARD))
    sent = [len(r.take(leader_gpi(1.0 + k / 50, (0, 0, -2.0), (1.0 + 0.1 * k, 0, 0), 0.0))) for k in range(20)]
    # 5 m/s² (0.1 m/s per 20 ms): beyond 4 once the 0.2 s slope sees it (its second sample on)
    assert sent[0] == 1 and sum(sent[1:]) == 0 and "beyond its path's speed or acceleration" in said[-1]


def test_once_the_leader_stops_being_a_path_it_is_not_followed_again_in_that_flight():
    """Forwarding that ended (here: the leader left OFFBOARD) is latched off: back in OFFBOARD
    the leader is not followed again, so a follower that holds is never sent a new first join."""
    r = flying_relay({2: Follower((0.0, 3.0, 0.0), "world")})
    assert len(r.take(leader_gpi(5.0, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0))) == 1
    r.take(heartbeat(1, mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4 << 16))
    assert r.take(leader_gpi(5.02, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0)) == []
    r.take(heartbeat(1, *OFFBOARD))
    assert r.take(leader_gpi(5.04, (0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.0)) == [] and r.withdrawn
    assert r.counts["withheld_not_flying"] == 2


def test_no_target_below_the_floor_above_the_followers_home():
    """A follower 1.5 m below a leader at 1.2 m would be sent 0.3 m under the ground's 0.0: the
    target is put at FLOOR_M (0.5 m) above its home and its descent taken out; above the floor
    the target is untouched."""
    from gvac.offboard.formation_relay import FLOOR_M
    r = flying_relay({2: Follower((0.0, 3.0, 1.5), "world")})
    (sp,) = r.take(leader_gpi(5.0, (0.0, 0.0, -1.2), (0.0, 0.0, 0.3), 0.0))
    assert sp.p_ned_m[2] == -FLOOR_M and sp.v_ned_mps[2] == 0.0
    (sp,) = r.take(leader_gpi(5.02, (0.0, 0.0, -2.4), (0.0, 0.0, 0.0), 0.0))
    assert sp.p_ned_m[2] == pytest.approx(-2.4 + 1.5, abs=0.002) and sp.p_ned_m[2] < -FLOOR_M


def test_a_duplicated_leader_sample_is_counted_and_changes_nothing():
    """A datagram twice (an impaired link duplicates): the second is no reboot, keeps the
    acceleration window and forwards nothing."""
    r = flying_relay({2: Follower((0.0, 3.0, 0.0), "world")})
    for k in range(10):
        sps = r.take(leader_gpi(1.0 + k / LEADER_HZ, (0.0, 0.0, -2.0), (1.0 + 0.05 * k, 0.0, 0.0), 0.0))
    again = r.take(leader_gpi(1.0 + 9 / LEADER_HZ, (0.0, 0.0, -2.0), (1.45, 0.0, 0.0), 0.0))
    assert again == [] and r.counts["leader_repeats"] == 1 and len(r.track.hist) == 10
    (sp,) = r.take(leader_gpi(1.0 + 10 / LEADER_HZ, (0.0, 0.0, -2.0), (1.5, 0.0, 0.0), 0.0))
    assert sp.a_ned_mps2[0] == pytest.approx(2.5, abs=1e-9)          # 5 cm/s per 20 ms, the window kept
