"""The SITL's PX4 personality (the default): PX4 v1.13.3's SITL on the wire (SPEC §6).

- links: the UDP offboard link (local 14580 → 14540), as PX4 SITL's onboard instance;
- commander ``Commander`` (PX4's modes, COM_OF_LOSS_T failsafe, land detector), onboard loops
  ``failure_detector.Px4Onboard`` (PX4's rate, attitude and position controllers, with its failure
  injection and failure detector), parameters
  ``Params.px4`` (PX4's names, integers bytewise);
- HEARTBEAT autopilot MAV_AUTOPILOT_PX4, custom_mode PX4's main/sub mode;
- setpoints: SET_ATTITUDE_TARGET, SET_ACTUATOR_CONTROL_TARGET, and SET_POSITION_TARGET_LOCAL_NED
  / _GLOBAL_INT as PX4 v1.15's mavlink_receiver takes them (``px4_setpoints``), flown by PX4's
  position control (``onboard``);
- the offboard link's default rates are PX4's MAVLINK_MODE_ONBOARD ones (``OFFBOARD_STREAMS``),
  with POSITION_TARGET_LOCAL_NED at 10 Hz (1 Hz on the ground-station link) as PX4 v1.15's
  mavlink_main.cpp configures its onboard (normal) mode;
- AUTOPILOT_VERSION claims what is implemented: MAVLink 2, COMMAND_INT, SET_ATTITUDE_TARGET,
  SET_POSITION_TARGET_LOCAL_NED, SET_POSITION_TARGET_GLOBAL_INT, MISSION_INT (missions are
  stored, ``missions``; flown in AUTO.MISSION by PX4's position control, ``mission_mode``, or
  by ``gvac offboard --mission``), PARAM_ENCODE_BYTEWISE
  (no FTP: this SITL NAKs every FTP request);
- beyond arm / take-off / land / RTL, the commands MAVSDK's Action plugin sends to PX4:
  MAV_CMD_DO_REPOSITION (goto: Hold at that place) and MAV_CMD_DO_ORBIT, and the geofence
  uploaded with the mission protocol enforced with GF_ACTION (``px4_commands``, ``orbit``,
  ``geofence``); ORBIT_EXECUTION_STATUS at 2 Hz while orbiting, as PX4 v1.15's mavlink_main.cpp
  streams it.
"""
from __future__ import annotations

from mavlink_bridge.link import mavlink2 as mavlink
from mavlink_bridge.messages import px4_custom_mode, px4_sw_version

from sitl_plant.autopilot.commander import OFFBOARD
from sitl_plant.autopilot.endpoint import UdpEndpoint
from sitl_plant.autopilot.failure_detector import Px4Onboard
from sitl_plant.autopilot.intake import Intake
from sitl_plant.autopilot.mission_mode import item_reached_encode, mission_current_encode
from sitl_plant.autopilot.missions import PX4_RULES
from sitl_plant.autopilot.params import Params
from sitl_plant.autopilot.personality import Personality
from sitl_plant.autopilot.px4_commands import (
    MISSION, Px4Commander, Px4OnboardLoops, command_handlers, command_params, orbit_status_encode)
from sitl_plant.autopilot.px4_setpoints import decode_global_int, decode_local_ned
from sitl_plant.autopilot.streams import GCS_STREAMS, OFFBOARD_STREAMS

_TARGET = mavlink.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED
_ORBIT = mavlink.MAVLINK_MSG_ID_ORBIT_EXECUTION_STATUS
# MISSION_CURRENT on mavlink_mission.cpp's slow rate (decision: 2 Hz), MISSION_ITEM_REACHED repeated
# after an item (both sent only with a mission stored / an item reached)
_MCUR, _MREACHED = mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM_REACHED
_MISSION_RATES = {_MCUR: 2.0, _MREACHED: 5.0}

# PX4 v1.13.3 (FIRMWARE_VERSION_TYPE_OFFICIAL): the last PX4 that takes SET_ACTUATOR_CONTROL_TARGET,
# which this SITL takes (v1.14 removed it); another version is reported with gvac sitl --px4-version
PX4_DEFAULT_VERSION = (1, 13, 3)


PX4_VERSION = px4_sw_version(*PX4_DEFAULT_VERSION)
PX4_UID = 0x4756414300000001


class _Px4Loops(Px4Onboard, Px4OnboardLoops):
    """PX4's onboard loops: failure injection and the failure detector (``failure_detector``),
    and the commander's tasks, Hold at a place and Orbit, flown in their modes (``px4_commands``)."""


