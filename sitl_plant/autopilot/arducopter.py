"""The SITL's ArduCopter personality (``gvac sitl --autopilot ardupilot``): ArduCopter 4.5's
SITL on the wire, as ``sim_vehicle.py`` starts it (docs/ardupilot.md).

- links: TCP SERIAL1 (5762, the companion computer's, with the offboard streams) and TCP
  SERIAL0 (5760, a ground station's);
- commander ``ardupilot.ArduCommander`` (ArduCopter's modes, GUIDED take-off, GCS failsafe),
  onboard loops ``crash_check.ArduCopterOnboard`` (``ardu_loops.ArduOnboard``, its attitude
  controller, with the SITL's SIM_* faults and the crash check), parameters under its
  names (integers C-cast);
- SET_ATTITUDE_TARGET decoded as ArduCopter reads it (``ardupilot.decode_target``; no
  SET_ACTUATOR_CONTROL_TARGET); a target dropped as invalid leaves angle control;
- in GUIDED (and only there: elsewhere ignored, counted ``setpoints_ignored``)
  SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT as ArduCopter takes them (``ardu_guided``),
  flown by AC_PosControl (``ardu_guided_control``); the decoded target reaches the commander
  through ``pending_target`` with the intake's ``setpoint_received``; a combination ArduCopter
  does not take stops the vehicle (``guided_stop``) and is counted ``setpoints_refused``; they
  count ``setpoints_not_offboard``, since ArduCopter's own controller flies them (no lockstep
  stream: a client that sends a position once is flown in real time);
  MAV_CMD_DO_REPOSITION and the guided MISSION_ITEM(_INT) (current 2 / 3), POSITION_TARGET_*
  and EKF_STATUS_REPORT (``ardu_guided_wire``);
- lockstep only while GUIDED flies attitude targets, or waits armed on the ground for the
  first one (``ArduCommander.awaiting_target``); its own modes (take-off, hold, land) run in
  real time, as ArduPilot's SITL, since no setpoint answers their samples. The wait at ground
  idle is what makes a ``--from-ground`` flight deterministic: in real time the first target,
  answering a sample sent in real time, was flown from whichever physics step it arrived at
  (0 to several ms after its sample, with the wall clock), the twin from its sample's step.
  A partner that arms in GUIDED and sends neither a target nor a take-off holds the sim
  time there (as the PX4 personality's lockstep before the first setpoint);
- a peer's HEARTBEAT feeds the GCS failsafe; SET_MODE's custom_mode is the mode number,
  ACKed with command 11 (the message id);
- the ground station's REQUEST_DATA_STREAM (its stream groups); missions with home at item 0
  (``missions.ARDUPILOT_RULES``), flown in AUTO (``ardu_auto``: MAV_CMD_MISSION_START, SET_MODE
  AUTO), MISSION_CURRENT in EXTENDED_STATUS and MISSION_ITEM_REACHED.
"""
from __future__ import annotations

import math

import sitl_plant.autopilot.ardupilot as ardupilot
from flight_common import frames
from mavlink_bridge.link import mavlink2 as mavlink

from sitl_plant.autopilot import ardu_guided, ardu_guided_wire as wire
from sitl_plant.autopilot.ardu_auto import ArduAutoCommander
from sitl_plant.autopilot.mission_mode import item_reached_encode, mission_current_encode
from sitl_plant.autopilot.crash_check import ArduCopterOnboard
from sitl_plant.autopilot.endpoint import TcpEndpoint
from sitl_plant.autopilot.gcs import GroundProtocols
from sitl_plant.autopilot.intake import IgnoredSetpoint, Intake
from sitl_plant.autopilot.missions import ARDUPILOT_RULES
from sitl_plant.autopilot.params import Params
from sitl_plant.autopilot.personality import Personality
from sitl_plant.autopilot.streams import GCS_STREAMS, OFFBOARD_STREAMS, set_interval

