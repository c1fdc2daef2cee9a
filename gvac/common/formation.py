"""A formation file: a leader's scenario and the followers' offsets (``gvac fly --formation``;
docs/fleet.md, "Formations").

Shape (YAML)::

    leader: {scenario: figure8}        # a scenario preset name or path (the leader flies it)
    min_separation_m: 1.0              # no two vehicles closer than this, whatever the leader's yaw
    leader_timeout_s: 0.5              # a follower that hears nothing for this long holds
    followers:
      - {offset_m: [-1.5, 1.5, 0.0], frame: leader}   # NED [m] from the leader, turned by its yaw
      - {offset_m: [0.0, -2.0, 0.0], frame: world}    # NED [m] from the leader, fixed axes

A name (``formation-3``) is looked up as the other presets are (``config.resolve``: the
``formation`` folder of ``GVAC_CONFIG_DIR``, then gvac/presets/formation).

The separation is checked at load, over every pair (the leader at 0): two offsets of one frame
keep their distance |a − b| whatever the leader's yaw (a rotation of both, or of neither); a
``leader``/``world`` pair is closest, over the yaw ψ, when the two horizontal parts line up:
min over ψ of |R(ψ)·a − b| = sqrt((|a_h| − |b_h|)² + (a_z − b_z)²). A pair below
``min_separation_m`` is refused with the pair named (follower k is vehicle k, the leader 0), and
so is a pair closer than it horizontally (min over ψ: |a_h − b_h| in one frame, ||a_h| − |b_h||
across): decision, one vehicle above another is refused whatever their vertical distance (a
vehicle that fails falls on the one below; its downwash reaches it). A follower whose place,
under the leader's lowest point of its path, is lower than ``FLOOR_M`` (1 m) above the ground is
refused (``check_floor``, run by ``gvac fly`` once the leader's path is loaded); the relay clamps
every target at 0.5 m as a backstop (formation_relay.FLOOR_M).
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

from gvac.common.config import ConfigError, read_yaml, resolve

FRAMES = ("leader", "world")
TOP_KEYS = {"leader", "min_separation_m", "leader_timeout_s", "followers"}


@dataclass(frozen=True)
class Follower:
    offset_m: tuple[float, float, float]    # NED [m] from the leader
    frame: str                              # "leader": turned by the leader's yaw; "world": fixed


@dataclass(frozen=True)
class Formation:
    leader_scenario: str
    min_separation_m: float
    leader_timeout_s: float
    followers: tuple[Follower, ...]
    source: str

    @property
    def vehicles(self) -> int:
        return 1 + len(self.followers)


def _number(source: str, key: str, value, positive: bool = True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{source}: {key}: expected a finite number, got {value!r}")
    if positive and not value > 0.0:
        raise ConfigError(f"{source}: {key}: must be > 0, got {value!r}")
    return float(value)


def _follower(source: str, k: int, item) -> Follower:
    where = f"followers[{k}]"
    if not isinstance(item, dict):
        raise ConfigError(f"{source}: {where}: expected a mapping {{offset_m, frame}}, got {item!r}")
    unknown = set(item) - {"offset_m", "frame"}
    if unknown:
        raise ConfigError(f"{source}: {where}: unknown key(s) {', '.join(sorted(map(str, unknown)))}")
    off = item.get("offset_m")
    if not isinstance(off, (list, tuple)) or len(off) != 3:
        raise ConfigError(f"{source}: {where}.offset_m: expected [north, east, down] in m, got {off!r}")
    offset = tuple(_number(source, f"{where}.offset_m[{i}]", v, positive=False) for i, v in enumerate(off))
    frame = item.get("frame", "leader")
    if frame not in FRAMES:
        raise ConfigError(f"{source}: {where}.frame: must be one of {', '.join(FRAMES)}, got {frame!r}")
    return Follower(offset, frame)


def pair_min_distance(a: Follower, b: Follower) -> float:
    """The smallest distance [m] between two offsets over every yaw of the leader."""
    if a.frame == b.frame:
        return math.dist(a.offset_m, b.offset_m)
    ha, hb = math.hypot(*a.offset_m[:2]), math.hypot(*b.offset_m[:2])
    return math.hypot(ha - hb, a.offset_m[2] - b.offset_m[2])


def pair_min_horizontal(a: Follower, b: Follower) -> float:
    """The smallest horizontal distance [m] between two offsets over every yaw of the leader."""
    if a.frame == b.frame:
        return math.dist(a.offset_m[:2], b.offset_m[:2])
    return abs(math.hypot(*a.offset_m[:2]) - math.hypot(*b.offset_m[:2]))


LEADER = Follower((0.0, 0.0, 0.0), "leader")
FLOOR_M = 1.0                   # no follower's place lower than this above its home, at load


def check_separation(followers, min_sep: float, source: str) -> None:
    """ConfigError naming the first pair (vehicle indices, the leader 0) closer than ``min_sep``."""
    every = (LEADER, *followers)
    for i, j in itertools.combinations(range(len(every)), 2):
        name = "the leader" if i == 0 else f"follower {i} ({every[i].frame} frame)"
        pair = f"{source}: followers: {name} and follower {j} ({every[j].frame} frame)"
        d = pair_min_distance(every[i], every[j])
        if d < min_sep:
            raise ConfigError(f"{pair} come {d:.3f} m apart (min over the leader's yaw), below "
                              f"min_separation_m {min_sep:g}")
        h = pair_min_horizontal(every[i], every[j])
        if h < min_sep:
            raise ConfigError(f"{pair} come {h:.3f} m apart horizontally (min over the leader's yaw), "
                              f"below min_separation_m {min_sep:g}: one above the other is refused (a "
                              "vehicle that fails falls on the one below it, and its downwash reaches it)")


def check_floor(followers, leader_min_alt_m: float, source: str) -> None:
    """ConfigError naming the first follower whose place, below the leader's lowest point of
    its path (``leader_min_alt_m`` above its home), is lower than FLOOR_M above the ground."""
    for k, f in enumerate(followers, start=1):
        alt = leader_min_alt_m - f.offset_m[2]
        if alt < FLOOR_M:
            raise ConfigError(f"{source}: followers[{k - 1}].offset_m[2]: {f.offset_m[2]:g} m down from a leader "
                              f"whose path goes as low as {leader_min_alt_m:.2f} m puts follower {k} at "
                              f"{alt:.2f} m, below the {FLOOR_M:g} m a follower's place must keep above the ground")


def parse(data: dict, source: str) -> Formation:
    """A formation from a file's mapping (ConfigError naming the file, the key and the value)."""
    unknown = set(data) - TOP_KEYS
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) {', '.join(sorted(map(str, unknown)))} "
                          f"(expected {', '.join(sorted(TOP_KEYS))})")
    leader = data.get("leader")
    if not isinstance(leader, dict) or set(leader) != {"scenario"} or not isinstance(leader["scenario"], str):
        raise ConfigError(f"{source}: leader: expected {{scenario: NAME_OR_PATH}}, got {leader!r}")
    scenario = leader["scenario"]
    is_path = "/" in scenario or scenario.endswith((".yaml", ".yml"))
    if is_path and not Path(scenario).is_absolute():          # a path: relative to the file
        scenario = str(Path(source).parent / scenario)
    min_sep = _number(source, "min_separation_m", data.get("min_separation_m", 1.0))
    timeout = _number(source, "leader_timeout_s", data.get("leader_timeout_s", 0.5))
    items = data.get("followers")
    if not isinstance(items, list) or not items:
        raise ConfigError(f"{source}: followers: expected a list of at least one {{offset_m, frame}}, got {items!r}")
    followers = tuple(_follower(source, k, it) for k, it in enumerate(items))
    check_separation(followers, min_sep, source)
    return Formation(scenario, min_sep, timeout, followers, source)


def load_formation(name_or_path: str | Path, vehicles: int | None = None) -> Formation:
    """The formation file (a preset name or a path); ``vehicles`` (``--vehicles``), if given,
    must be 1 + the number of followers."""
    path = resolve("formation", name_or_path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such formation file")
    form = parse(read_yaml(path), str(path))
    if vehicles is not None and vehicles != form.vehicles:
        raise ConfigError(f"command line: --vehicles {vehicles} contradicts {path}: a leader and "
                          f"{len(form.followers)} followers are {form.vehicles} vehicles")
    return form
