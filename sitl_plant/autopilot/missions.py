"""The mission protocol (MAVLink's mission microservice) as the autopilots run it: upload,
download, clear, set current, for missions, fences and rally points. No socket and no clock
of its own: ``handle(link, msg, now_s)`` answers one message, ``tick(now_s)`` resends a
request that got no answer and gives up a transfer that went silent.

PX4 (``PX4_RULES``), as src/modules/mavlink/mavlink_mission.cpp of PX4-Autopilot (main at
002f10c, the v1.15 line's logic) has it:
- MISSION_COUNT while idle starts an upload from that partner; count 0 clears that list and is
  ACCEPTED; more than the storage holds is MAV_MISSION_NO_SPACE; the vehicle asks for each item
  with MISSION_REQUEST_INT, first item 0; an item of another seq is ignored (it asks again
  after 250 ms, MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT); silent for 5 s
  (…PROTOCOL_TIMEOUT_DEFAULT), the transfer is given up and the stored list kept;
- an item in a frame other than GLOBAL(_INT), GLOBAL_RELATIVE_ALT(_INT) or MISSION (local
  frames) ends the upload with MAV_MISSION_UNSUPPORTED_FRAME, a command it does not know with
  MAV_MISSION_UNSUPPORTED, a fence or rally item in a mission with MAV_MISSION_ERROR; the list
  stored before stays (the upload went to the inactive storage);
- the last item: the new list replaces the old at once, MISSION_ACK ACCEPTED; a duplicate of the
  last item after that is ACCEPTED again (the client missed the ACK);
- MISSION_REQUEST_LIST → MISSION_COUNT; then MISSION_REQUEST_INT n → MISSION_ITEM_INT n
  (MISSION_REQUEST → MISSION_ITEM with degrees as floats), past the end MAV_MISSION_ERROR; a
  request without a MISSION_REQUEST_LIST before it is ignored; MISSION_CLEAR_ALL → ACCEPTED (type ALL clears all three);
  MISSION_SET_CURRENT n → MISSION_CURRENT n.
ArduCopter (``ARDUPILOT_RULES``, 4.5): the same exchange, but an item request needs no list
request before it and one past the end is MAV_MISSION_INVALID_SEQUENCE; item 0 of a mission is
home: a
download's item 0 is the vehicle's home, an upload's item 0 is taken and not stored (home
is set by the vehicle, not by a mission upload; decision: ArduPilot stores it until the next
arming resets home, a difference no client here relies on), and a mission starts at item 1.
"""
from __future__ import annotations

import math

from dataclasses import dataclass, field

from flight_common.types import MissionItem
from mavlink_bridge.link import mavlink2 as mavlink

M = mavlink
RETRY_S = 0.25                      # MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT
TIMEOUT_S = 5.0                     # MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT
GLOBAL_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_INT,
                           M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
NAV_COMMANDS = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TIME,
                          M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LOITER_TO_ALT,
                          M.MAV_CMD_DO_SET_ROI_LOCATION, M.MAV_CMD_NAV_RETURN_TO_LAUNCH})
FENCE_COMMANDS = frozenset({M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                            M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, M.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
                            M.MAV_CMD_NAV_FENCE_RETURN_POINT})
RALLY_COMMANDS = frozenset({M.MAV_CMD_NAV_RALLY_POINT})
MISSION_FRAME_COMMANDS = frozenset({M.MAV_CMD_DO_JUMP, M.MAV_CMD_DO_CHANGE_SPEED, M.MAV_CMD_DO_SET_HOME,
                                    M.MAV_CMD_DO_LAND_START, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_CONDITION_DELAY,
                                    M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_CONDITION_DISTANCE})
TYPES = (M.MAV_MISSION_TYPE_MISSION, M.MAV_MISSION_TYPE_FENCE, M.MAV_MISSION_TYPE_RALLY)
MISSION_KINDS = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
                           "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
                           "MISSION_ACK"})


