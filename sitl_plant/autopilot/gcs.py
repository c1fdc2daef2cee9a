"""What the SITL answers a ground station, as PX4 answers it: the parameter protocol, an
immediate MAVLink-FTP NAK (so that clients fall back to the parameter protocol at once), the
mission protocol (``missions``: missions, fences and rally points stored as the personality's
``mission_rules`` say: ArduCopter keeps home at item 0) and PING. A personality adds its own
(``Personality.gcs_handlers``: ArduCopter's REQUEST_DATA_STREAM); what no handler takes is
``unsupported`` (PX4 ignores REQUEST_DATA_STREAM)."""
from __future__ import annotations

from mavlink_bridge.link import mavlink2 as mavlink

from sitl_plant.autopilot.missions import MISSION_KINDS, PX4_RULES, MissionProtocol
from sitl_plant.autopilot.params import ParamError, Params

FTP_NAK = 129                   # MAVLink FTP opcode: NAK
FTP_ERR_FILE_NOT_FOUND = 10     # the error code in the NAK's first data byte
FTP_ERR_UNKNOWN_COMMAND = 6
FTP_OPEN_RO, FTP_LIST_DIR = 4, 3
GCS_KINDS = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "FILE_TRANSFER_PROTOCOL",
                       "PING"}) | MISSION_KINDS


def _sender(msg) -> tuple[int, int]:
    return msg.get_srcSystem(), msg.get_srcComponent()


class GroundProtocols:
    def __init__(self, params: Params, count, log=lambda *a: None, personality=None,
                 home=None, steps=lambda: 0, phys_hz: float = 1000.0, refuse_rates: bool = False,
                 now=lambda: 0.0):
        """``home``: () → (lat, lon [1e-7 deg], alt AMSL [mm]); ``steps``: () → the physics step;
        ``personality``: whose extra handlers and mission rules (None: PX4's);
        ``refuse_rates``: the personality's rate requests are refused (as SET_MESSAGE_INTERVAL);
        ``now``: () → seconds, the clock a mission upload's retries and timeout run on."""
        self.params, self.count, self.log, self.now = params, count, log, now
        self.home, self.steps, self.phys_hz, self.refuse_rates = home, steps, phys_hz, refuse_rates
        rules = personality.mission_rules if personality is not None else PX4_RULES
        self.missions = MissionProtocol(rules, home=home, log=log)
        if personality is not None:
            personality.missions_ready(self.missions)
        extra = personality.gcs_handlers() if personality is not None else {}
        self.handlers = {
            "PARAM_REQUEST_LIST": GroundProtocols.param_list, "PARAM_REQUEST_READ": GroundProtocols.param_read,
            "PARAM_SET": GroundProtocols.param_set, "FILE_TRANSFER_PROTOCOL": GroundProtocols.ftp,
            "PING": GroundProtocols.ping, **{k: GroundProtocols.mission for k in MISSION_KINDS}, **extra}
        self.kinds = frozenset(self.handlers)

    def handle(self, link, msg) -> bool:
        """Answer ``msg`` on ``link``; False if it was invalid (counted as invalid_field)."""
        handler = self.handlers.get(msg.get_type())
        return True if handler is None else handler(self, link, msg)

    def param_list(self, link, msg) -> bool:
        for i in range(len(self.params)):
            link.send(self.params.value_msg(link.mav, i))
        return True

    def param_read(self, link, msg) -> bool:
        p = self.params
        i = msg.param_index
        if i < 0:
            i = p.find(_name(msg.param_id))
        if i is not None and 0 <= i < len(p):
            link.send(p.value_msg(link.mav, i))
        return True

    def param_set(self, link, msg) -> bool:
        p, name = self.params, _name(msg.param_id)
        try:
            i = p.set(name, msg.param_value, msg.param_type)
        except ParamError as e:
            self.count.invalid_field += 1
            self.log(f"[sitl] PARAM_SET refused: {e}")
            i = p.find(name)
            if i is not None:             # as PX4: the value in force, echoed
                link.send(p.value_msg(link.mav, i))
            return False
        self.count.params_set += 1
        link.send(p.value_msg(link.mav, i))
        return True

    def ftp(self, link, msg) -> bool:
        req = list(msg.payload)
        seq = (req[0] | req[1] << 8) + 1
        err = FTP_ERR_FILE_NOT_FOUND if req[3] in (FTP_OPEN_RO, FTP_LIST_DIR) else FTP_ERR_UNKNOWN_COMMAND
        reply = [seq & 0xFF, (seq >> 8) & 0xFF, req[2], FTP_NAK, 1, req[3], 0, 0, 0, 0, 0, 0, err]
        link.send(link.mav.file_transfer_protocol_encode(0, *_sender(msg), reply + [0] * (251 - len(reply))))
        return True

    def mission(self, link, msg) -> bool:
        return self.missions.handle(link, msg, self.now())

    def tick(self) -> None:
        """What runs on time, not on a message: a mission upload's request resent, or given up."""
        self.missions.tick(self.now())

    def ping(self, link, msg) -> bool:
        if msg.target_system == 0:        # a request (ours have targets)
            link.send(link.mav.ping_encode(msg.time_usec, msg.seq, *_sender(msg)))
        return True


def _name(param_id) -> str:
    raw = param_id.encode() if isinstance(param_id, str) else bytes(param_id)
    return raw.split(b"\0", 1)[0].decode(errors="replace")