_M = mavlink
_PTGI, _EKF = _M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT, wire.EKF_STATUS_REPORT_ID
# ArduCopter's stream groups (GCS_Mavlink.cpp's STREAM_* lists), of the messages sent here
DATA_STREAMS = {
    _M.MAV_DATA_STREAM_EXTENDED_STATUS: (_M.MAVLINK_MSG_ID_SYS_STATUS, _M.MAVLINK_MSG_ID_GPS_RAW_INT, _PTGI,
                                         _M.MAVLINK_MSG_ID_MISSION_CURRENT),
    _M.MAV_DATA_STREAM_POSITION: (_M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    _M.MAV_DATA_STREAM_RC_CHANNELS: (_M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    _M.MAV_DATA_STREAM_EXTRA1: (_M.MAVLINK_MSG_ID_ATTITUDE,),
    _M.MAV_DATA_STREAM_EXTRA2: (_M.MAVLINK_MSG_ID_VFR_HUD,),
    _M.MAV_DATA_STREAM_EXTRA3: (_M.MAVLINK_MSG_ID_BATTERY_STATUS, _M.MAVLINK_MSG_ID_SYSTEM_TIME, _EKF),
    _M.MAV_DATA_STREAM_RAW_SENSORS: (),
}


OWN_STREAMS = frozenset({_PTGI, _EKF})
# EKF_STATUS_REPORT and POSITION_TARGET_GLOBAL_INT at 1 Hz on the ground-station links (a GCS
# or a client waiting for the EKF reads them); on request on the offboard link (gvac offboard
# speaks the common dialect: an ardupilotmega id would be an unknown message to it)
GCS_OWN_RATES = {_PTGI: 1.0, _EKF: 1.0}
# AUTO's reports (sent only with a mission stored / an item reached: ardu_auto, mission_mode):
# MISSION_CURRENT at EXTENDED_STATUS's rate here (1 Hz), MISSION_ITEM_REACHED repeated after an item
AUTO_RATES = {_M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0, _M.MAVLINK_MSG_ID_MISSION_ITEM_REACHED: 5.0}


def request_data_stream(gp, link, msg) -> bool:
    """REQUEST_DATA_STREAM: a stream group at a rate, or stopped (no reply, as ArduPilot);
    refused as a whole while the SITL refuses rate requests (``gp.refuse_rates``)."""
    if gp.refuse_rates:
        gp.count.rates_refused += 1
        gp.log("[sitl] REQUEST_DATA_STREAM refused: rate requests are refused on this vehicle")
        return True
    ids = (sum(DATA_STREAMS.values(), ()) if msg.req_stream_id == mavlink.MAV_DATA_STREAM_ALL
           else DATA_STREAMS.get(msg.req_stream_id, ()))
    us = 1e6 / msg.req_message_rate if msg.start_stop and msg.req_message_rate > 0 else -1.0
    for mid in ids:
        if mid in OWN_STREAMS:               # this personality's own: not in streams.STREAMABLE
            link.schedule.set_rate(mid, 1e6 / us if us > 0 else 0.0, gp.steps())
        else:
            set_interval(link.schedule, mid, us, gp.phys_hz, gp.steps())
    return True


def _in_guided(commander, decode):
    """A position-target decoder taken only in GUIDED (elsewhere ignored without a word, as
    ArduCopter's ``in_guided_mode()`` check); the target waits in ``pending_target`` for the
    server's ``setpoint_received``; a GuidedStop holds the vehicle where it is."""
    def take(msg):
        commander.pending_target = None
        if commander.ardu_mode != ardupilot.GUIDED:
            raise IgnoredSetpoint(f"{msg.get_type()} outside GUIDED")
        try:
            commander.pending_target = decode(msg)
        except ardu_guided.GuidedStop:
            commander.guided_stop()
            raise
        return commander.pending_target
    return take


class ArduCopterPersonality(Personality):
    name = "ardupilot"
    offboard_streams = {**OFFBOARD_STREAMS, **AUTO_RATES}
    gcs_streams = {**GCS_STREAMS, **GCS_OWN_RATES, **AUTO_RATES}
    mission_rules = ARDUPILOT_RULES       # item 0: home, as ArduPilot's mission always has it
    _commander = None                     # the commander built (the guided mission items need it)
    missions = None                       # the mission protocol's store, once it exists (AUTO flies it)
    home = (0.0, 0.0, 0.0)                # where SIM_GPS1_GLTCH's degrees are projected from

    @classmethod
    def from_options(cls, options) -> "ArduCopterPersonality":
        p = cls()
        p.home = options.home
        return p

    def links(self, options, ids: tuple, stamps: dict) -> list:
        return [TcpEndpoint("serial1", options.serial1_port, self.offboard_streams, *ids, 0, stamps),
                TcpEndpoint("serial0", options.serial0_port, self.gcs_streams, *ids, 1, stamps)]

    def commander(self, settings, hooks: dict):
        self._commander = ArduAutoCommander(settings, ardupilot.ArduSettings(), self.home, lambda: self.missions,
                                            **hooks)
        return self._commander

    def missions_ready(self, missions) -> None:
        self.missions = missions

    def onboard(self, plant, gains, commander):
        return ArduCopterOnboard(plant, gains, commander, self.home)    # SIM_* faults, crash check

    def params(self, commander, onboard, system_id: int):
        return Params(ardupilot.param_defs(commander, system_id) + onboard.param_defs(), c_cast=True)

    def intake(self, counters, options, limits, commander):
        def attitude(msg):
            commander.pending_target = None
            return ardupilot.decode_target(msg, commander.ardu)

        def local(msg):
            s = commander.where()
            return ardu_guided.decode_local_ned(msg, s.p_ned_m, frames.quat_to_euler(s.q_ned_frd)[2])

        targets = {"SET_POSITION_TARGET_LOCAL_NED": _in_guided(commander, local),
                   "SET_POSITION_TARGET_GLOBAL_INT": _in_guided(
                       commander, lambda msg: ardu_guided.decode_global_int(msg, options.home))}
        return Intake(counters, options.system_id, options.component_id, limits,
                      attitude_target=attitude, torque_setpoint=False, position_targets=targets)

    def heartbeat(self, mav, commander):
        return ardupilot.heartbeat(mav, commander)

    def autopilot_version(self, mav):
        return ardupilot.autopilot_version(mav)

    def telemetry_encoders(self, telemetry) -> dict:
        c, t_ms = telemetry.commander, telemetry._t_ms
        return {_PTGI: lambda mav: wire.position_target_global_int(mav, t_ms(), c, telemetry),
                _M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: lambda mav: wire.position_target_local_ned(
                    mav, t_ms(), c, telemetry.onboard),
                _EKF: wire.ekf_status_report,
                _M.MAVLINK_MSG_ID_MISSION_CURRENT: lambda mav: mission_current_encode(
                    mav, self.missions, c.mission_run, c.ardu_mode == ardupilot.AUTO),
                _M.MAVLINK_MSG_ID_MISSION_ITEM_REACHED: lambda mav: item_reached_encode(mav, c.mission_run, c.now())}

    def command_handlers(self, server, link, msg) -> dict:
        """DO_REPOSITION; SET_MESSAGE_INTERVAL and REQUEST_MESSAGE also for this personality's
        own messages (EKF_STATUS_REPORT, POSITION_TARGET_GLOBAL_INT), as ArduPilot takes any."""
        home = server.opt.home

        def interval(p):
            if p[0] not in OWN_STREAMS or server.opt.refuse_message_interval or not math.isfinite(p[1]):
                return server.cmd_message_interval(link, p)
            mid = int(p[0])                  # 0 µs: the link's default; < 0: stop
            hz = link.schedule.defaults.get(mid, 0.0) if p[1] == 0 else (1e6 / p[1] if p[1] > 0 else 0.0)
            if hz > server.phys_hz:
                return _M.MAV_RESULT_DENIED
            link.schedule.set_rate(mid, hz, server.plant.steps)
            return _M.MAV_RESULT_ACCEPTED

        def request(p):
            if p[0] not in OWN_STREAMS:
                return server.cmd_request_message(link, p)
            server._after_ack.extend(server.telemetry.messages(link.mav, int(p[0])))
            return _M.MAV_RESULT_ACCEPTED
        return {_M.MAV_CMD_DO_REPOSITION: lambda p: wire.reposition(server.commander, msg, p, home),
                _M.MAV_CMD_MISSION_START: lambda p: server.commander.mission_start(server.plant.landed),
                _M.MAV_CMD_SET_MESSAGE_INTERVAL: interval, _M.MAV_CMD_REQUEST_MESSAGE: request}

    def set_mode_message(self, commander, msg) -> int:
        if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return mavlink.MAV_RESULT_UNSUPPORTED
        return commander.change_mode(int(msg.custom_mode))

    def gcs_handlers(self) -> dict:
        guided = wire.mission_item_handler(lambda: self._commander, GroundProtocols.mission)
        return {"REQUEST_DATA_STREAM": request_data_stream, "MISSION_ITEM": guided, "MISSION_ITEM_INT": guided}

    def describe(self, links: list, options) -> str:
        return (f"ArduCopter; offboard link tcp 127.0.0.1:{links[0].local_port()} (SERIAL1), "
                f"tcp 127.0.0.1:{links[1].local_port()} (SERIAL0)")

    def lockstep_now(self, commander) -> bool:
        return commander.offboard or commander.awaiting_target

    def peer_heard(self, commander) -> None:
        commander.heartbeat_from_peer()

    def setpoint_dropped(self, commander, msg) -> None:
        if msg.get_type() == "SET_ATTITUDE_TARGET":
            commander.target_refused()
