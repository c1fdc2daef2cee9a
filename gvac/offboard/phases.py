"""The offboard state machine's handlers (a part of ``OffboardNode``): one per phase for each
telemetry sample (``ON_SAMPLE``), one per phase for an accepted command (``ON_ACCEPTED``), and
the message dispatch and link supervision they share. A handler fires an event; the next phase
is the table's (``gvac.offboard.machine.TRANSITIONS``), never set here.
"""
from __future__ import annotations

import gc
import math
import time

from mavlink_bridge.link import mavlink2 as mavlink
from mavlink_bridge.messages import InvalidMessage
from flight_common.types import VehicleState

from gvac.common.metrics import RowLog, log_row
from gvac.common.scenario import start_altitude_m
import gvac.offboard.ardupilot as ardu
from gvac.offboard.commands import PendingCommand
from gvac.offboard.machine import Event, Phase
from gvac.offboard.start import OffboardError
from gvac.offboard.stop import ARMED as _ARMED, StopHandlers
from gvac.offboard.sources import EXIT_SECOND_SOURCE
from gvac.offboard.supervise import control_errors, needed_rate_hz
from gvac.offboard.mission_flight import take_mission
from gvac.offboard.takeover import EXIT_REFUSED

STATE_KINDS = ("ATTITUDE_QUATERNION", "LOCAL_POSITION_NED")
RESULT_NAMES = {v: k for k, v in vars(mavlink).items() if k.startswith("MAV_RESULT_") and isinstance(v, int)}
# PX4 v1.14's onboard-link defaults (mavlink_main.cpp, MAVLINK_MODE_ONBOARD; as the SITL's
# sitl_plant/autopilot/streams.py OFFBOARD_STREAMS): what is flown when our request is refused
DEFAULT_STREAMS = "ATTITUDE_QUATERNION 50 Hz, LOCAL_POSITION_NED 30 Hz"
SURVEY_REFUSALS = {EXIT_REFUSED: Event.REFUSED, 2: Event.BAD_SETUP, EXIT_SECOND_SOURCE: Event.SECOND_SOURCE}
# a rival here refuses a start from the ground (not a take-over, not once armed: the flight goes on)
BEFORE_ARMING = (Phase.STREAMS, Phase.PRESTREAM, Phase.MODE_REQUESTED, Phase.ARMING)


