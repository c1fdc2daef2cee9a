"""The SITL's command handling (a part of ``SitlServer``): COMMAND_LONG / COMMAND_INT and
SET_MODE, each ACKed with its result, replies after the ACK (as PX4 and ArduPilot send them).

With ``SitlOptions.refuse_message_interval`` every MAV_CMD_SET_MESSAGE_INTERVAL is ACKed
MAV_RESULT_DENIED and changes nothing: the streams stay at the personality's defaults (PX4's
onboard link: ATTITUDE_QUATERNION 50 Hz, LOCAL_POSITION_NED 30 Hz), as on an autopilot whose
stream rates are fixed (a field is still checked first: a NaN is counted invalid, as always)."""
from __future__ import annotations

import math

from mavlink_bridge.link import mavlink2 as mavlink

from sitl_plant.autopilot.commander import InvalidCommand
from sitl_plant.autopilot.streams import REQUESTABLE, set_interval


class CommandHandling:
    def ack(self, link, command: int, result: int, to=None) -> None:
        """COMMAND_ACK addressed to the command's sender ``to`` (the message), as PX4
        (MavlinkReceiver::acknowledge) and ArduPilot address it."""
        ts, tc = (to.get_srcSystem(), to.get_srcComponent()) if to is not None else (0, 0)
        link.send(link.mav.command_ack_encode(command, result, 0, 0, ts, tc))

    def on_command(self, link, msg) -> bool:
        """A COMMAND_LONG or COMMAND_INT: ACK with its result (replies after the ACK, as PX4);
        False if a field was invalid (counted)."""
        cmd = msg.command
        if msg.get_type() == "COMMAND_INT":
            p = [msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z]
        else:
            p = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7]
        cmdr = self.commander
        handler = {
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: self.cmd_arm,
            mavlink.MAV_CMD_DO_SET_MODE: lambda p: cmdr.request_mode(p[0], p[1], p[2]),
            mavlink.MAV_CMD_NAV_LAND: lambda p: cmdr.land(),
            mavlink.MAV_CMD_NAV_TAKEOFF: lambda p: cmdr.takeoff(p[6]),
            mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda p: cmdr.rtl(),
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: lambda p: self.cmd_message_interval(link, p),
            mavlink.MAV_CMD_REQUEST_MESSAGE: lambda p: self.cmd_request_message(link, p),
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda p: self.cmd_request_message(
                link, [float(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)]),
            **self.personality.command_handlers(self, msg),
        }.get(cmd)
        if handler is None:
            self.ack(link, cmd, mavlink.MAV_RESULT_UNSUPPORTED, msg)
            return True
        self._after_ack = []
        try:
            result, valid = handler(p), True
        except InvalidCommand as e:    # a NaN, Inf or impossible value
            self.count.invalid_field += 1
            self.log(f"[sitl] command {cmd} dropped: {e}")
            result, valid = mavlink.MAV_RESULT_DENIED, False
        self.ack(link, cmd, result, msg)
        for reply in self._after_ack:
            link.send(reply)
        return valid

    def cmd_arm(self, p) -> int:
        was_armed = self.commander.armed
        result = self.commander.arm(p[0], p[1], self.plant.landed)
        if self.commander.armed and not was_armed and not math.isfinite(self.plant.disturbance_t0):
            self.plant.disturbance_t0 = self.t      # scenario time starts at the first arming
        return result

    def cmd_message_interval(self, link, p) -> int:
        if not (math.isfinite(p[0]) and math.isfinite(p[1])):
            raise InvalidCommand(f"message {p[0]}, interval {p[1]} µs: not finite")
        if self.opt.refuse_message_interval:       # a link whose rates are fixed: the defaults stay
            self.count.rates_refused += 1
            say = self.say if self.count.rates_refused == 1 else self.log
            say(f"[sitl] SET_MESSAGE_INTERVAL({int(p[0])}, {p[1]:g} µs) refused "
                "(--refuse-message-interval): the streams keep their default rates")
            return mavlink.MAV_RESULT_DENIED
        result, warning = set_interval(link.schedule, int(p[0]), p[1], self.phys_hz, self.plant.steps)
        if warning:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, warning)
        return result

    def cmd_request_message(self, link, p) -> int:
        mid = p[0]
        if not math.isfinite(mid):
            raise InvalidCommand(f"message id {mid}: not finite")
        if int(mid) not in REQUESTABLE:
            return mavlink.MAV_RESULT_DENIED
        self._after_ack.extend(self.telemetry.messages(link.mav, int(mid)))     # ACK first, as PX4
        return mavlink.MAV_RESULT_ACCEPTED

    def on_set_mode(self, link, msg) -> bool:
        """SET_MODE (ArduPilot; PX4 takes it too): what custom_mode means is the personality's;
        ACKed with COMMAND_ACK(command = 11, the message id), as ArduPilot ACKs it."""
        result = self.personality.set_mode_message(self.commander, msg)
        self.ack(link, mavlink.MAVLINK_MSG_ID_SET_MODE, result, msg)
        return True
