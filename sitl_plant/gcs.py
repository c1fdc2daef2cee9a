"""What the SITL answers a ground station, as PX4 answers it: the parameter protocol, an
immediate MAVLink-FTP NAK (so that clients fall back to the parameter protocol at once), the
mission protocol of a vehicle without missions, and PING."""
from __future__ import annotations

from mavlink_bridge.link import mavlink2 as mavlink

from .params import ParamError, Params

FTP_NAK = 129                   # MAVLink FTP opcode: NAK
FTP_ERR_FILE_NOT_FOUND = 10     # the error code in the NAK's first data byte
FTP_ERR_UNKNOWN_COMMAND = 6
FTP_OPEN_RO, FTP_LIST_DIR = 4, 3
GCS_KINDS = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "FILE_TRANSFER_PROTOCOL",
                       "MISSION_REQUEST_LIST", "MISSION_COUNT", "MISSION_CLEAR_ALL", "PING"})


class GroundProtocols:
    def __init__(self, params: Params, count, log=lambda *a: None):
        self.params, self.count, self.log = params, count, log

    def handle(self, link, msg) -> bool:
        """Answer ``msg`` on ``link``; False if it was invalid (counted as invalid_field)."""
        kind = msg.get_type()
        mav = link.mav
        p = self.params
        if kind == "PARAM_REQUEST_LIST":
            for i in range(len(p)):
                link.send(p.value_msg(mav, i))
        elif kind == "PARAM_REQUEST_READ":
            i = msg.param_index
            if i < 0:
                i = p.find(_name(msg.param_id))
            if i is not None and 0 <= i < len(p):
                link.send(p.value_msg(mav, i))
        elif kind == "PARAM_SET":
            name = _name(msg.param_id)
            try:
                i = p.set(name, msg.param_value, msg.param_type)
            except ParamError as e:
                self.count.invalid_field += 1
                self.log(f"[sitl] PARAM_SET refused: {e}")
                i = p.find(name)
                if i is not None:             # as PX4: the value in force, echoed
                    link.send(p.value_msg(mav, i))
                return False
            self.count.params_set += 1
            link.send(p.value_msg(mav, i))
        elif kind == "FILE_TRANSFER_PROTOCOL":
            req = list(msg.payload)
            seq = (req[0] | req[1] << 8) + 1
            err = FTP_ERR_FILE_NOT_FOUND if req[3] in (FTP_OPEN_RO, FTP_LIST_DIR) else FTP_ERR_UNKNOWN_COMMAND
            reply = [seq & 0xFF, (seq >> 8) & 0xFF, req[2], FTP_NAK, 1, req[3], 0, 0, 0, 0, 0, 0, err]
            link.send(mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                        reply + [0] * (251 - len(reply))))
        elif kind == "MISSION_REQUEST_LIST":
            link.send(mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                               msg.mission_type))
        elif kind == "MISSION_COUNT":          # no mission mode here: an upload is refused
            link.send(mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                             mavlink.MAV_MISSION_UNSUPPORTED, msg.mission_type))
        elif kind == "MISSION_CLEAR_ALL":
            link.send(mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                             mavlink.MAV_MISSION_ACCEPTED, msg.mission_type))
        elif kind == "PING" and msg.target_system == 0:     # a request (ours have targets)
            link.send(mav.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()))
        return True


def _name(param_id) -> str:
    raw = param_id.encode() if isinstance(param_id, str) else bytes(param_id)
    return raw.split(b"\0", 1)[0].decode(errors="replace")