@dataclass(frozen=True)
class MissionRules:
    name: str
    home_is_item0: bool           # ArduPilot: a mission's item 0 is home
    download_needs_list: bool     # PX4: an item request outside a download (no REQUEST_LIST) is ignored
    out_of_range: int             # the answer to a request past the end
    max_items: int = 500          # PX4's DM_KEY_WAYPOINTS_OFFBOARD_*_MAX (500 on SITL)


PX4_RULES = MissionRules("PX4", home_is_item0=False, download_needs_list=True, out_of_range=M.MAV_MISSION_ERROR)
ARDUPILOT_RULES = MissionRules("ArduCopter", home_is_item0=True, download_needs_list=False,
                               out_of_range=M.MAV_MISSION_INVALID_SEQUENCE, max_items=724)


def check_item(item: MissionItem, mission_type: int) -> int:
    """MAV_MISSION_ACCEPTED or the refusal PX4's parse_mavlink_mission_item gives."""
    if item.frame == M.MAV_FRAME_MISSION:
        ok = item.command in MISSION_FRAME_COMMANDS
    elif item.frame in GLOBAL_FRAMES:
        ok = item.command in NAV_COMMANDS | FENCE_COMMANDS | RALLY_COMMANDS
    else:
        return M.MAV_MISSION_UNSUPPORTED_FRAME
    if not ok:
        return M.MAV_MISSION_UNSUPPORTED
    wrong = {M.MAV_MISSION_TYPE_MISSION: FENCE_COMMANDS | RALLY_COMMANDS,
             M.MAV_MISSION_TYPE_FENCE: NAV_COMMANDS | RALLY_COMMANDS | MISSION_FRAME_COMMANDS,
             M.MAV_MISSION_TYPE_RALLY: NAV_COMMANDS | FENCE_COMMANDS | MISSION_FRAME_COMMANDS}[mission_type]
    if item.command in wrong:
        return M.MAV_MISSION_ERROR
    if item.command in (M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION) \
            and not item.params[0] >= 2.5:          # NaN too
        return M.MAV_MISSION_ERROR          # "Fence: too few vertices"
    return M.MAV_MISSION_ACCEPTED


def position_invalid(msg) -> int | None:
    """MISSION_ITEM's float degrees not finite: the MAV_MISSION_INVALID_PARAM5_X / _PARAM6_Y to
    answer (they have no int form; MISSION_ITEM_INT's are integers)."""
    if msg.get_type() != "MISSION_ITEM" or msg.frame not in GLOBAL_FRAMES:
        return None
    if not math.isfinite(msg.x):
        return M.MAV_MISSION_INVALID_PARAM5_X
    return None if math.isfinite(msg.y) else M.MAV_MISSION_INVALID_PARAM6_Y