class Px4Personality(Personality):
    name = "px4"
    offboard_streams = {**OFFBOARD_STREAMS, _TARGET: 10.0, _ORBIT: 2.0, **_MISSION_RATES}
    gcs_streams = {**GCS_STREAMS, _TARGET: 1.0, _ORBIT: 2.0, **_MISSION_RATES}
    mission_rules = PX4_RULES

    def __init__(self, version: tuple[int, int, int] = PX4_DEFAULT_VERSION,
                 home: tuple[float, float, float] = (47.397742, 8.545594, 488.0)):
        self.flight_sw_version = px4_sw_version(*version)    # what AUTOPILOT_VERSION reports
        self.home = home
        self.missions = None                 # the mission protocol's lists, once they exist

    @classmethod
    def from_options(cls, options) -> "Px4Personality":
        return cls(options.px4_version, options.home)

    def missions_ready(self, missions) -> None:
        self.missions = missions

    def _fence_items(self) -> list:
        return self.missions.lists[mavlink.MAV_MISSION_TYPE_FENCE] if self.missions is not None else []

    def links(self, options, ids: tuple, stamps: dict) -> list:
        return [UdpEndpoint("offboard", options.offboard_local_port, options.offboard_remote,
                            self.offboard_streams, *ids, 0, stamps)]

    def commander(self, settings, hooks: dict):
        return Px4Commander(settings, self.home, self._fence_items, lambda: self.missions, **hooks)

    def onboard(self, plant, gains, commander):
        return _Px4Loops(plant, gains, commander, self.home)

    def params(self, commander, onboard, system_id: int):
        return Params(Params.px4(commander, onboard, system_id).defs + onboard.param_defs()
                      + command_params(commander))

    def command_handlers(self, server, link, msg) -> dict:
        return command_handlers(server.commander, msg, lambda: server.plant.landed)

    def telemetry_encoders(self, telemetry) -> dict:
        c = telemetry.commander
        return {_ORBIT: lambda mav: orbit_status_encode(mav, telemetry._t_us(), c),
                _MCUR: lambda mav: mission_current_encode(mav, self.missions, c.mission_run, c.mode == MISSION),
                _MREACHED: lambda mav: item_reached_encode(mav, c.mission_run, c.now())}

    def lockstep_now(self, commander) -> bool:
        """Lockstep waits for the offboard partner's setpoints except while PX4 flies the vehicle
        itself (armed in a mode of its own: AUTO.LAND, Hold, RTL, a mission): there no setpoint
        is used, and a controller that stops sending them once it has asked for a land is no
        silent partner (it drew "Lockstep partner silent" at every landing, and a fleet of 50
        stalled there); the pacing is real time. Disarmed it waits: a run starts at the
        partner's first setpoint."""
        return not (commander.armed and commander.mode != OFFBOARD)

    def intake(self, counters, options, limits, commander):
        """PX4's intake, with the position targets: BODY_NED rotated by the attitude of the
        vehicle when the message arrives, GLOBAL_INT projected about home."""
        targets = {"SET_POSITION_TARGET_LOCAL_NED": lambda m: decode_local_ned(m, commander.where().q_ned_frd),
                   "SET_POSITION_TARGET_GLOBAL_INT": lambda m: decode_global_int(m, options.home)}
        return Intake(counters, options.system_id, options.component_id, limits, position_targets=targets)

    def heartbeat(self, mav, c):
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if c.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if c.failsafe:
            status = mavlink.MAV_STATE_CRITICAL
        else:
            status = mavlink.MAV_STATE_ACTIVE if c.armed else mavlink.MAV_STATE_STANDBY
        return mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, base,
                                    px4_custom_mode(*c.mode), status)

    def autopilot_version(self, mav):
        caps = (mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
        return mav.autopilot_version_encode(caps, self.flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8,
                                            [0] * 8, 0, 0, PX4_UID, [0] * 18)

    def set_mode_message(self, commander, msg) -> int:
        """PX4 takes SET_MODE too: custom_mode's bytes 2 and 3 are the main and sub mode."""
        return commander.request_mode(float(msg.base_mode), float((msg.custom_mode >> 16) & 0xFF),
                                      float((msg.custom_mode >> 24) & 0xFF))

    def describe(self, links: list, options) -> str:
        return (f"offboard link udp 127.0.0.1:{links[0].local_port()}"
                f" → {options.offboard_remote[0]}:{options.offboard_remote[1]}")
