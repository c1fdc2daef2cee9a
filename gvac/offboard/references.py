"""What the offboard process flies at a sample: the scenario's reference for the law, and what
the log records of it. Two kinds, as ``gvac.sim.flight`` flies them in process:
- the article's attitude references (``reference_at``), joined from the measured state when
  the law takes over a flying vehicle (``takeover.JoinedReference``);
- a path (``trajectory_of``): the controller kind's position loop (``make_position_loop``)
  turns the path's value and the measured (or, with delay compensation, predicted) state into
  the four channels' reference, once per sample. Taken over in the air, the path is joined
  from where the vehicle is: the offset of position and yaw at the start fades out over
  ``join_s`` with a 7th-order smoothstep (rest to rest to the jerk), so no step reaches the
  position loop (a position step is what it cannot fly: docs/law.md §10);
- with ``upstream`` (``--setpoints``, ``gvac.offboard.setpoints``): the path above until the
  planner's first setpoint (for the article's kind a hover: over the local origin at its
  altitude from the ground, where the vehicle is when the law joins it in the air), then the
  planner's setpoints joined (``setpoints_path``), read once per sample.
"""
from __future__ import annotations

from flight_common import frames
from flight_common.types import FlatReference

from gvac.common.scenario import reference_at, start_altitude_m, trajectory_of
from gvac.common.trajectories import Hover, smoothstep
from gvac.law.registry import make_position_loop
from gvac.offboard.takeover import JoinedReference


def _fade(s: float) -> tuple[float, float, float, float, float]:
    """1 − S(s) with S the 7th-order smoothstep of the paths (35s⁴ − 84s⁵ + 70s⁶ − 20s⁷), and its
    first four derivatives in s, on [0, 1]; 0 from s = 1 on."""
    if s >= 1.0:
        return (0.0, 0.0, 0.0, 0.0, 0.0)
    S = smoothstep(s, 7)
    return (1.0 - float(S[0]), *(-float(x) for x in S[1:]))


class JoinedPath:
    """``path`` plus the offset ``d`` (position NED [m], yaw [rad]) faded out over ``join_s``."""

    def __init__(self, path, d_ned_m, d_yaw_rad: float, join_s: float):
        self.path, self.d, self.d_yaw, self.join_s = path, tuple(d_ned_m), d_yaw_rad, join_s
        self.duration_s = path.duration_s

    def at(self, t_s: float) -> FlatReference:
        f = self.path.at(t_s)
        if t_s >= self.join_s:
            return f
        j = self.join_s
        b = _fade(max(t_s, 0.0) / j)
        k = [b[n] / j ** n for n in range(5)]          # d/dt = (1/j) d/ds

        def add(v, n):
            return tuple(x + di * k[n] for x, di in zip(v, self.d))
        return FlatReference(add(f.p_ned_m, 0), add(f.v_ned_mps, 1), add(f.a_ned_mps2, 2), add(f.j_ned_mps3, 3),
                             add(f.s_ned_mps4, 4), f.yaw_rad + self.d_yaw * k[0],
                             f.yaw_rate_radps + self.d_yaw * k[1], f.yaw_acc_radps2 + self.d_yaw * k[2])


class FlightReference:
    def __init__(self, scenario, controller_params, model, path=None, upstream=None):
        """``path``: flown in place of the scenario's reference (``--mission``), or None;
        ``upstream``: a ``SetpointStream`` whose setpoints are flown (``--setpoints``), or None."""
        self.scenario, self.upstream = scenario, upstream
        self.path = path if path is not None else trajectory_of(scenario)
        self.hold_here = self.path is None and upstream is not None      # --setpoints, the article's kind
        if self.hold_here:
            self.path = Hover((0.0, 0.0, -start_altitude_m(scenario)), 0.0, scenario.duration_s)
        self.loop = make_position_loop(controller_params, model) if self.path is not None else None
        self.start(None, 0.0)

    def start(self, state, join_s: float) -> None:
        """The law starts now; ``state`` (vehicle time 0) is where it is joined from, or None."""
        p = self.scenario.reference
        if self.loop is None:
            self.ref_at = (lambda t: reference_at(p, t)) if state is None else JoinedReference(
                p, -state.p_ned_m[2], frames.quat_to_euler(state.q_ned_frd), join_s)
            return
        self.loop.reset()
        self.flown = self.path
        if state is not None:
            f0 = self.path.at(0.0)
            d = tuple(x - r for x, r in zip(state.p_ned_m, f0.p_ned_m))
            d_yaw = frames.wrap_pi(frames.quat_to_euler(state.q_ned_frd)[2] - f0.yaw_rad)
            self.flown = JoinedPath(self.path, d, d_yaw, join_s)
        if self.upstream is not None:
            if self.hold_here and state is not None:       # joined in the air: hold where it is
                yaw = frames.quat_to_euler(state.q_ned_frd)[2]
                self.flown = Hover(state.p_ned_m, yaw, self.scenario.duration_s)
            self.flown = self.upstream.attach(self.flown)

    def law(self, meas, t_s: float):
        """The reference the law flies at ``t_s`` from ``meas`` (one call per sample: a path's
        position loop advances)."""
        if self.loop is None:
            return self.ref_at(t_s)
        if self.upstream is not None:
            self.upstream.poll(t_s, meas)
        return self.loop.update(meas, self.flown.at(t_s))[0]

    def logged(self, t_s: float, law_ref):
        """What the log records at ``t_s``: the article's reference at t_s (not the one ahead),
        or the law's reference of this sample with the path's value."""
        if self.loop is None:
            return self.ref_at(t_s), None
        return law_ref, self.flown.at(t_s)
