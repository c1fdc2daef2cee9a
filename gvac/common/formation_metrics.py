"""A formation flight's figures from the vehicles' logs (``gvac fly --formation``'s metrics.json).

Each vehicle's ``log.csv`` holds its position in its own local frame (``north_m`` …: the state
the law acted on, the telemetry's LOCAL_POSITION_NED, which in a scenario without sensor noise
is the SITL's true state to float32) and its yaw, at its flight time ``t`` (from the law's
start). Put on one clock and in one frame:
- time: a vehicle's clock is ``t + t_start`` (the law's start on its clock, said by the
  controller: "flying the scenario from t=… s"); the world's is that plus how far the vehicle's
  clock is behind the world's (the fleet's stats: in lockstep a vehicle boots at its
  controller's first setpoint; 0 in real time);
- space: local NED about each vehicle's home → instance 0's frame (``frames.ned_to_global``
  then ``global_to_ned``, PX4's projection both ways).
A follower's error is |p_f − (p_leader + offset)|, the offset turned by the leader's logged yaw
for the ``leader`` frame, the leader interpolated (linearly) to the follower's samples; over the
leader's flight times [settle_after_s, duration_s] (the window of the leader's own figures).
"""
from __future__ import annotations

import math

import numpy as np

from flight_common import frames

from gvac.common.metrics import LOG_COLUMNS

COL = {n: i for i, n in enumerate(LOG_COLUMNS)}
POS = [COL["north_m"], COL["east_m"], COL["down_m"]]


def world_positions(log: np.ndarray, home, world_home) -> np.ndarray:
    """[n, 3] the log's local positions in the world frame (about ``world_home``)."""
    out = np.empty((len(log), 3))
    for i, p in enumerate(log[:, POS]):
        out[i] = frames.global_to_ned(*frames.ned_to_global(tuple(p), home), world_home)
    return out


def leader_offset(offset, frame: str, yaw: np.ndarray) -> np.ndarray:
    """[n, 3] the offset in NED at each of the leader's yaws."""
    o = np.asarray(offset, dtype=float)
    if frame == "world":
        return np.tile(o, (len(yaw), 1))
    c, s = np.cos(yaw), np.sin(yaw)
    return np.column_stack([c * o[0] - s * o[1], s * o[0] + c * o[1], np.full(len(yaw), o[2])])


def follower_errors(leader: dict, follower: dict, offset, frame: str, window) -> np.ndarray:
    """|follower − (leader + offset)| [m] at the follower's samples within ``window`` (world
    times). ``leader``/``follower``: {"log", "t0" (world time of log t = 0), "home"} and the
    world's home under "world_home"."""
    lt = leader["log"][:, 0] + leader["t0"]
    ft = follower["log"][:, 0] + follower["t0"]
    keep = (ft >= max(window[0], lt[0])) & (ft <= min(window[1], lt[-1]))
    if not keep.any():
        return np.zeros(0)
    lp = world_positions(leader["log"], leader["home"], leader["world_home"])
    fp = world_positions(follower["log"][keep], follower["home"], follower["world_home"])
    t = ft[keep]
    yaw = np.interp(t, lt, np.unwrap(leader["log"][:, COL["state_yaw"]]))
    want = np.column_stack([np.interp(t, lt, lp[:, k]) for k in range(3)]) + leader_offset(offset, frame, yaw)
    return np.linalg.norm(fp - want, axis=1)


def summary(e: np.ndarray) -> dict:
    if len(e) == 0:
        return {"rmse_m": None, "max_m": None, "samples": 0}
    return {"rmse_m": float(math.sqrt(np.mean(e * e))), "max_m": float(e.max()), "samples": int(len(e))}


def leader_figures(log: np.ndarray, settle_s: float, end_s: float) -> dict:
    """The leader's 3-D position error against its own path reference over [settle, end]."""
    keep = (log[:, 0] >= settle_s) & (log[:, 0] <= end_s)
    ref = log[keep][:, [COL["ref_north_m"], COL["ref_east_m"], COL["ref_down_m"]]]
    e = np.linalg.norm(log[keep][:, POS] - ref, axis=1)
    return summary(e[np.isfinite(e)])
