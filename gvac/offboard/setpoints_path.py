"""What the position loop flies under ``--setpoints``: the upstream planner's setpoints made a
path continuous through snap (``SetpointPath``, a trajectory: ``at(t)``, ``duration_s``).

Why not the setpoints as they come: GVAC's position loop cannot fly a position step (docs/law.md
§10, "Not handled: position steps": a 1 m step in hover puts the vehicle on the ground). PX4's
offboard mode takes steps and its cascade saturates (MPC_TILTMAX_AIR, MPC_XY_VEL_MAX); GVAC's
loop has those limits too, and they are not enough for it. So each setpoint is joined:

- the *target* of a setpoint received at t0 is its own extrapolation, τ = t − t0:
  p + vτ + ½aτ², v + aτ, a (jerk and snap 0), yaw + yaw_rate·τ. What it does not set comes
  from the reference at t0: a velocity setpoint's position, an acceleration setpoint's
  position and velocity; a position setpoint without velocity is at rest; without a yaw the
  reference's yaw is kept (PX4 holds the yaw), a yaw rate alone turns from it;
- the reference is target + e(τ), e a 9th-degree polynomial over [0, T] that starts at the
  difference (reference − target) in position, velocity, acceleration, jerk and snap (yaw to
  its acceleration) and ends at 0 with its four derivatives: the reference is continuous
  through snap at every setpoint, and is the target from t0 + T on;
- T is the shortest of a ladder (0.2 s × 1.2ⁿ, up to 30 s) for which the join itself moves at
  most ``JoinLimits``: 3 m/s horizontal (the --mission default, measured to fly within 7 mm),
  1 m/s vertical (PX4 MPC_Z_V_AUTO_DN), 3 m/s² (MPC_ACC_HOR), 4 m/s³ (MPC_JERK_AUTO), yaw
  45°/s (MPC_YAWRAUTO_MAX) — PX4 v1.13's defaults (src/modules/mc_pos_control/
  mc_pos_control_params.c) for what its own trajectory generator flies — or, where the
  difference itself starts above a limit (a velocity step), at most that start.
A planner that streams a smooth path with its velocity (and acceleration) meets targets that
differ from the reference by little, and the reference is its path within the joins. A
setpoint whose target is the one being flown (the same setpoint again, or a stream's next
point on the same extrapolation, to ``SAME``) changes nothing: the join under way goes on.

A stream (``streamed``): a fully set setpoint (position, velocity, acceleration, yaw) whose
target is within ``STREAM_TOL`` of the target being flown (0.25 m, 0.5 m/s, 3 m/s², 0.1 rad,
0.5 rad/s: a point read 0.1 s late, stamped when read, lags a 2 m/s stream by 0.2 m) is no
new join. The target is swapped and its difference from the one flown goes
into a filter part F: reference = target + the join under way + F, F decaying as
x⁽⁵⁾ + 5ωx⁽⁴⁾ + 10ω²x⁽³⁾ + 10ω³x'' + 5ω⁴x' + ω⁵x = 0 (five poles at −ω, ω = ``STREAM_RAD_S``,
15 rad/s; exp(Aτ) in closed form, ``stream_decay``), so the reference does not move at the
swap and stays continuous through snap. Why (measured in process on the figure eight of 2 m/s,
streamed at 50 Hz as p, v, a): a join per point re-picks its duration from the limits each
time and the restarts grow without bound (the reference 0.30 m from the path exact, 4.7 m with
the points quantized as GLOBAL_POSITION_INT's 1e-7° and 1 cm/s, over 10 s); the target swapped
with a step instead flips the vehicle (GVAC's law with ±5 mm of position, ±5 mm/s of velocity
or ±2 cm/s² of acceleration noise on 0.2 s joins: lost within 2 s); through the filter the
quantized stream is flown, the follower 3.5 cm RMSE from leader + offset in process (ω = 10:
5.3 cm, 20: 3.2 cm; the filter lags a path's jerk j by about 10·j/ω³: 0.86 cm per m/s³ at 15
rad/s). A point beyond the tolerance is joined as before (and ends the filter part). A join
from a stream (a hold, or a point beyond the tolerance) starts from the reference's position,
velocity and acceleration, the filter part's jerk and snap dropped (a join under way keeps its
own: dropping them too, a hold in the middle of the first join flipped the vehicle): from the filter's
jerk and snap no duration of the ladder met the limits and the longest (27 s) carried the
reference away (a hold at a random moment of the streamed figure eight moved it up to 3.4 km;
with them dropped, the hold brakes within 4.6 m, at most 2.4 m/s, measured in process).

A setpoint that sets no position (a velocity or an acceleration; a yaw rate without a yaw) is
met from where the reference is: its position difference is −D₁·T/2 (``_free_start``), the
distance a smooth velocity change leaves behind, so the speed rises to the setpoint's and not
beyond (joined to p + vτ instead, 1 m/s overshot to 1.79 m/s); and a stream of it is one target.

``hold(t)``: zero velocity and yaw rate, their position and yaw free: the reference brakes
smoothly to rest and holds where it stops: before the first setpoint the scenario's path
(``base``) is flown; a hold is where the flight goes when the setpoints stop
(``gvac.offboard.setpoints``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flight_common import frames
from flight_common.types import FlatReference

ORDERS = 5                                   # position through snap joined
GRID = np.linspace(0.0, 1.0, 65)             # where a join's peaks are looked for
LADDER_S = 0.2 * 1.2 ** np.arange(0, 31)     # 0.2 s … 47 s: the join's durations tried
MAX_JOIN_S = 30.0
POWERS = np.arange(10)
SAME = 1e-6                                  # a setpoint whose target is within this of the one flown is that one


def _basis() -> np.ndarray:
    """H[k, n]: the polynomial coefficients of dⁿH_k/dsⁿ, with H_k⁽ʲ⁾(0) = δ_jk and
    H_k⁽ʲ⁾(1) = 0 for j < 5 (the 9th-degree Hermite basis on [0, 1])."""
    A = np.zeros((10, 10))
    for j in range(ORDERS):
        A[j, j] = math.factorial(j)
        for i in range(j, 10):
            A[ORDERS + j, i] = math.factorial(i) / math.factorial(i - j)
    H = np.zeros((ORDERS, ORDERS, 10))
    for k in range(ORDERS):
        c = np.linalg.solve(A, np.eye(10)[k])
        for n in range(ORDERS):
            H[k, n, :10 - n] = np.polynomial.polynomial.polyder(c, n) if n else c
    return H


H = _basis()
H_INT = [float(np.polynomial.polynomial.polyval(1.0, np.polynomial.polynomial.polyint(H[k, 0]))) for k in range(ORDERS)]
B_GRID = np.stack([[np.polynomial.polynomial.polyval(GRID, H[k, n]) for k in range(ORDERS)]
                   for n in range(ORDERS)])            # [n, k, s]


@dataclass(frozen=True)
class JoinLimits:
    """What a join itself may move at most (module docstring: PX4 v1.13's defaults)."""
    speed_mps: float = 3.0
    vertical_speed_mps: float = 1.0
    accel_mps2: float = 3.0
    jerk_mps3: float = 4.0
    yaw_rate_radps: float = math.radians(45.0)


def _stack(f: FlatReference) -> np.ndarray:
    """[k, d]: derivative k of (north, east, down, yaw); yaw's jerk and snap 0."""
    pos = np.array([f.p_ned_m, f.v_ned_mps, f.a_ned_mps2, f.j_ned_mps3, f.s_ned_mps4], dtype=float)
    yaw = np.array([f.yaw_rad, f.yaw_rate_radps, f.yaw_acc_radps2, 0.0, 0.0])
    return np.column_stack([pos, yaw])


def _flat(x: np.ndarray) -> FlatReference:
    t = [tuple(float(c) for c in x[k, :3]) for k in range(ORDERS)]
    return FlatReference(*t, yaw_rad=float(x[0, 3]), yaw_rate_radps=float(x[1, 3]), yaw_acc_radps2=float(x[2, 3]))


def _free_start(D: np.ndarray, T: np.ndarray, free: np.ndarray) -> np.ndarray:
    """[c, k, d]: D for each T, where a ``free`` column's position difference is −D₁·T/2: the
    distance a velocity difference fading as the smooth step H₀ leaves behind over T (∫H₀ = ½),
    so that a velocity (or yaw-rate) setpoint is met without winning back a position that
    nobody set (joined to p + vτ from the reference's own position, the velocity overshot by
    79 % at 1 m/s)."""
    Dc = np.repeat(D[None], len(T), axis=0)
    # the velocity difference fading as H₀ with its own derivatives as H₁…H₃ (∫H₀ = ½): its
    # acceleration, jerk and snap differences leave D₂T²∫H₁ + … behind too (a hold from a
    # reference accelerating at 3.4 m/s² away, with −D₁·T/2 alone, sped on to 5.4 m/s and 11 m)
    shift = sum(T[:, None] ** k * H_INT[k - 1] * D[None, k, free] for k in range(1, ORDERS))
    Dc[:, 0, free] = -shift
    return Dc


def join_duration(D: np.ndarray, lim: JoinLimits, free=None) -> tuple[float, np.ndarray]:
    """The shortest T of ``LADDER_S`` whose join from the difference ``D`` [k, d] stays within
    ``lim`` (or within D's own start where that is above a limit); if none, the one that exceeds
    them least.
    ``free`` (d,): columns whose position nobody set (``_free_start``). (T, the D for T)."""
    T = LADDER_S[LADDER_S <= MAX_JOIN_S]
    Dc = _free_start(D, T, np.zeros(4, dtype=bool) if free is None else np.asarray(free))
    W = T[:, None, None] ** (np.arange(ORDERS)[None, None, :] - np.arange(ORDERS)[None, :, None])   # [c, n, k]
    e = np.einsum("nks,cnk,ckd->cnsd", B_GRID, W, Dc)
    checks = ((np.linalg.norm(e[:, 1, :, :2], axis=-1), lim.speed_mps, np.linalg.norm(D[1, :2])),
              (np.abs(e[:, 1, :, 2]), lim.vertical_speed_mps, abs(D[1, 2])),
              (np.linalg.norm(e[:, 2, :, :3], axis=-1), lim.accel_mps2, np.linalg.norm(D[2, :3])),
              (np.linalg.norm(e[:, 3, :, :3], axis=-1), lim.jerk_mps3, np.linalg.norm(D[3, :3])),
              (np.abs(e[:, 1, :, 3]), lim.yaw_rate_radps, abs(D[1, 3])))
    worst = np.zeros(len(T))                  # each T's largest peak / its limit
    for peak, limit, start in checks:
        worst = np.maximum(worst, peak.max(axis=1) / max(limit, start, 1e-12))
    ok = worst <= 1.0 + 1e-9
    # none within the limits: the T that exceeds them least (the longest, taken before, carried
    # a free position's −D₁·T/2 and the jerk and snap differences' T³, T⁴ kilometres away)
    c = int(np.argmax(ok)) if ok.any() else int(np.argmin(worst))
    return float(T[c]), Dc[c]


# a stream: a fully set setpoint whose target differs from the one being flown by at most this
# (position [m], velocity [m/s], acceleration [m/s²], yaw [rad], yaw rate [rad/s])
STREAM_TOL = np.array([0.25, 0.5, 3.0, 0.1, 0.5])
STREAM_RAD_S = 15.0                          # the stream filter's five poles [rad/s] (module docstring)
_N = np.diag(np.ones(ORDERS - 1), 1)
_N[-1] = [-math.comb(ORDERS, k) * STREAM_RAD_S ** (ORDERS - k) for k in range(ORDERS)]
_N += STREAM_RAD_S * np.eye(ORDERS)          # A + ωI, nilpotent: A's characteristic polynomial (s + ω)^5
_NK = [np.linalg.matrix_power(_N, k) / math.factorial(k) for k in range(ORDERS)]


def stream_decay(tau: float) -> np.ndarray:
    """exp(A·τ) [k, k] of the stream filter (x⁽⁵⁾ + 5ωx⁽⁴⁾ + … + ω⁵x = 0: five poles at −ω):
    e^(−ωτ)·Σ Nᵏτᵏ/k!, N = A + ωI nilpotent."""
    tau = max(tau, 0.0)
    return math.exp(-STREAM_RAD_S * tau) * sum(n * tau ** k for k, n in enumerate(_NK))


def streamed(diff: np.ndarray) -> bool:
    """Whether a target difference [k, d] (``take``) is a stream's next point: within STREAM_TOL."""
    lin = [np.linalg.norm(diff[k, :3]) for k in range(3)]
    return bool(np.all(np.array([*lin, abs(diff[0, 3]), abs(diff[1, 3])]) <= STREAM_TOL))


class SetpointPath:
    """``base`` until the first setpoint; then each setpoint's target, joined (module docstring)."""

    def __init__(self, base, limits: JoinLimits = JoinLimits()):
        self.base, self.limits = base, limits
        self.duration_s = base.duration_s
        self.t0 = 0.0                              # the join's start
        self.t_target = 0.0                        # the target's stamp (its extrapolation's τ = 0)
        self.swaps = 0                             # streamed targets taken under a join (``take``)
        self.F: np.ndarray | None = None           # the stream filter's part [k, d] at tF
        self.tF = 0.0
        self.target: np.ndarray | None = None     # [k, d] at t0, extrapolated
        self.D: np.ndarray | None = None           # the join's start difference [k, d]
        self.T = 0.0
        self.joins: list[tuple[float, float]] = []   # (t0, T) of every join, for the tests and logs

    def _target_at(self, t: float) -> np.ndarray:
        if self.target is None:
            return _stack(self.base.at(t))
        tau, x = max(t - self.t_target, 0.0), self.target
        out = np.zeros((ORDERS, 4))
        out[0] = x[0] + x[1] * tau + 0.5 * x[2] * tau * tau
        out[1] = x[1] + x[2] * tau
        out[2, :3] = x[2, :3]
        out[0, 3], out[1, 3] = x[0, 3] + x[1, 3] * tau, x[1, 3]
        return out

    def _state(self, t: float) -> np.ndarray:
        x = self._target_at(t)
        tau = max(t - self.t0, 0.0)            # before t0 (a sample logged behind the horizon): at t0
        if self.D is not None and tau < self.T:
            b = (H @ (tau / self.T) ** POWERS) * self.scale      # [k, n]
            x += b.T @ self.D
        if self.F is not None:
            x += stream_decay(t - self.tF) @ self.F
        return x

    def at(self, t_s: float) -> FlatReference:
        return _flat(self._state(t_s))

    def take(self, t_s: float, sp: FlatReference) -> None:
        """A setpoint (NaN: not set; ``flight_common.position_targets``) received at ``t_s``."""
        now = self._state(t_s)
        x = np.zeros((ORDERS, 4))
        p, v, a = (np.array(w, dtype=float) for w in (sp.p_ned_m, sp.v_ned_mps, sp.a_ned_mps2))
        has_p, has_v, has_a = (bool(np.isfinite(w).all()) for w in (p, v, a))
        x[0, :3] = p if has_p else now[0, :3]
        x[1, :3] = v if has_v else (now[1, :3] if has_a and not has_p else 0.0)
        x[2, :3] = a if has_a else 0.0
        has_yaw, has_rate = math.isfinite(sp.yaw_rad), math.isfinite(sp.yaw_rate_radps)
        x[1, 3] = sp.yaw_rate_radps if has_rate else 0.0
        x[0, 3] = now[0, 3] + frames.wrap_pi(sp.yaw_rad - now[0, 3]) if has_yaw else now[0, 3]
        free = np.array([not has_p] * 3 + [not has_yaw and has_rate])
        if self.target is not None:                # the target being flown, sent again: nothing changes
            flown = self._target_at(t_s)
            set_ = np.ones_like(x, dtype=bool)
            set_[0, free] = False                  # (a position nobody set is where the join put it)
            if np.allclose(x[set_], flown[set_], rtol=0.0, atol=SAME):
                return
            full = has_p and has_v and has_a and has_yaw      # a stream's point sets them all
            if full and streamed(x - flown):
                self._stream(t_s, x, flown)
                return
        self._join(t_s, now, x, free)

    def _stream(self, t_s: float, x: np.ndarray, flown: np.ndarray) -> None:
        """A stream's next point: the target swapped, its difference from the one flown taken
        into the filter part, so the reference does not move at ``t_s`` (module docstring)."""
        left = stream_decay(t_s - self.tF) @ self.F if self.F is not None else 0.0
        self.F, self.tF = left + (flown - x), t_s
        self.target, self.t_target = x, t_s
        self.swaps += 1

    def hold(self, t_s: float) -> None:
        """Come to rest from ``t_s`` on and hold there: a zero velocity and yaw rate whose
        position and yaw nobody set, so the join brakes without turning back (PX4 holds at its
        braking point too); at 5 m/s, holding where the reference was overshot that point by
        13.7 m and flew back."""
        now = self._state(t_s)
        x = np.zeros((ORDERS, 4))
        x[0] = now[0]
        self._join(t_s, now, x, np.ones(4, dtype=bool))

    def _join(self, t_s: float, now: np.ndarray, x: np.ndarray, free=None) -> None:
        self.t0 = self.t_target = t_s
        if self.F is not None:                     # from a stream: the filter part's jerk and snap dropped
            now = now.copy()
            now[3:] -= (stream_decay(t_s - self.tF) @ self.F)[3:]
        self.F = None                              # the join starts from the whole reference
        self.T, self.D = join_duration(now - x, self.limits, free)
        self.target = now - self.D                 # x, but a free position where the join ends it
        self.scale = self.T ** (POWERS[:ORDERS, None] - POWERS[None, :ORDERS])     # T^(k−n) [k, n]
        self.joins.append((t_s, self.T))
