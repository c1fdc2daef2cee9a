"""The command filter of the law (SPEC §2): a second-order filter, discretised exactly."""
from __future__ import annotations

import math


def expm3(a: list[list[float]]) -> list[list[float]]:
    """Matrix exponential of a 3×3 matrix: scaling and squaring with a 16-term Taylor series
    (error far below 1e-15 after scaling the norm under ½). Pure Python, so the law needs no
    linear-algebra package (scipy.linalg would pull in sockets)."""
    norm = max(sum(abs(v) for v in row) for row in a)
    s = 0
    while norm > 0.5:
        norm *= 0.5
        s += 1
    f = 0.5 ** s
    m = [[v * f for v in row] for row in a]

    def mul(x, y):
        return [[sum(x[i][k] * y[k][j] for k in range(3)) for j in range(3)] for i in range(3)]

    result = [[1.0 if i == j else 0.0 for j in range(3)] for i in range(3)]
    term = [row[:] for row in result]
    for n in range(1, 17):
        term = [[v / n for v in row] for row in mul(term, m)]
        result = [[r + t for r, t in zip(rr, tr)] for rr, tr in zip(result, term)]
    for _ in range(s):
        result = mul(result, result)
    return result


class CommandFilter:
    """q̇1 = ω q2, q̇2 = −2ηω q2 − ω(q1 − α); x_c = q1, ẋ_c = ω q2.

    Discretised exactly for an α held over the step (zero-order hold): the filter is
    linear, so its step is a 2×2 transition matrix, cached per dt. The input α is
    magnitude-limited (Farrell's command filter); the compensation signals absorb
    x_c − α, limit included.
    """

    __slots__ = ("omega", "eta", "limit", "q1", "q2", "_cache")

    def __init__(self, omega_n: float, eta: float, limit: float = math.inf):
        self.omega, self.eta, self.limit = omega_n, eta, limit
        self.q1 = 0.0
        self.q2 = 0.0
        self._cache: dict[float, tuple] = {}

    def reset(self, x_c: float = 0.0) -> None:
        self.q1, self.q2 = x_c, 0.0

    @property
    def x_c(self) -> float:
        return self.q1

    @property
    def x_c_dot(self) -> float:
        return self.omega * self.q2

    def _matrices(self, dt: float) -> tuple:
        key = round(dt, 9)
        m = self._cache.get(key)
        if m is None:
            w, e = self.omega, self.eta
            ph = expm3([[0.0, w * dt, 0.0], [-w * dt, -2.0 * e * w * dt, w * dt], [0.0, 0.0, 0.0]])
            m = (ph[0][0], ph[0][1], ph[0][2], ph[1][0], ph[1][1], ph[1][2])
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[key] = m
        return m

    def step(self, alpha: float, dt: float) -> None:
        lim = self.limit
        a = lim if alpha > lim else (-lim if alpha < -lim else alpha)
        f00, f01, g0, f10, f11, g1 = self._matrices(dt)
        q1, q2 = self.q1, self.q2
        self.q1 = f00 * q1 + f01 * q2 + g0 * a
        self.q2 = f10 * q1 + f11 * q2 + g1 * a