class PhaseHandlers(StopHandlers):
    # ------------------------------------------------------------ before the link loop
    def on_waiting(self) -> None:
        try:
            found = self.wait_heartbeat()
        except OffboardError as e:
            self.machine.fire(Event.NO_HEARTBEAT, str(e))
            return
        if found:
            self.machine.fire(Event.HEARTBEAT)

    def on_survey(self) -> None:
        """The sequence looks at the vehicle (a refusal ends it); then the streams are asked for."""
        try:
            event = self.sequence.survey()
            self.check_sole()                # ArduPilot's parameter exchange reads the link too
        except OffboardError as e:
            if self.sources.rival is not None:
                e = OffboardError(self.sources.refusal(self.opt.connect), EXIT_SECOND_SOURCE)
            self.machine.fire(SURVEY_REFUSALS.get(e.code, Event.COMMAND_FAILED), str(e))
            return
        if self.stop_signals:
            return                           # the run loop takes the signal: nothing was sent
        self.takeover = event is Event.TAKEOVER
        if self.opt.mission and not take_mission(self):
            return
        self.takeoff_m = ardu.takeoff_altitude(start_altitude_m(self.scenario) if self.mission is None
                                               else -self.mission.legs[0].target_ned_m[2])
        self.t_start = self.t_land = self.prestream_from = None
        self.z_armed, self.t_takeoff = 0.0, math.inf
        self.wall, self.wall0, self.measured_rate_hz = math.nan, time.perf_counter(), None
        for mid, name, refused in self._streams():
            self.cmds.add(PendingCommand(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [mid, 1e6 / self.control_rate_hz],
                                         f"stream {name}", refused))
        # a real-time loop: move what exists now out of the collector's way, collect rarely
        gc.freeze()
        gc.set_threshold(50_000, 50, 100)
        self.machine.fire(event)

    def _streams(self):
        def refused(name):
            return lambda why: self.say(f"[offboard] stream {name}: {why}; flying with what the autopilot "
                                        f"streams by default (PX4 onboard link: {DEFAULT_STREAMS}) if the "
                                        "rate measured in the pre-stream suffices")
        out = [(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, "LOCAL_POSITION_NED", refused("LOCAL_POSITION_NED")),
               (mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, "ATTITUDE_QUATERNION", refused("ATTITUDE_QUATERNION"))]
        if self.report.enabled:
            out.append((mavlink.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, "ACTUATOR_OUTPUT_STATUS", self.report.refused))
        return out

    # ------------------------------------------------------------ the link loop
    def cycle(self) -> None:
        """One turn: heartbeat and TIMESYNC out, the command in flight (re)sent, one message in."""
        if self._clock_steps():
            return
        self.heartbeat.tick()
        self.delay.tick()
        expired = self.cmds.tick(self.conn, self.target)
        if expired is not None:
            self._refused(expired, f"no COMMAND_ACK within {self.opt.command_deadline_s:g} s "
                                   f"({expired.tries} tries)")
            return
        msg = self._recv(0.05)
        # stale: no new state for the timeout, whatever else still arrives (heartbeats);
        # judged only when nothing is waiting, so that a process that was not scheduled
        # for a while reads its backlog of fresh telemetry before it judges
        if (msg is None or (msg.get_type() not in STATE_KINDS and not self.link.backlog())) and self._link_lost():
            return
        if msg is not None:
            self.dispatch(msg)

    def _clock_steps(self) -> bool:
        """The steps the clock takes, not a sample: the streams set; a pre-stream whose
        telemetry time does not advance ends after ``prestream_deadline_s``; a signal; the
        end of STOPPING without a command."""
        phase = self.machine.phase
        if self.stop_signals and self.on_signal():
            return True
        if self.sources.rival is not None and phase in BEFORE_ARMING and not (self.takeover or self.autopilot_armed):
            self.machine.fire(Event.SECOND_SOURCE, self.sources.refusal(self.opt.connect))
            return True
        if phase is Phase.STOPPING and self.cmds.idle:
            self.machine.fire(Event.STOPPED, f"{self.machine.reason}: {self.stop_outcome}")
            return True
        if phase is Phase.STREAMS and self.cmds.idle:
            self._streams_set()
            return True
        if phase is Phase.PRESTREAM and self.clock() - self.prestream_clock0 > self.opt.prestream_deadline_s:
            self._prestreamed()
            return True
        return False

    def _link_lost(self) -> bool:
        why = self.watch.link_lost()
        if why is not None:
            self.machine.fire(Event.LINK_LOST, why)
            return True
        why = self.watch.stale(self.assembler, self.delay.sync.realtime)
        if why is not None:
            self.machine.fire(Event.STALE, why)
            return True
        return False

    def dispatch(self, msg) -> None:
        kind = msg.get_type()
        if kind != "HEARTBEAT" and (msg.get_srcSystem(), msg.get_srcComponent()) != self.target:
            self.rx["wrong_source"] += 1         # another system or component: not ours
        elif kind == "COMMAND_ACK":
            self.on_ack(msg)
        elif kind == "TIMESYNC":
            self.delay.on_timesync(msg)
        elif kind == "STATUSTEXT":
            self.last_text = msg.text
            self.say(f"[offboard] autopilot says: {msg.text}")
        elif kind == "HEARTBEAT":
            self.on_heartbeat(msg)
        elif kind == "ACTUATOR_OUTPUT_STATUS":
            if self.report.enabled:
                self.report.take(msg)
        elif kind in STATE_KINDS:
            self.on_telemetry(msg)

    def on_ack(self, msg) -> None:
        cmd = self.cmds.take(msg)
        if cmd is None:
            return                               # another command's, or IN_PROGRESS
        if msg.result != mavlink.MAV_RESULT_ACCEPTED:
            why = f" ({self.last_text})" if self.last_text else ""
            self._refused(cmd, f"refused, {RESULT_NAMES.get(msg.result, msg.result)}{why}")
            return
        self.say(f"[offboard] {cmd.name}: accepted")
        handler = self.ON_ACCEPTED.get(self.machine.phase)
        if handler is not None:
            handler(self)

    def _refused(self, cmd, why: str) -> None:
        if cmd.on_refused is not None:
            cmd.on_refused(why)
        elif self.machine.phase is Phase.STOPPING:
            self.machine.fire(Event.STOPPED, f"{self.machine.reason}: {cmd.name} {why}")
        elif self.machine.phase is Phase.SAFETY_LAND:
            self.machine.fire(Event.LAND_REFUSED, f"{self.machine.reason}; {cmd.name}: {why}")
        else:
            self.machine.fire(Event.COMMAND_FAILED, f"{cmd.name}: {why}")

    def on_heartbeat(self, msg) -> None:
        if not (self.target and (msg.get_srcSystem(), msg.get_srcComponent()) == self.target
                and self.trusted(msg)):
            return
        self.autopilot_armed = armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        self.autopilot_mode = self.sequence.mode_of(msg)
        self.armed_seen |= armed
        phase, seq = self.machine.phase, self.sequence
        if self.armed_seen and not armed and phase is Phase.LANDING:
            self.machine.fire(Event.DISARMED)
        elif self.armed_seen and not armed and phase in _ARMED:
            self.machine.fire(Event.REBOOTED, "the autopilot disarmed during the flight (a reboot, or "
                                              "a pilot's kill switch): stopped commanding")
        elif phase is Phase.FLYING and not seq.in_flight_mode(self.autopilot_mode):
            self.machine.fire(Event.MODE_TAKEN, f"autopilot left {seq.mode_name} during the flight "
                                                f"({self.last_text}): stopped commanding, it has the vehicle")

    def on_telemetry(self, msg) -> None:
        why = self.reboot_watch.check(self.assembler, msg)
        if why is not None:
            self.machine.fire(Event.REBOOTED, why)
            return
        try:
            state = self.assembler.add(msg)
        except InvalidMessage as e:
            self.rx["invalid_telemetry"] += 1
            if self.rx["invalid_telemetry"] <= 5:
                self.say(f"[offboard] telemetry dropped: {e}")
            why = self.watch.implausible(self.assembler)
            if why is not None:
                self.machine.fire(Event.STALE, why)
            return
        if state is None:
            if self.assembler.repeated and self.last_setpoint is not None:
                self.conn.mav.send(self.last_setpoint)     # lockstep beacon: answer again
                self.watch.telemetry.heard()
            return
        self.watch.telemetry.heard()
        self._q, self._z = state.q_ned_frd, state.p_ned_m[2]
        self.arrived_ns = time.monotonic_ns()
        self.horizon = self.delay.horizon_s(state.time_s, self.arrived_ns)
        if self.predictor is not None:
            self.horizon = self.predictor.horizon(self.horizon)   # one horizon for state, reference, record
        self.ON_SAMPLE[self.machine.phase](self, state)     # one telemetry sample → one setpoint

    # ------------------------------------------------------------ per phase: a sample
    def _bridge(self, state) -> None:
        if self.sequence.sends_before_mode:   # an idle stream for OFFBOARD to find (PX4)
            self.send_setpoint(state.time_s, *self.bridge)

    def sample_streams(self, state) -> None:
        self._bridge(state)

    def _streams_set(self) -> None:
        """Every stream request answered, refused or given up: on to the pre-stream."""
        if self.sequence.starts_in_mode():
            self.machine.fire(Event.IN_MODE)      # in OFFBOARD already: the law at the next sample
            return
        self.prestream_from, self.prestream_clock0 = None, self.clock()
        self.meter.reset()
        self.machine.fire(Event.STREAMS_SET)

    def sample_prestream(self, state) -> None:
        self._bridge(state)
        self.meter.add(state.time_s)
        if self.prestream_from is None:
            self.prestream_from = state.time_s
        if state.time_s - self.prestream_from >= self.opt.prestream_s:
            self._prestreamed()

    def _prestreamed(self) -> None:
        """The rate rule (``gvac.offboard.supervise``) on what the pre-stream received."""
        rate = self.measured_rate_hz = self.meter.rate_hz()
        need = needed_rate_hz(getattr(self.ctrl, "params", None), self.control_rate_hz)
        if rate < need:
            self.machine.fire(Event.RATE_LOW, (
                f"telemetry rate {rate:.1f} states/s measured in the pre-stream ({self.meter.n} states), "
                f"below the {need:.1f} the controller needs (1/dt_max_s, and half the "
                f"{self.control_rate_hz:g} Hz control rate): not flying; ask for a faster stream or a "
                "lower --control-rate"))
            return
        self.say(f"[offboard] telemetry: {rate:.1f} states/s (needs {need:.1f})")
        self.cmds.add(self.sequence.mode_request())
        self.machine.fire(Event.PRESTREAMED)

    def sample_waiting_ack(self, state) -> None:
        self._bridge(state)

    def sample_takeoff(self, state) -> None:
        if state.time_s - self.t_takeoff > ardu.TAKEOFF_TIMEOUT_S:
            self.machine.fire(Event.TIMEOUT, f"ArduPilot: not steady at {self.takeoff_m:g} m "
                                             f"{ardu.TAKEOFF_TIMEOUT_S:g} s after NAV_TAKEOFF")
        elif self.machine.phase is Phase.CLIMBING and ardu.steady_at(state, self.takeoff_m, self.z_armed):
            self.machine.fire(Event.AT_ALTITUDE)   # ArduPilot: the law takes over the hover
            self.sample_flying(state)

    def sample_flying(self, state) -> None:
        if self.t_start is None:
            self._start_law(state)
        t = state.time_s - self.t_start
        if t >= self.scenario.duration_s - 1e-9:
            self.wall = time.perf_counter() - self.wall0
            self.cmds.add(self.sequence.land_request())
            self.machine.fire(Event.SCENARIO_DONE)    # fly the last reference until the land
            self.t_land = state.time_s
        self._fly(state, t, self.machine.phase is Phase.FLYING)

    def sample_land_requested(self, state) -> None:
        self._fly(state, state.time_s - self.t_start, False)

    def sample_landing(self, state) -> None:
        if state.time_s - self.t_land > self.opt.land_timeout_s:
            self.machine.fire(Event.TIMEOUT, f"not disarmed {self.opt.land_timeout_s:.0f} s after NAV_LAND")

    def _start_law(self, state) -> None:
        self.t_start = state.time_s
        self.rows = RowLog(self.opt.log_csv)        # a flight: its log from here
        self.ctrl.reset()
        self.held_seen = 0
        here = None
        if self.sequence.joins_from_state():   # from where the vehicle is: filters at its rates, reference joining
            here = VehicleState(0.0, state.p_ned_m, state.v_ned_mps, state.q_ned_frd, state.omega_frd_radps)
            if hasattr(self.ctrl, "start_from"):
                self.ctrl.start_from(here)
        self.reference.start(here, self.opt.join_s)
        if self.predictor is not None:
            self.predictor.reset(self.bridge[0])       # the thrust held until now
        self.wall0 = time.perf_counter()
        self.say(f"[offboard] flying the scenario from t={self.t_start:.3f} s")

    def _fly(self, state, t: float, log: bool) -> None:
        dur, horizon = self.scenario.duration_s, self.horizon
        if self.mission is not None:
            self.mission.observe(t, state.p_ned_m)
        shifted = VehicleState(t, state.p_ned_m, state.v_ned_mps, state.q_ned_frd, state.omega_frd_radps)
        if self.predictor is None or horizon <= 0.0:
            law = self.reference.law(shifted, min(t, dur))
            c, status = self._update(shifted, law)
        else:
            ahead = self.predictor.predict(shifted, horizon)
            law = self.reference.law(ahead, min(t + horizon, dur))
            c, status = self._update(ahead, law)
            self.predictor.record(t + horizon, c.thrust_n, c.torque_frd_nm, c.rates_frd_radps)
        finite = self.send_setpoint(state.time_s, c.thrust_n, c.torque_frd_nm, c.rates_frd_radps)
        # the law holds its last finite command itself (ControllerStatus.nonfinite_held): a step
        # it held is a non-finite step here too, or a dead law would fly its last torque forever
        held = getattr(status, "nonfinite_held", 0)
        finite = finite and held <= self.held_seen
        self.held_seen = held
        if self.law_watch.dead(finite, state.time_s):
            self._law_dead(f"the law's command was not finite for {self.law_watch.dead_s:g} s of telemetry")
            return
        self.delay.computed(self.arrived_ns)
        ref, path_ref = self.reference.logged(min(t, dur), law)
        lost = self.control_watch.uncontrolled(state)
        lost = lost or self.control_watch.lost(state.time_s, *control_errors(shifted, ref, path_ref))
        if lost is not None:
            self._law_dead(f"the law has lost the vehicle: {lost}")
        if log:
            self.delay.horizons.append(horizon)
            self.rows.append(log_row(t, ref, shifted, c, status, path_ref))

    def _law_dead(self, why: str) -> None:
        """The law cannot fly on (its command not finite, or the vehicle lost): stop flying it and
        ask the autopilot to land with its own controller (not a termination: it may still fly)."""
        if self.machine.phase is Phase.STOPPING:
            return                     # the guard holds the last good one until the answer
        if self.control_watch.kill:    # nobody can fly it: a forced disarm (both autopilots' way)
            self._force_disarm()
            self.machine.fire(Event.LAW_DEAD, f"{why}: stopped flying it; forced a disarm")
            return
        if self.cmds.idle:             # in LAND_REQUESTED the land is in flight already
            self.cmds.add(self.sequence.land_request())
        self.machine.fire(Event.LAW_DEAD, f"{why}: stopped flying it; asked the autopilot to land")

    # ------------------------------------------------------------ per phase: an accepted command
    def accepted_mode(self) -> None:
        event = self.sequence.after_mode()
        if event is Event.MODE_SET:
            self.cmds.add(PendingCommand(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], "arm"))
        self.machine.fire(event)

    def accepted_arm(self) -> None:
        event = self.sequence.after_arm()
        if event is Event.ARMED_ON_GROUND:     # the climb is judged from where it armed
            self.z_armed, self.t_takeoff = self._z, (self.assembler.last_stamp_ms or 0) / 1000.0
            self.cmds.add(self.sequence.takeoff_request())
        self.machine.fire(event)

    def accepted_takeoff(self) -> None:
        self.machine.fire(Event.TAKEOFF_ACCEPTED)

    def accepted_land(self) -> None:
        if self.machine.phase is Phase.SAFETY_LAND:
            what = "forced disarm" if self.control_watch.kill else "land"
            self.machine.fire(Event.LAND_ACCEPTED, f"{self.machine.reason}; the autopilot accepted its {what}")
        else:
            self.machine.fire(Event.LAND_ACCEPTED)

    ON_SAMPLE = {Phase.STREAMS: sample_streams, Phase.PRESTREAM: sample_prestream,
                 Phase.MODE_REQUESTED: sample_waiting_ack, Phase.ARMING: sample_waiting_ack,
                 Phase.TAKEOFF_REQUESTED: sample_takeoff, Phase.CLIMBING: sample_takeoff,
                 Phase.FLYING: sample_flying, Phase.LAND_REQUESTED: sample_land_requested,
                 Phase.LANDING: sample_landing, Phase.SAFETY_LAND: StopHandlers.sample_safety_land,
                 Phase.STOPPING: StopHandlers.sample_stopping}
    ON_ACCEPTED = {Phase.MODE_REQUESTED: accepted_mode, Phase.ARMING: accepted_arm,
                   Phase.TAKEOFF_REQUESTED: accepted_takeoff, Phase.LAND_REQUESTED: accepted_land,
                   Phase.SAFETY_LAND: accepted_land, Phase.STOPPING: StopHandlers.accepted_stop}
