"""The offboard controller process: GVAC against a MAVLink endpoint (a PX4 autopilot or our SITL).

A state machine (``gvac.offboard.machine``: the phases, the events, the one table of
transitions; drawn in docs/offboard.md). ``OffboardNode.run`` reads one message at a time and
hands it to the handler of the current phase (``gvac.offboard.phases``); the handlers fire
events, the table gives the next phase. The PX4 and ArduCopter start and land sequences are
two implementations of one interface (``gvac.offboard.sequences``); command retries
(``gvac.offboard.commands``), link and law supervision (``gvac.offboard.supervise``) and the
take-over (``gvac.offboard.takeover``) are parts the handlers call.

The PX4 offboard sequence: wait for the autopilot's HEARTBEAT; ask for ATTITUDE_QUATERNION
and LOCAL_POSITION_NED at the control rate (SET_MESSAGE_INTERVAL; refused or not ACKed: flown
with what the autopilot streams anyway, if the measured rate suffices); answer every
telemetry sample with a setpoint (idle until armed, so the stream is live before OFFBOARD is
asked for) and measure the rate received; switch to OFFBOARD; arm; fly the scenario; land
(NAV_LAND) and wait for the autopilot's disarm. Every command is checked against its
COMMAND_ACK, resent until a deadline.

The link's delay is measured (TIMESYNC, ``mavlink_bridge.timesync``) and, with
``delay_compensation: auto``, the law acts on the state predicted to the time its setpoint
takes effect (``gvac.law.predictor``). On the torque path GVAC is also told what the vehicle
delivered of its last setpoint, rebuilt from the motor outputs (``gvac.offboard.vehicle_report``).

Time for the law and the scenario comes only from the telemetry stamps. The injected clock
(monotonic seconds; ``time.monotonic`` in use) is used for link supervision alone: ACK
timeouts, a lost HEARTBEAT and stale telemetry, on which the process stops commanding, says
so and exits non-zero (the autopilot's failsafe takes over). The link is injected too
(``gvac.offboard.socketlink`` in use), so every transition is tested without sockets.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mavlink_bridge.link import HeartbeatSender, mavlink2 as mavlink
from mavlink_bridge.messages import Limits, StateAssembler, encode_rate_setpoint, encode_torque_setpoint
from flight_common.types import RateSetpoint, TorqueSetpoint
from flight_common.vehicle import VehicleParams

from gvac.law.controller import QuadrotorController
from gvac.law.params import vehicle_model
from gvac.law.predictor import DelayPredictor, delay_setting
from gvac.law.registry import AnyControllerParams, make_controller
from gvac.offboard.references import FlightReference
from gvac.common.metrics import RowLog, compute_metrics
from gvac.common.scenario import ScenarioParams
from gvac.offboard.commands import CommandQueue
from gvac.offboard.guard import SetpointGuard
from gvac.offboard.linkdelay import LinkDelay
from gvac.offboard.machine import Machine, Phase
from gvac.offboard.phases import PhaseHandlers
from gvac.offboard.sources import SourceLock
from gvac.offboard.start import OffboardError, StartSequence
from gvac.offboard.supervise import HEARTBEAT_LOST_S, ControlWatch, LawWatch, LinkWatch, RateMeter, RebootWatch
from gvac.offboard.takeover import Found
from gvac.offboard.vehicle_report import VehicleReport

# what this process reads; other telemetry is logged, not decoded
WANTED = frozenset({mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_COMMAND_ACK, mavlink.MAVLINK_MSG_ID_STATUSTEXT,
                    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                    mavlink.MAVLINK_MSG_ID_TIMESYNC, mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                    mavlink.MAVLINK_MSG_ID_ATTITUDE_TARGET, mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
                    mavlink.MAVLINK_MSG_ID_PARAM_VALUE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                    # --mission: the download (mission_client) and where home is
                    mavlink.MAVLINK_MSG_ID_MISSION_COUNT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT,
                    mavlink.MAVLINK_MSG_ID_MISSION_ACK, mavlink.MAVLINK_MSG_ID_HOME_POSITION})
MAX_CONTROL_RATE_HZ = 1000.0      # SET_ATTITUDE_TARGET's stamp is in ms: one sample per stamp
ON_STOP = ("land", "hold", "none")


@dataclass
class OffboardOptions:
    connect: str = "udpin:0.0.0.0:14540"
    output: str = "torque"                 # torque | rates
    heartbeat_timeout_s: float = 15.0      # wait this long for the first HEARTBEAT
    heartbeat_lost_s: float = HEARTBEAT_LOST_S   # then none for this long: the link is lost
    ack_timeout_s: float = 0.3             # resend a command not ACKed after this
    command_deadline_s: float = 10.0       # give up on a command after this
    timesync_period_s: float = 0.1         # TIMESYNC requests (10 Hz)
    takeover: bool = True                  # take over a vehicle found flying (gvac.offboard.takeover)
    survey_s: float = 1.0                  # look this long at what is found, at most
    join_s: float = 3.0                    # take-over: the reference joins the scenario's in this
    stale_timeout_s: float = 0.5           # no new telemetry for this long: stop
    prestream_s: float = 0.5               # telemetry time of setpoints before OFFBOARD
    prestream_deadline_s: float = 10.0     # the clock's: a pre-stream whose telemetry stands still
    land_timeout_s: float = 30.0           # telemetry time to wait for the disarm
    signing_key: bytes | None = None
    tlog: Path | None = None
    log_csv: Path | None = None            # the log, streamed here row by row (None: in memory)
    source_system: int = 255
    source_component: int = 191            # MAV_COMP_ID_ONBOARD_COMPUTER
    spin_s: float = 0.0                    # busy-wait for telemetry before sleeping (lockstep)
    state_dir: Path = Path.home() / ".local" / "state" / "gvac"   # ArduPilot: GUID_OPTIONS kept here
    ardupilot_controller: object = None    # flown instead when ArduPilot is found (none chosen)
    from_ground: bool = False              # ArduPilot: the law from the ground, no take-off hand-over
    mission: bool = False                  # fly the vehicle's mission (mission_flight), not the scenario's reference
    mission_speed_mps: float = 3.0         # the mission's speed limit (mission_flight: why not 5)
    on_stop: str = "land"                  # SIGINT/SIGTERM in flight: land | hold | none
    sysid: int | None = None               # fly this system id (None: the first autopilot heard)
    setpoints: str | None = None           # --setpoints URL: an upstream planner's link (gvac.offboard.setpoints)
    setpoints_timeout_s: float = 0.5       # its setpoints stale after this (PX4 COM_OF_LOSS_T's meaning)


@dataclass
class OffboardResult:
    log: np.ndarray
    metrics: dict


class OffboardNode(PhaseHandlers, StartSequence):
    def __init__(self, vehicle: VehicleParams, controller: AnyControllerParams, scenario: ScenarioParams,
                 options: OffboardOptions, control_rate_hz: float, log=print, link=None,
                 clock=time.monotonic, upstream_link=None):
        """``link``: the autopilot's link (None: a ``SocketLink`` to ``options.connect``);
        ``clock``: monotonic seconds, for link supervision only; ``upstream_link``: the
        planner's (None: a ``SocketUpstream`` to ``options.setpoints`` if given)."""
        self.opt = options
        self.scenario = scenario
        if control_rate_hz > MAX_CONTROL_RATE_HZ:
            raise ValueError(f"control rate {control_rate_hz:g} Hz: above {MAX_CONTROL_RATE_HZ:g} Hz "
                             "the setpoints' millisecond stamps (SET_ATTITUDE_TARGET.time_boot_ms) "
                             "cannot tell the samples apart")
        if options.on_stop not in ON_STOP:
            raise ValueError(f"--on-stop {options.on_stop!r}: expected one of {', '.join(ON_STOP)}")
        if options.sysid is not None and not 1 <= options.sysid <= 255:
            raise ValueError(f"--sysid {options.sysid}: a MAVLink system id is 1–255")
        self.control_rate_hz = control_rate_hz
        self.delay_setting = delay_setting(controller.delay_compensation)
        self.model = model = vehicle_model(vehicle)
        self.predictor = DelayPredictor(model, options.output) if self.delay_setting != 0.0 else None
        self.limits = Limits(vehicle.thrust_max_n, vehicle.torque_max_nm)
        self.hover_thrust_n = vehicle.mass_kg * vehicle.gravity_mps2    # level hover
        # before any socket: this also rejects an unknown output
        self.ctrl = make_controller(controller, model, options.output)
        self.upstream = self._upstream(upstream_link, log, clock)          # --setpoints, or None
        self.reference = FlightReference(scenario, controller, model, upstream=self.upstream)
        self.controller_params, self.mission = controller, None            # --mission: MissionProgress
        # what the vehicle delivered of the last setpoint (torque path, GVAC)
        self.report = VehicleReport(vehicle, options.output == "torque"
                                    and isinstance(self.ctrl, QuadrotorController), log)
        self.say = log
        self.clock = clock
        if link is None:
            from gvac.offboard.socketlink import SocketLink
            link = SocketLink(options, WANTED)
        self.link = self.conn = link           # ``conn.mav`` sends, for the parts that send
        self.rx = link.rx
        self._init_state()
        self.heartbeat = HeartbeatSender(link, clock=clock)
        self.delay = LinkDelay(link, self.delay_setting, options.timesync_period_s, clock=clock)
        self.guard = SetpointGuard(self.limits, say=log)
        self.watch = LinkWatch(options.stale_timeout_s, options.heartbeat_lost_s, clock)
        self.cmds = CommandQueue(options.ack_timeout_s, options.command_deadline_s, clock)

    def _init_state(self) -> None:
        self.target = None
        self.sources = SourceLock(self.opt.sysid, self.say, self.clock)
        self.version_msg = None                    # PX4's AUTOPILOT_VERSION, read in the survey
        self.found = Found()
        self.bridge = (0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))   # what is sent before the law
        self.assembler = StateAssembler()
        self.rows = RowLog(None)                   # log.csv is opened when the law starts
        self.last_setpoint = None
        self.last_text = ""
        self.armed_seen = False
        self.autopilot_armed = False
        self.autopilot_mode = (0, 0)
        self.ardupilot = False
        self.ardu = None
        self.sequence = None
        self.takeover = False
        self.machine = Machine(self.say)
        self.meter = RateMeter()
        self.law_watch = LawWatch()
        self.control_watch = ControlWatch()
        self.held_seen = 0                         # the law's own count of held commands, last seen
        self.reboot_watch = RebootWatch()
        self._q = (1.0, 0.0, 0.0, 0.0)             # the attitude of the sample being answered
        self._z = 0.0                              # and its z NED [m]
        self.wall, self.measured_rate_hz, self.t_start = float("nan"), None, None
        self.stop_signals: list[int] = []          # SIGINT/SIGTERM received (request_stop)
        self._signals_taken = 0
        self.stop_outcome = ""

    def _upstream(self, link, log, clock):
        """--setpoints: the planner's link read into the reference (None without it)."""
        if link is None and self.opt.setpoints is None:
            return None
        if self.opt.mission:
            raise ValueError("--setpoints with --mission: fly the one or the other")
        from gvac.offboard.setpoints import SetpointStream, SocketUpstream, check_timeout
        check_timeout(self.opt.setpoints_timeout_s)          # before any socket
        if link is None:
            link = SocketUpstream(self.opt.setpoints, self.opt.source_system, self.opt.source_component,
                                  self.opt.signing_key)
        return SetpointStream(link, self.opt.setpoints_timeout_s, log, lambda: self.target, clock)

    def request_stop(self, signum: int) -> None:
        """A signal handler's call: the machine takes it at its next turn (``on_signal``)."""
        self.stop_signals.append(signum)

    def _recv(self, timeout: float):
        """The next message of the vehicle's source (None after ``timeout``): every other source's
        is counted, named once and dropped here (``gvac.offboard.sources``), before any reader
        sees it. A trusted HEARTBEAT of the autopilot keeps the link alive, whoever reads it (the
        ArduPilot parameter exchange reads too)."""
        deadline = self.clock() + timeout
        while True:
            msg = self.link.recv(max(0.0, deadline - self.clock()))
            if msg is None or self.sources.admit(msg):
                break
            self.rx["wrong_source"] += 1      # as another component's (dispatch): not ours
            if self.clock() >= deadline:
                return None
        if msg is not None and self.target is not None and msg.get_type() == "HEARTBEAT" \
                and (msg.get_srcSystem(), msg.get_srcComponent()) == self.target and self.trusted(msg):
            self.watch.heartbeat.heard()
        return msg

    # ---------------------------------------------------------------- setpoints
    def send_setpoint(self, t_stamp: float, thrust_n: float, torque, rates) -> bool:
        """Send what the guard lets through; False if the command given was not finite."""
        safe = self.guard.check(thrust_n, torque, rates)
        finite = self.guard.run_non_finite == 0
        if safe is None:
            return finite
        thrust_n, torque, rates = safe
        if self.ardu is not None:             # what ArduCopter's angle boost will multiply
            thrust_n = self.ardu.thrust_to_send(thrust_n, self._q)
        if self.opt.output == "torque":
            sp = TorqueSetpoint(t_stamp, thrust_n, torque)
            msg = encode_torque_setpoint(self.conn.mav, sp, self.limits, self.target)
        else:
            sp = RateSetpoint(t_stamp, thrust_n, rates)
            msg = encode_rate_setpoint(self.conn.mav, sp, self.limits, self.target)
        self.conn.mav.send(msg)
        self.last_setpoint = msg
        self.report.sent(t_stamp)
        return finite

    def _update(self, state, ref):
        """The law's step; GVAC is told what the vehicle delivered of its last command."""
        if self.report.enabled:
            return self.ctrl.update(state, ref, self.report.delivered)
        return self.ctrl.update(state, ref)

    # ---------------------------------------------------------------- the flight
    def run(self) -> OffboardResult:
        """Fly until the machine ends: the result, or OffboardError (its exit status, why)."""
        m = self.machine
        while not m.done:
            if m.phase in (Phase.WAITING, Phase.SURVEY) and self.stop_signals:
                self.on_signal()
            elif m.phase is Phase.WAITING:
                self.on_waiting()
            elif m.phase is Phase.SURVEY:
                self.on_survey()
            else:
                self.cycle()
        if m.phase in (Phase.ABORTED, Phase.INTERRUPTED):
            raise OffboardError(m.reason, code=m.exit_code)
        self.say("[offboard] landed and disarmed")
        return self.result()

    def result(self) -> OffboardResult:
        scen = self.scenario
        log = self.rows.array()
        metrics = compute_metrics(log, duration_s=scen.duration_s, settle_after_s=scen.settle_after_s,
                                  faults=scen.faults)
        return OffboardResult(log, {"sim_time_s": scen.duration_s, "wall_time_s": self.wall,
                                    "rx": dict(self.rx), "tx": dict(self.guard.counts),
                                    "other_sources": dict(self.sources.counts),
                                    "link": self.delay.stats(), "settle_after_s": scen.settle_after_s,
                                    "control_rate_hz": self.control_rate_hz,
                                    "telemetry_rate_hz": self.measured_rate_hz, **metrics,
                                    **({"mission": self.mission.report()} if self.mission else {}),
                                    **({"setpoints": self.upstream.report()} if self.upstream else {})})

    def close(self) -> None:
        if self.sequence is not None:
            self.sequence.close(self.autopilot_armed)
        self.rows.close()
        self.link.close()
        if self.upstream is not None:
            self.upstream.close()
