"""SIGINT or SIGTERM (a part of the offboard state machine's handlers): in the air, the
autopilot is asked for what ``--on-stop`` says (land, hold, none), its answer is reported and
the process exits 128 + the signal's number (130, 143) with the part flown; before or after the
flight, it stops at once. The signal handler only calls ``OffboardNode.request_stop``: the
machine takes the signal at its next turn. And the stop the vehicle forces: in SAFETY_LAND, a
vehicle beyond control is disarmed by force (``ControlWatch.uncontrolled``)."""
from __future__ import annotations

import signal

from mavlink_bridge.link import mavlink2 as mavlink

from gvac.offboard.commands import PendingCommand
from gvac.offboard.machine import Event, Phase
from gvac.offboard.supervise import FORCE_MAGIC

ARMED = (Phase.TAKEOFF_REQUESTED, Phase.CLIMBING, Phase.FLYING, Phase.LAND_REQUESTED)


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class StopHandlers:
    def _stop_sent(self) -> bool:
        """The --on-stop command has gone out at least once (or there is none to send)."""
        cur = self.cmds.current
        return self.cmds.idle or (cur is not None and cur.tries > 0)

    def _ask_on_stop(self, on_stop: str) -> None:
        self.cmds.clear()
        cmd = self.sequence.stop_request(on_stop)
        if cmd is not None:
            self.cmds.add(cmd)
        self.stop_outcome = "nothing asked (--on-stop none): the autopilot's failsafe takes over"

    def on_signal(self) -> bool:
        """The first signal: in the air, STOPPING with the ``--on-stop`` command (in
        LAND_REQUESTED the land in flight is the one awaited); elsewhere INTERRUPTED. A second
        one in STOPPING gives up waiting for the answer. True if the machine moved."""
        signum = self.stop_signals[-1]
        if self._signals_taken == len(self.stop_signals):
            return False
        self._signals_taken = len(self.stop_signals)
        name, phase, on_stop = _signal_name(signum), self.machine.phase, self.opt.on_stop
        if phase is Phase.STOPPING and not self._stop_sent():
            return False           # a repeat (systemd signals the whole group): the command goes out first
        if phase is Phase.STOPPING:
            self.machine.fire(Event.STOPPED, f"{self.machine.reason}: {name} again, not waiting for the answer")
        elif phase in (Phase.MODE_REQUESTED, Phase.ARMING) and self.autopilot_armed:
            self._ask_on_stop(on_stop)      # armed already (a take-over, or an arm whose ACK is late)
            self.machine.fire(Event.SIGNAL_ARMED, f"{name} while armed: asking the autopilot for its "
                              f"{on_stop}" if on_stop != "none" else f"{name} while armed", 128 + signum)
        elif phase in ARMED:
            if phase is not Phase.LAND_REQUESTED:
                self._ask_on_stop(on_stop)
            self.stop_outcome = "nothing asked (--on-stop none): the autopilot's failsafe takes over"
            what = "nothing" if on_stop == "none" else f"its {on_stop}"
            self.machine.fire(Event.SIGNAL, f"{name} in flight: asking the autopilot for {what}", 128 + signum)
        elif phase in (Phase.LANDING, Phase.SAFETY_LAND):
            self.machine.fire(Event.SIGNAL, f"{name}: stopped while the autopilot lands", 128 + signum)
        else:
            self.machine.fire(Event.SIGNAL, f"{name}: stopped before the flight", 128 + signum)
        return True

    def accepted_stop(self) -> None:
        self.machine.fire(Event.STOPPED, f"{self.machine.reason}: accepted")

    def sample_stopping(self, state) -> None:
        """The law goes on (not logged) until the autopilot takes over; nothing before it flew."""
        if self.t_start is not None:
            self._fly(state, state.time_s - self.t_start, False)

    def sample_safety_land(self, state) -> None:
        """The autopilot's land (or, without its ACK, its offboard-loss failsafe); a forced disarm
        if the vehicle goes on to tumble, turn over or fall spinning (a land cannot help)."""
        why = None if self.control_watch.kill else self.control_watch.uncontrolled(state)
        if why is not None and self.control_watch.kill:
            self._force_disarm()
            self.say(f"[offboard] {why}: forced a disarm")

    def _force_disarm(self) -> None:
        """Before anything in flight (a land's ACK is then not the disarm's)."""
        self.cmds.clear()
        self.cmds.add(PendingCommand(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0.0, FORCE_MAGIC], "forced disarm"))
