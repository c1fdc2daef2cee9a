"""ArduCopter's crash check (ArduCopter/crash_check.cpp, Copter 4.5), and the ArduCopter
personality's onboard loops with it and with the SITL's fault parameters (docs/faults.md).

Copter::crash_check, at the main loop rate: nothing while disarmed, landed (land_complete),
FS_CRASH_CHECK = 0, or in ACRO (or FLIP); nothing while the earth-frame acceleration, gravity
taken off and low-passed at 1 Hz (land_accel_ef_filter, LAND_DETECTOR_ACCEL_LPF_CUTOFF), is
3 m/s² or more (CRASH_CHECK_ACCEL_MAX: a falling vehicle is not crashed yet); otherwise an
attitude error (AC_AttitudeControl::get_att_error_angle_deg: the angle between the target's
and the vehicle's thrust axes) above 30° (CRASH_CHECK_ANGLE_DEVIATION_DEG) for 2 s
(CRASH_CHECK_TRIGGER_SEC) disarms, saying "Crash: Disarming: AngErr=…>30, Accel=…<3.0"
(MAV_SEVERITY_EMERGENCY). Here the check runs at each physics step on the true state (the
SITL's estimator is the truth), the target the attitude controller flew the last step
(``onboard.applied_q``); land_complete is the commander's landed-after-flying or the plant
on the ground before any flight."""
from __future__ import annotations

import math

from flight_common import frames
from mavlink_bridge.link import mavlink2 as mavlink

from sitl_plant.autopilot.ardu_loops import ArduOnboard
from sitl_plant.autopilot.ardupilot import ACRO
from sitl_plant.autopilot.params import INT8, ParamDef
from sitl_plant.autopilot.sim_faults import WireFaults, ardupilot_defs

ANGLE_DEVIATION_DEG = 30.0
TRIGGER_S = 2.0
ACCEL_MAX_MPS2 = 3.0
ACCEL_LPF_HZ = 1.0


def thrust_axis_angle(q, q_target) -> float:
    """The angle [rad] between the body z axes (the thrust's) of two attitudes."""
    ra, rb = frames.quat_to_rotmat(q), frames.quat_to_rotmat(q_target)
    dot = sum(ra[i][2] * rb[i][2] for i in range(3))        # third columns: body z in NED
    return math.acos(min(max(dot, -1.0), 1.0))


class CrashCheck:
    """``step(t, dt, checking, v_ned, angle_err_rad)``: True when it is time to disarm."""

    def __init__(self):
        self.enabled = 1                      # FS_CRASH_CHECK
        self.accel = (0.0, 0.0, 0.0)          # land_accel_ef_filter [m/s²]
        self.v_prev: tuple | None = None
        self.since: float | None = None
        self.last = (0.0, 0.0)                # (angle error [deg], filtered accel) at the trigger

    def step(self, t: float, dt: float, checking: bool, v_ned, angle_err_rad: float) -> bool:
        if self.v_prev is not None:
            alpha = dt / (dt + 1.0 / (2.0 * math.pi * ACCEL_LPF_HZ))
            raw = tuple((a - b) / dt for a, b in zip(v_ned, self.v_prev))
            self.accel = tuple(f + alpha * (r - f) for f, r in zip(self.accel, raw))
        self.v_prev = tuple(v_ned)
        acc, deg = math.sqrt(sum(a * a for a in self.accel)), math.degrees(angle_err_rad)
        if not checking or not self.enabled or acc >= ACCEL_MAX_MPS2 or not deg > ANGLE_DEVIATION_DEG:
            self.since = None
            return False
        self.since = t if self.since is None else self.since
        self.last = (deg, acc)
        return t - self.since >= TRIGGER_S - 1e-9


class ArduCopterOnboard(ArduOnboard):
    """ArduCopter's onboard loops with the SITL's SIM_* faults and the crash check."""

    def __init__(self, plant, gains, commander, home=(0.0, 0.0, 0.0)):
        super().__init__(plant, gains, commander)
        self.wire = WireFaults.install(plant, home)
        self.crash = CrashCheck()

    def param_defs(self) -> list[ParamDef]:
        cc = self.crash
        return ardupilot_defs(self.wire) + [
            ParamDef("FS_CRASH_CHECK", INT8, 0, 2, lambda: cc.enabled, lambda v: setattr(cc, "enabled", int(v)))]

    def control(self, setpoint) -> None:
        self.watch()
        super().control(setpoint)

    def watch(self) -> None:
        c, p = self.commander, self.plant
        s = p.true_state()
        land_complete = p.landed and (c.landed_since is not None or not c.airborne_since_arm)
        target = self.applied_q
        checking = c.armed and not land_complete and c.ardu_mode != ACRO and target is not None
        err = thrust_axis_angle(s.q_ned_frd, target) if target is not None else 0.0
        if self.crash.step(p.t, p.dt, checking, s.v_ned_mps, err):
            deg, acc = self.crash.last
            c.text(mavlink.MAV_SEVERITY_EMERGENCY,
                   f"Crash: Disarming: AngErr={deg:.0f}>{ANGLE_DEVIATION_DEG:.0f}, Accel={acc:.1f}<{ACCEL_MAX_MPS2:.1f}")
            c.disarm("Disarming motors")
            self.crash.since = None
