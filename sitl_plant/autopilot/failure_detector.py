"""PX4 v1.15's failure detector and what the commander does on its trigger, and the PX4
personality's onboard loops with it and with failure injection (docs/faults.md).

FailureDetector.cpp (src/modules/commander/failure_detector): while PX4's attitude controller
runs (vehicle_control_mode.flag_control_attitude_enabled: the position modes, hold, land,
take-off, offboard attitude or position; not offboard body rates nor thrust and torque, where
it clears its flags) |roll| > FD_FAIL_R or |pitch| > FD_FAIL_P (60°, Euler angles) held for
FD_FAIL_R_TTRI / FD_FAIL_P_TTRI (0.3 s; a hysteresis: on after the time, off at once) sets the
roll / pitch flag. The failsafe (src/modules/commander/failsafe/failsafe.cpp) then, while
armed: within COM_SPOOLUP_TIME + COM_LKDOWN_TKO (1 s + 3 s) of arming, disarms; else, with
CBRK_FLIGHTTERM ≠ 121212, terminates the flight (here: the motors stopped, the vehicle
falls; PX4 keeps it armed with its outputs at their failsafe values); else (the default)
only warns. Flags and actions are judged at each physics step on the true attitude (the
SITL's estimator is the truth)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from flight_common import frames
from mavlink_bridge.link import mavlink2 as mavlink

from sitl_plant.autopilot.onboard import OnboardLoops
from sitl_plant.autopilot.params import INT32, REAL32, ParamDef
from sitl_plant.autopilot.sim_faults import Px4FaultSettings, WireFaults, inject_failure, px4_defs

CBRK_FLIGHTTERM_KEY = 121212


@dataclass
class FdSettings:
    fail_r_deg: float = 60.0         # FD_FAIL_R (0: off)
    fail_p_deg: float = 60.0         # FD_FAIL_P
    fail_r_ttri_s: float = 0.3       # FD_FAIL_R_TTRI
    fail_p_ttri_s: float = 0.3       # FD_FAIL_P_TTRI
    lkdown_tko_s: float = 3.0        # COM_LKDOWN_TKO
    spoolup_s: float = 1.0           # COM_SPOOLUP_TIME
    cbrk_flightterm: int = CBRK_FLIGHTTERM_KEY     # CBRK_FLIGHTTERM: termination off by default


class FailureDetector:
    """The roll and pitch flags (``update``) and the action on a new trigger (``action``)."""

    def __init__(self, settings: FdSettings):
        self.s = settings
        self.since = [None, None]            # when |roll|, |pitch| went beyond
        self.flags = [False, False]

    def update(self, t: float, attitude_control: bool, roll: float, pitch: float) -> bool:
        """The flags at t; True when one has just come on."""
        s = self.s
        limits = ((s.fail_r_deg, s.fail_r_ttri_s), (s.fail_p_deg, s.fail_p_ttri_s))
        before = any(self.flags)
        for i, (angle, (deg, ttri)) in enumerate(zip((roll, pitch), limits)):
            lim = abs(math.radians(deg))
            beyond = attitude_control and lim > 0.0 and abs(angle) > lim
            if not beyond:
                self.since[i], self.flags[i] = None, False
                continue
            self.since[i] = t if self.since[i] is None else self.since[i]
            self.flags[i] = t - self.since[i] >= ttri - 1e-9
        return any(self.flags) and not before

    def action(self, t: float, armed_at: float) -> str:
        """"disarm", "terminate" or "warn", as the failsafe acts on the trigger at t."""
        s = self.s
        if t < armed_at + s.spoolup_s + s.lkdown_tko_s:
            return "disarm"
        return "terminate" if s.cbrk_flightterm != CBRK_FLIGHTTERM_KEY else "warn"


def fd_defs(s: FdSettings) -> list[ParamDef]:
    def field(name, kind=float):
        return (lambda: getattr(s, name), lambda v: setattr(s, name, kind(v)))
    return [ParamDef("FD_FAIL_R", INT32, 0, 180, *field("fail_r_deg")),
            ParamDef("FD_FAIL_P", INT32, 0, 180, *field("fail_p_deg")),
            ParamDef("FD_FAIL_R_TTRI", REAL32, 0.02, 5.0, *field("fail_r_ttri_s")),
            ParamDef("FD_FAIL_P_TTRI", REAL32, 0.02, 5.0, *field("fail_p_ttri_s")),
            ParamDef("COM_LKDOWN_TKO", REAL32, -1.0, 5.0, *field("lkdown_tko_s")),
            ParamDef("COM_SPOOLUP_TIME", REAL32, 0.0, 30.0, *field("spoolup_s")),
            ParamDef("CBRK_FLIGHTTERM", INT32, 0, CBRK_FLIGHTTERM_KEY, *field("cbrk_flightterm", int))]


TEXTS = {"disarm": "Critical failure detected: lockdown", "terminate": "Critical failure detected: terminate flight",
         "warn": "Critical failure detected"}


class Px4Onboard(OnboardLoops):
    """PX4's onboard loops, with failure injection on the plant and the failure detector."""

    def __init__(self, plant, gains, commander, home=(0.0, 0.0, 0.0)):
        super().__init__(plant, gains, commander)
        self.wire = WireFaults.install(plant, home)
        self.fault_settings, self.fd_settings = Px4FaultSettings(), FdSettings()
        self.detector = FailureDetector(self.fd_settings)
        self.armed_at, self.terminated, self._seen_arm = None, False, commander.arm_count

    def param_defs(self) -> list[ParamDef]:
        return px4_defs(self.fault_settings) + fd_defs(self.fd_settings)

    def inject_failure(self, p) -> int:
        return inject_failure(self.wire, self.fault_settings, p, self.commander.text)

    def control(self, setpoint) -> None:
        c, p = self.commander, self.plant
        if c.arm_count != self._seen_arm:          # a new arming: its time, no termination
            self._seen_arm, self.armed_at, self.terminated = c.arm_count, p.t, False
        self.watch()
        if self.terminated and c.armed:
            p.command_rotors([0.0] * 4)            # flight termination: the motors stop
            self.applied_q = None
            return
        super().control(setpoint)

    def watch(self) -> None:
        """The failure detector on the attitude after the last step (the loop that flew it)."""
        c, p = self.commander, self.plant
        active = c.armed and self.applied_q is not None and not self.terminated
        roll, pitch, _ = frames.quat_to_euler(p.true_state().q_ned_frd)
        if not self.detector.update(p.t, active, roll, pitch) or not c.armed:
            return
        act = self.detector.action(p.t, self.armed_at if self.armed_at is not None else p.t)
        if act == "disarm":
            c.disarm(TEXTS[act])
        else:
            c.text(mavlink.MAV_SEVERITY_EMERGENCY if act == "terminate" else mavlink.MAV_SEVERITY_CRITICAL,
                   TEXTS[act])
            self.terminated = act == "terminate"