def item_of(msg) -> MissionItem:
    """MISSION_ITEM_INT, or MISSION_ITEM (degrees as floats, turned into the int form; finite:
    ``position_invalid``)."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM" and msg.frame in GLOBAL_FRAMES:
        x, y = round(x * 1e7), round(y * 1e7)
    return MissionItem(msg.seq, msg.frame, msg.command, (msg.param1, msg.param2, msg.param3, msg.param4),
                       int(x), int(y), float(msg.z), msg.autocontinue, msg.current)


@dataclass
class _Upload:
    link: object                     # where the partner is: requests go back on it
    partner: tuple[int, int]
    mission_type: int
    count: int
    items: list = field(default_factory=list)
    last_sent_s: float = 0.0
    last_heard_s: float = 0.0


def _partner(msg) -> tuple[int, int]:
    return msg.get_srcSystem(), msg.get_srcComponent()


class MissionProtocol:
    """The lists (mission, fence, rally) and the one transfer in progress, as ``rules`` say."""

    def __init__(self, rules: MissionRules, home=None, log=lambda *a: None):
        """``home``: () → (lat, lon [1e-7 deg], alt AMSL [mm]) (ArduPilot's item 0)."""
        self.rules, self.home, self.log = rules, home, log
        self.lists: dict[int, list[MissionItem]] = {t: [] for t in TYPES}
        self.current = 0
        self.upload: _Upload | None = None
        self.finished: tuple | None = None          # (partner, type, count) of the last upload done
        self.download: tuple | None = None          # (partner, type) of the download asked for
        self.handlers = {
            "MISSION_COUNT": MissionProtocol.on_count, "MISSION_ITEM_INT": MissionProtocol.on_item,
            "MISSION_ITEM": MissionProtocol.on_item, "MISSION_REQUEST_LIST": MissionProtocol.on_request_list,
            "MISSION_REQUEST_INT": MissionProtocol.on_request, "MISSION_REQUEST": MissionProtocol.on_request,
            "MISSION_CLEAR_ALL": MissionProtocol.on_clear, "MISSION_SET_CURRENT": MissionProtocol.on_set_current,
            "MISSION_ACK": lambda self, link, msg, now: None}
        assert frozenset(self.handlers) == MISSION_KINDS

    # ------------------------------------------------------------------ what is stored
    @property
    def offset(self) -> int:
        """Wire seq of the first stored mission item (ArduPilot: 1, after home)."""
        return 1 if self.rules.home_is_item0 else 0

    def mission(self) -> list[MissionItem]:
        return list(self.lists[M.MAV_MISSION_TYPE_MISSION])

    def wire_count(self, mission_type: int) -> int:
        n = len(self.lists[mission_type])
        return n + self.offset if mission_type == M.MAV_MISSION_TYPE_MISSION else n

    # ------------------------------------------------------------------ messages
    def handle(self, link, msg, now_s: float) -> bool:
        """Answer ``msg`` on ``link`` as the protocol says (True: a refusal is an answer, not a bad
        packet, so nothing is counted as rejected)."""
        self.handlers[msg.get_type()](self, link, msg, now_s)
        return True

    def _ack(self, link, to, result: int, mission_type: int) -> None:
        link.send(link.mav.mission_ack_encode(*to, result, mission_type))

    def _ask(self, link, now_s: float) -> None:
        u = self.upload
        u.link = link
        link.send(link.mav.mission_request_int_encode(*u.partner, len(u.items), u.mission_type))
        u.last_sent_s = now_s

    def on_count(self, link, msg, now_s: float) -> None:
        to, t = _partner(msg), msg.mission_type
        if self.upload is not None:
            if self.upload.partner == to and not self.upload.items:
                self._ask(link, now_s)               # our first request was lost: ask again
                return
            self._ack(link, to, M.MAV_MISSION_ERROR, t)       # busy
            return
        if t not in TYPES:
            self._ack(link, to, M.MAV_MISSION_INVALID, t)
            return
        if msg.count > self.rules.max_items:
            self._ack(link, to, M.MAV_MISSION_NO_SPACE, t)
            return
        if msg.count == 0:
            self.lists[t] = []
            self._ack(link, to, M.MAV_MISSION_ACCEPTED, t)
            return
        self.upload = _Upload(link, to, t, msg.count, last_heard_s=now_s)
        self._ask(link, now_s)

    def on_item(self, link, msg, now_s: float) -> None:
        to, u = _partner(msg), self.upload
        if u is None:
            done = self.finished
            if done is not None and done[0] == to and done[1] == msg.mission_type and msg.seq == done[2] - 1:
                self._ack(link, to, M.MAV_MISSION_ACCEPTED, msg.mission_type)   # the ACK was lost
                return
            self._ack(link, to, M.MAV_MISSION_ERROR, msg.mission_type)          # no transfer
            return
        if to != u.partner:
            return                              # PX4: "REJ. MIS ITEM: partner id mismatch", no answer
        if msg.mission_type != u.mission_type:
            self._ack(link, to, M.MAV_MISSION_ERROR, msg.mission_type)
            return
        u.last_heard_s = now_s
        if msg.seq != len(u.items):
            return                              # not the one asked for: ignored, asked again
        invalid = position_invalid(msg)
        if invalid is not None:
            self.upload = None
            self.log(f"[sitl] mission upload refused at item {msg.seq}: position not finite")
            self._ack(link, to, invalid, u.mission_type)
            return
        item = item_of(msg)
        home = self.rules.home_is_item0 and u.mission_type == M.MAV_MISSION_TYPE_MISSION and item.seq == 0
        result = M.MAV_MISSION_ACCEPTED if home else check_item(item, u.mission_type)
        if result != M.MAV_MISSION_ACCEPTED:
            self.upload = None                       # the stored list stays
            self.log(f"[sitl] mission upload refused at item {item.seq}: result {result}")
            self._ack(link, to, result, u.mission_type)
            return
        u.items.append(item)
        if len(u.items) < u.count:
            self._ask(link, now_s)
            return
        self._store(u)
        self._ack(link, to, M.MAV_MISSION_ACCEPTED, u.mission_type)

    def _store(self, u: _Upload) -> None:
        items = u.items[self.offset:] if u.mission_type == M.MAV_MISSION_TYPE_MISSION else u.items
        self.lists[u.mission_type] = items
        if u.mission_type == M.MAV_MISSION_TYPE_MISSION:
            marked = [i.seq for i in u.items if i.current]
            self.current = marked[0] if marked else self.offset
        self.upload, self.finished = None, (u.partner, u.mission_type, u.count)
        self.log(f"[sitl] {self.rules.name}: {u.count} items uploaded (mission type {u.mission_type})")

    def on_request_list(self, link, msg, now_s: float) -> None:
        self.download = (_partner(msg), msg.mission_type)
        link.send(link.mav.mission_count_encode(*_partner(msg), self.wire_count(msg.mission_type), msg.mission_type))

    def on_request(self, link, msg, now_s: float) -> None:
        to, t, seq = _partner(msg), msg.mission_type, msg.seq
        if self.rules.download_needs_list and self.download != (to, t):
            return                              # PX4: no download asked for, silently ignored
        if t not in TYPES or not 0 <= seq < self.wire_count(t):
            self._ack(link, to, self.rules.out_of_range, t)
            return
        item = self._wire_item(t, seq)
        if msg.get_type() == "MISSION_REQUEST_INT":
            x, y, encode = item.x, item.y, link.mav.mission_item_int_encode
        else:
            g = item.frame in GLOBAL_FRAMES
            x, y, encode = (item.x / 1e7 if g else item.x), (item.y / 1e7 if g else item.y), link.mav.mission_item_encode
        link.send(encode(*to, seq, item.frame, item.command, int(seq == self.current), item.autocontinue,
                         *item.params, x, y, item.z, t))

    def _wire_item(self, mission_type: int, seq: int) -> MissionItem:
        if mission_type == M.MAV_MISSION_TYPE_MISSION and self.rules.home_is_item0:
            if seq == 0:
                lat, lon, alt_mm = self.home()
                return MissionItem(0, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0),
                                   lat, lon, alt_mm / 1000.0)
            return self.lists[mission_type][seq - 1]
        return self.lists[mission_type][seq]

    def on_clear(self, link, msg, now_s: float) -> None:
        if self.upload is not None:
            return                             # PX4: "IGN CLEAR CMD: Busy", no answer
        types = TYPES if msg.mission_type == M.MAV_MISSION_TYPE_ALL else (msg.mission_type,)
        for t in types:
            if t in self.lists:
                self.lists[t] = []
        if M.MAV_MISSION_TYPE_MISSION in types:
            self.current = self.offset
        self._ack(link, _partner(msg), M.MAV_MISSION_ACCEPTED, msg.mission_type)

    def on_set_current(self, link, msg, now_s: float) -> None:
        if not self.offset <= msg.seq < self.wire_count(M.MAV_MISSION_TYPE_MISSION):
            return
        self.current = msg.seq
        link.send(link.mav.mission_current_encode(self.current, self.wire_count(M.MAV_MISSION_TYPE_MISSION)))

    # ------------------------------------------------------------------ time
    def tick(self, now_s: float) -> None:
        """Resend the request of an upload not answered in RETRY_S; give it up after TIMEOUT_S."""
        u = self.upload
        if u is None:
            return
        if now_s - u.last_heard_s > TIMEOUT_S:
            self.log(f"[sitl] mission upload from {u.partner} given up at item {len(u.items)}: silent "
                     f"{TIMEOUT_S:g} s")
            self.upload = None
        elif now_s - u.last_sent_s > RETRY_S:
            self._ask(u.link, now_s)
