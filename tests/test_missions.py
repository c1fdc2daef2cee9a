"""The mission protocol (sitl_plant.autopilot.missions) without a socket: real pymavlink
frames both ways, a client that can lose what it is sent, and the time given by the test."""
import pytest
from pymavlink.dialects.v20 import common as mavlink

from sitl_plant.autopilot.missions import ARDUPILOT_RULES, PX4_RULES, RETRY_S, TIMEOUT_S, MissionProtocol

M = mavlink
HOME = (473977420, 85455940, 488000)      # PX4 SITL's home: 47.397742° N, 8.545594° E, 488 m
REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


class Wire:
    """Both ends' encoders; what the vehicle sends is packed and parsed again (real frames)."""

    def __init__(self):
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.client = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.out = []
        self.drop = 0                       # drop the next n messages the vehicle sends

    def send(self, msg):
        frame = msg.pack(self.mav)
        if self.drop:
            self.drop -= 1
            return
        self.out.append(self.parser.decode(bytearray(frame)))

    def frame(self, msg):
        return self.parser.decode(bytearray(msg.pack(self.client)))

    def take(self):
        out, self.out = self.out, []
        return out


def items(n_wp: int = 4):
    """Take-off, n_wp waypoints 10 m apart north at 5 m, land: the shape QGroundControl writes."""
    rows = [(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0), 0, 0, 5.0)]
    for k in range(n_wp):
        rows.append((REL, M.MAV_CMD_NAV_WAYPOINT, (1.0, 0.5, 0, 0), HOME[0] + 900 * (k + 1), HOME[1], 5.0))
    rows.append((REL, M.MAV_CMD_NAV_LAND, (0, 0, 0, 0), HOME[0] + 900 * n_wp, HOME[1], 0.0))
    return rows


def item_msg(w, seq, row, mission_type=M.MAV_MISSION_TYPE_MISSION):
    frame, cmd, p, x, y, z = row
    return w.frame(w.client.mission_item_int_encode(1, 1, seq, frame, cmd, 0, 1, *p, x, y, z, mission_type))


def upload(proto, w, rows, t=0.0, mission_type=M.MAV_MISSION_TYPE_MISSION):
    """A well-behaved client: answers every request; returns the final ACK's result."""
    proto.handle(w, w.frame(w.client.mission_count_encode(1, 1, len(rows), mission_type)), t)
    for _ in range(len(rows) + 1):
        (msg,) = w.take()
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        assert msg.get_type() == "MISSION_REQUEST_INT" and msg.mission_type == mission_type
        proto.handle(w, item_msg(w, msg.seq, rows[msg.seq], mission_type), t)
    raise AssertionError("no MISSION_ACK")


def download(proto, w, mission_type=M.MAV_MISSION_TYPE_MISSION):
    proto.handle(w, w.frame(w.client.mission_request_list_encode(1, 1, mission_type)), 0.0)
    (count,) = w.take()
    got = []
    for seq in range(count.count):
        proto.handle(w, w.frame(w.client.mission_request_int_encode(1, 1, seq, mission_type)), 0.0)
        got += w.take()
    return got


def fields(msg):
    return (msg.frame, msg.command, (msg.param1, msg.param2, msg.param3, msg.param4), msg.x, msg.y, msg.z)


def test_px4_upload_and_download_give_back_every_item_from_seq_0():
    w, proto = Wire(), MissionProtocol(PX4_RULES)
    rows = items()
    assert upload(proto, w, rows) == M.MAV_MISSION_ACCEPTED
    got = download(proto, w)
    assert [m.seq for m in got] == list(range(6)) and [fields(m) for m in got] == rows
    assert [m.current for m in got] == [1, 0, 0, 0, 0, 0]       # PX4: item 0 current after upload
    assert len(proto.mission()) == 6


def test_ardupilot_item_0_is_home_on_the_way_down_and_not_stored_on_the_way_up():
    w, proto = Wire(), MissionProtocol(ARDUPILOT_RULES, home=lambda: HOME)
    (home,) = download(proto, w)                   # no mission: home alone
    assert (home.seq, home.x, home.y, home.z) == (0, HOME[0], HOME[1], 488.0)
    rows = [(M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, 0), 1, 2, 3.0)] + items(2)
    assert upload(proto, w, rows) == M.MAV_MISSION_ACCEPTED
    got = download(proto, w)
    assert len(got) == 5 and (got[0].x, got[0].y) == HOME[:2]      # not the uploaded item 0
    assert [fields(m) for m in got[1:]] == rows[1:] and len(proto.mission()) == 4


def test_a_local_frame_item_is_refused_and_the_mission_before_stays():
    w, proto = Wire(), MissionProtocol(PX4_RULES)
    upload(proto, w, items(1))
    bad = items(2)
    bad[2] = (M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, (0, 0, 0, 0), 10, 0, -5.0)
    assert upload(proto, w, bad) == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert len(download(proto, w)) == 3 and proto.upload is None
    unknown = items(1)
    unknown[1] = (REL, M.MAV_CMD_DO_WINCH, (0, 0, 0, 0), 0, 0, 0.0)
    assert upload(proto, w, unknown) == M.MAV_MISSION_UNSUPPORTED


def test_fence_items_belong_in_a_fence_and_a_polygon_needs_three_vertices():
    w, proto = Wire(), MissionProtocol(PX4_RULES)
    vertex = lambda n, dx: (M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,  # noqa: E731
                            (n, 0, 0, 0), HOME[0] + dx, HOME[1] + dx * (dx % 2), 0.0)
    assert upload(proto, w, [vertex(4, d) for d in (0, 1, 2, 3)]) == M.MAV_MISSION_ERROR   # in a mission
    fence = M.MAV_MISSION_TYPE_FENCE
    assert upload(proto, w, [vertex(2, d) for d in (0, 1)], mission_type=fence) == M.MAV_MISSION_ERROR
    assert upload(proto, w, [vertex(4, d) for d in (0, 1, 2, 3)], mission_type=fence) == M.MAV_MISSION_ACCEPTED
    assert len(download(proto, w, fence)) == 4 and proto.mission() == []


