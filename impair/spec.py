"""What a link does to datagrams, per direction, from a one-line spec.

Syntax: comma-separated items ``[up:|down:]KEY=VALUE``. ``up`` is controller → autopilot
(setpoints, commands), ``down`` is autopilot → controller (telemetry); an item without a
prefix sets both directions. Later items override earlier ones.

Keys (each direction on its own):

- ``loss=P``      probability that a datagram is dropped (0..1, or ``10%``). Independent
  draws, unless ``burst`` is given.
- ``burst=N``     mean length of a loss burst [datagrams] ≥ 1: the loss becomes a two-state
  Gilbert model (good state: no loss; bad state: every datagram lost) with stationary loss
  ``loss`` and mean burst ``N``: r = 1/N (bad → good), p = r·loss/(1 − loss) (good → bad).
- ``ge_p=P,ge_r=R,ge_good=K,ge_bad=H``  the full Gilbert–Elliott model instead: transition
  probabilities good → bad (p) and bad → good (r) per datagram, and the loss probability in
  the good (k, default 0) and bad (h, default 1) states. Not with ``loss``/``burst``.
- ``delay=D``     constant one-way delay (``ms``, ``us`` or ``s`` suffix required).
- ``jitter=J``    plus a uniform draw in [0, J] per datagram, each on its own (so datagrams
  overtake each other when J exceeds their spacing).
- ``dup=P``       probability that a datagram is sent twice (the copy with its own delay draw).
- ``reorder=P``   probability that a datagram is held back and sent right after the next one
  of its direction (an adjacent swap), or after ``reorder_hold`` (default 20 ms) if none comes.
- ``reorder_hold=T``  see ``reorder``.
- ``seed=N``      the random seed (both directions; default 0): the same spec and seed give
  the same fate to the n-th datagram of each direction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

DIRECTIONS = ("up", "down")
TIME_UNITS = {"us": 1e-6, "ms": 1e-3, "s": 1.0}


class ImpairmentError(ValueError):
    """A spec that cannot be used: the message names the item and why."""


@dataclass(frozen=True)
class DirectionSpec:
    loss: float = 0.0
    burst: float | None = None
    ge_p: float | None = None
    ge_r: float | None = None
    ge_good: float = 0.0
    ge_bad: float = 1.0
    delay_s: float = 0.0
    jitter_s: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    reorder_hold_s: float = 0.020

    def gilbert(self) -> tuple[float, float, float, float] | None:
        """(p, r, k, h) of the loss model, or None for independent loss."""
        if self.ge_p is not None or self.ge_r is not None:
            return (self.ge_p or 0.0, self.ge_r if self.ge_r is not None else 1.0, self.ge_good, self.ge_bad)
        if self.burst is not None and self.loss > 0.0:
            r = 1.0 / self.burst
            return (r * self.loss / (1.0 - self.loss), r, 0.0, 1.0)
        return None

    def mean_loss(self) -> float:
        """The stationary loss probability."""
        ge = self.gilbert()
        if ge is None:
            return self.loss
        p, r, k, h = ge
        if p + r == 0.0:
            return k
        pi_bad = p / (p + r)
        return (1.0 - pi_bad) * k + pi_bad * h

    def is_perfect(self) -> bool:
        return self == DirectionSpec()


@dataclass(frozen=True)
class ImpairmentSpec:
    up: DirectionSpec = field(default_factory=DirectionSpec)
    down: DirectionSpec = field(default_factory=DirectionSpec)
    seed: int = 0
    text: str = ""

    def as_dict(self) -> dict:
        def one(d: DirectionSpec) -> dict:
            return {"loss": d.mean_loss(), "gilbert_elliott": d.gilbert(), "delay_s": d.delay_s,
                    "jitter_s": d.jitter_s, "dup": d.dup, "reorder": d.reorder}
        return {"spec": self.text, "seed": self.seed, "up": one(self.up), "down": one(self.down)}


def _prob(item: str, v: str) -> float:
    try:
        x = float(v[:-1]) / 100.0 if v.endswith("%") else float(v)
    except ValueError:
        raise ImpairmentError(f"{item!r}: {v!r} is not a probability") from None
    if not 0.0 <= x <= 1.0:
        raise ImpairmentError(f"{item!r}: probability {x} outside 0..1")
    return x


def _duration(item: str, v: str) -> float:
    for unit in ("us", "ms", "s"):
        if v.endswith(unit):
            try:
                x = float(v[: -len(unit)]) * TIME_UNITS[unit]
            except ValueError:
                break
            if not math.isfinite(x) or x < 0.0:
                raise ImpairmentError(f"{item!r}: duration must be finite and ≥ 0")
            if x > 10.0:
                raise ImpairmentError(f"{item!r}: {x} s is longer than 10 s")
            return x
    raise ImpairmentError(f"{item!r}: {v!r} is not a duration (a number with us, ms or s)")


_KEYS = {
    "loss": ("loss", _prob), "dup": ("dup", _prob), "reorder": ("reorder", _prob),
    "ge_p": ("ge_p", _prob), "ge_r": ("ge_r", _prob), "ge_good": ("ge_good", _prob),
    "ge_bad": ("ge_bad", _prob), "delay": ("delay_s", _duration), "jitter": ("jitter_s", _duration),
    "reorder_hold": ("reorder_hold_s", _duration),
}


def _burst(item: str, v: str) -> float:
    try:
        x = float(v)
    except ValueError:
        raise ImpairmentError(f"{item!r}: {v!r} is not a number") from None
    if not (math.isfinite(x) and x >= 1.0):
        raise ImpairmentError(f"{item!r}: mean burst length must be ≥ 1 datagram")
    return x


def parse_impairment(text: str) -> ImpairmentSpec:
    """``"loss=0.1,up:delay=5ms,jitter=10ms"`` → ImpairmentSpec (see the module docstring)."""
    dirs = {d: {} for d in DIRECTIONS}
    seed = 0
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            continue
        prefix, sep, rest = item.partition(":")
        if sep and prefix in DIRECTIONS:
            targets, kv = (prefix,), rest
        elif sep:
            raise ImpairmentError(f"{item!r}: direction must be up: or down:, not {prefix!r}")
        else:
            targets, kv = DIRECTIONS, item
        key, eq, value = kv.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not value:
            raise ImpairmentError(f"{item!r}: expected KEY=VALUE")
        if key == "seed":
            if sep:
                raise ImpairmentError(f"{item!r}: seed is for both directions")
            try:
                seed = int(value)
            except ValueError:
                raise ImpairmentError(f"{item!r}: seed must be an integer") from None
            continue
        if key == "burst":
            name, v = "burst", _burst(item, value)
        elif key in _KEYS:
            name, conv = _KEYS[key]
            v = conv(item, value)
        else:
            raise ImpairmentError(f"{item!r}: unknown key {key!r} (known: seed, burst, "
                                  f"{', '.join(sorted(_KEYS))})")
        for d in targets:
            dirs[d][name] = v
    out = {}
    for d, kw in dirs.items():
        spec = replace(DirectionSpec(), **kw)
        if (spec.ge_p is not None or spec.ge_r is not None) and (spec.loss or spec.burst is not None):
            raise ImpairmentError(f"{d}: ge_p/ge_r and loss/burst are two loss models; give one")
        if spec.burst is not None and spec.loss <= 0.0:
            raise ImpairmentError(f"{d}: burst needs a loss (loss=P,burst=N)")
        if spec.burst is not None and spec.loss > spec.burst / (spec.burst + 1.0):
            # p = r·loss/(1 − loss) must be a probability: loss ≤ N/(N + 1)
            raise ImpairmentError(f"{d}: loss {spec.loss} with bursts of {spec.burst:g} is not a "
                                  f"Gilbert model (loss must be ≤ {spec.burst / (spec.burst + 1.0):.3f})")
        out[d] = spec
    return ImpairmentSpec(out["up"], out["down"], seed, text)
