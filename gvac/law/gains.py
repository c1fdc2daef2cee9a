"""Function gains of the article's Table 1 (SPEC §3), pure math on floats."""
from __future__ import annotations

import math

from .params import GainParams

_EXP_MAX = 700.0  # beyond this exp() overflows; the gain is then capped anyway


def gain_base(kind: str, a: float, lam: float = 2.0, Pi: float = 1.0) -> float:
    """B(a) for a ≥ 0 by Table-1 type; every B is 0 at 0 and non-decreasing."""
    if kind == "I":
        return a
    if kind == "II":
        return math.tanh(a)
    if kind == "III":
        e = a * math.log(lam)
        return math.inf if e > _EXP_MAX else math.expm1(e)
    if kind == "IV":
        return math.log1p(a) / math.log(lam)
    if kind == "V":
        return 1.0 / (1.0 + lam ** (-a)) - 0.5
    if kind == "VI":
        return a / (Pi * (Pi + a))  # = |1/(Π + a) − 1/Π|
    raise ValueError(f"unknown gain type {kind!r}")


class FunctionGain:
    """G(ρ) = min(k0 + p1·B(|ρ|)^p2, gmax); G(0) = k0."""

    __slots__ = ("p", "_static")

    def __init__(self, p: GainParams):
        self.p = p
        self._static = p.p1 == 0.0

    def __call__(self, rho: float) -> float:
        p = self.p
        if self._static:
            return min(p.k0, p.gmax)
        b = gain_base(p.type, abs(rho), p.lam, p.Pi)
        try:
            g = p.k0 + p.p1 * b ** p.p2
        except OverflowError:
            g = math.inf
        return g if g < p.gmax else p.gmax
