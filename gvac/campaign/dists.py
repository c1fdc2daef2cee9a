"""The distributions a campaign file draws from (``Dist``), parsed with their bounds checked
(``parse_dist``); a bad value is refused naming the file, the key and the value."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gvac.common.config import ConfigError

DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "std", "low", "high"),
                 "loguniform": ("low", "high"), "integers": ("low", "high"), "choice": ("values",)}

@dataclass(frozen=True)
class Dist:
    kind: str
    args: dict

    def sample(self, rng: np.random.Generator, size: int | None = None):
        a = self.args
        if self.kind == "uniform":
            return rng.uniform(a["low"], a["high"], size)
        if self.kind == "normal":          # clipped to its bounds: the bounds show in the rows
            return np.clip(rng.normal(a["mean"], a["std"], size), a["low"], a["high"])
        if self.kind == "loguniform":
            return np.exp(rng.uniform(math.log(a["low"]), math.log(a["high"]), size))
        if self.kind == "integers":
            return rng.integers(a["low"], a["high"], size, endpoint=True)
        return rng.choice(np.asarray(a["values"]), size)


def _fail(source, key, reason):
    raise ConfigError(f"{source}: {key}: {reason}")


def _number(source, key, v, integer=False, lo=None):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        _fail(source, key, f"expected {'an integer' if integer else 'a number'}, got {v!r}")
    if not math.isfinite(v) or (lo is not None and v < lo):
        _fail(source, key, f"must be a finite number ≥ {lo}, got {v!r}" if lo is not None else
              f"must be finite, got {v!r}")
    return v


def parse_dist(source: str, key: str, d, integer: bool = False) -> Dist:
    if not isinstance(d, dict):
        _fail(source, key, f"expected a mapping with dist: one of {', '.join(DISTRIBUTIONS)}")
    kind = d.get("dist")
    if kind not in DISTRIBUTIONS:
        _fail(source, f"{key}.dist", f"must be one of {', '.join(DISTRIBUTIONS)}, got {kind!r}")
    if integer and kind not in ("integers", "choice"):
        _fail(source, f"{key}.dist", f"an integer: must be integers or choice, got {kind!r}")
    need = DISTRIBUTIONS[kind]
    for k in d:
        if k != "dist" and k not in need:
            _fail(source, f"{key}.{k}", f"unknown key for dist {kind} (allowed: {', '.join(need)})")
    for k in need:
        if k not in d:
            _fail(source, f"{key}.{k}", f"missing (dist {kind} needs {', '.join(need)})")
    args = {}
    if kind == "choice":
        vals = d["values"]
        if not isinstance(vals, list) or not vals:
            _fail(source, f"{key}.values", "expected a non-empty list")
        args["values"] = tuple(_number(source, f"{key}.values", v, integer) for v in vals)
        return Dist(kind, args)
    for k in need:
        args[k] = _number(source, f"{key}.{k}", d[k], integer=integer or kind == "integers")
    if args["low"] > args["high"]:
        _fail(source, f"{key}.high", f"must be ≥ low ({args['low']}), got {args['high']}")
    if kind == "normal" and args["std"] < 0:
        _fail(source, f"{key}.std", f"must be ≥ 0, got {args['std']}")
    if kind == "loguniform" and args["low"] <= 0:
        _fail(source, f"{key}.low", f"must be > 0 for loguniform, got {args['low']}")
    return Dist(kind, args)