def test_an_item_not_finite_is_refused_by_name_and_the_mission_before_stays():
    """MISSION_ITEM's float degrees NaN or infinite: INVALID_PARAM5_X / _PARAM6_Y (no crash: they
    have no int form); a fence polygon's vertex count NaN: "too few vertices"."""
    w, proto = Wire(), MissionProtocol(PX4_RULES)
    upload(proto, w, items(1))
    for x, y, want in ((float("nan"), 8.5, M.MAV_MISSION_INVALID_PARAM5_X),
                       (47.4, float("inf"), M.MAV_MISSION_INVALID_PARAM6_Y)):
        proto.handle(w, w.frame(w.client.mission_count_encode(1, 1, 1, 0)), 0.0)
        assert w.take()[0].get_type() == "MISSION_REQUEST_INT"
        proto.handle(w, w.frame(w.client.mission_item_encode(1, 1, 0, REL, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                                             0, 0, 0, 0, x, y, 5.0)), 0.0)
        (ack,) = w.take()
        assert ack.get_type() == "MISSION_ACK" and ack.type == want and proto.upload is None
    assert len(download(proto, w)) == 3
    vertex = (M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, (float("nan"), 0, 0, 0),
              HOME[0], HOME[1], 0.0)
    assert upload(proto, w, [vertex] * 3, mission_type=M.MAV_MISSION_TYPE_FENCE) == M.MAV_MISSION_ERROR


def test_counts_clears_and_sequences_out_of_range():
    w, proto = Wire(), MissionProtocol(PX4_RULES)
    proto.handle(w, w.frame(w.client.mission_count_encode(1, 1, 501, 0)), 0.0)
    assert w.take()[0].type == M.MAV_MISSION_NO_SPACE
    upload(proto, w, items())
    proto.handle(w, w.frame(w.client.mission_request_int_encode(1, 1, 2, 0)), 0.0)
    assert w.take() == []                            # PX4: no download asked for, ignored
    download(proto, w)
    proto.handle(w, w.frame(w.client.mission_request_int_encode(1, 1, 6, 0)), 0.0)
    assert w.take()[0].type == M.MAV_MISSION_ERROR   # past the end (ArduPilot: INVALID_SEQUENCE)
    proto.handle(w, w.frame(w.client.mission_set_current_encode(1, 1, 3)), 0.0)
    assert w.take()[0].get_type() == "MISSION_CURRENT" and proto.current == 3
    proto.handle(w, w.frame(w.client.mission_clear_all_encode(1, 1, M.MAV_MISSION_TYPE_ALL)), 0.0)
    assert w.take()[0].type == M.MAV_MISSION_ACCEPTED and download(proto, w) == []
    upload(proto, w, items())
    proto.handle(w, w.frame(w.client.mission_count_encode(1, 1, 0, 0)), 0.0)     # count 0 clears
    assert w.take()[0].type == M.MAV_MISSION_ACCEPTED and proto.mission() == []


def test_lost_requests_are_asked_again_a_lost_ack_is_given_again_and_silence_ends_the_upload():
    w, proto = Wire(), MissionProtocol(PX4_RULES)
    rows = items()
    w.drop = 1                                       # the request for item 0 is lost
    proto.handle(w, w.frame(w.client.mission_count_encode(1, 1, len(rows), 0)), 0.0)
    proto.tick(RETRY_S / 2)
    assert w.take() == []                            # not yet
    proto.tick(RETRY_S + 0.01)
    (req,) = w.take()
    assert req.seq == 0
    for seq, row in enumerate(rows):
        proto.handle(w, item_msg(w, seq, row), 1.0)
        if seq == 2:                                 # a stale duplicate of item 1 is ignored
            proto.handle(w, item_msg(w, 1, rows[1]), 1.0)
    replies = w.take()
    assert [m.seq for m in replies[:-1]] == [1, 2, 3, 4, 5] and replies[-1].type == M.MAV_MISSION_ACCEPTED
    proto.handle(w, item_msg(w, 5, rows[5]), 2.0)    # the client missed the ACK: sends the last again
    assert w.take()[0].type == M.MAV_MISSION_ACCEPTED
    proto.handle(w, w.frame(w.client.mission_count_encode(1, 1, 3, 0)), 10.0)
    w.take()
    proto.tick(10.0 + TIMEOUT_S + 0.1)
    assert proto.upload is None and len(proto.mission()) == 6      # given up; the stored one kept


def test_a_second_client_cannot_cut_into_an_upload():
    w, proto = Wire(), MissionProtocol(PX4_RULES)
    proto.handle(w, w.frame(w.client.mission_count_encode(1, 1, 3, 0)), 0.0)
    w.take()
    other = mavlink.MAVLink(None, srcSystem=254, srcComponent=1)
    intruder = w.parser.decode(bytearray(other.mission_count_encode(1, 1, 2, 0).pack(other)))
    assert proto.handle(w, intruder, 0.1) and w.take()[0].type == M.MAV_MISSION_ERROR
    stray = w.parser.decode(bytearray(other.mission_item_int_encode(1, 1, 0, REL, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                                                    0, 0, 0, 0, 1, 1, 1.0).pack(other)))
    assert proto.handle(w, stray, 0.2) and w.take() == [] and proto.upload.items == []
