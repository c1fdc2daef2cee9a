"""The fuzzy basis norm ‖S(X)‖² of ``BatchFuzzy`` compiled with numba, when numba is installed
(optional, as ``sitl_plant.batch_jit``): the scalar ``FuzzyBasis.norm2`` per channel and vehicle,
with ``math.exp`` (libm's, as the scalar code) instead of numpy's vectorized exp, and d·d for
d² (numpy's non-exact path does the same). numpy's exp and libm's differ by an ulp now and
then, so this agrees with the numpy path to a few ulps (tests/test_batch.py), and with the
scalar law at least as closely. It exists for speed: the numpy version makes ~40 passes over
(4, N) arrays per control step, a fifth of the batch law's time at N = 10 000.
"""
from __future__ import annotations

import math
import os

try:
    import numba
    prange = numba.prange
except ImportError:          # the numpy path is used
    numba = None
    prange = range


def _norm2_kernel(x1, x2, centers, inv_w2, out):
    """x1, x2, inv_w2, out (4, N); centers (L, 4, N), padded with +inf (rules that add 0)."""
    rows, n = x1.shape
    n_rules = centers.shape[0]
    for i in prange(n):
        for r in range(rows):
            a, b, w = x1[r, i], x2[r, i], inv_w2[r, i]
            m = math.inf
            for k in range(n_rules):
                d1, d2 = a - centers[k, r, i], b - centers[k, r, i]
                e = (d1 * d1 + d2 * d2) * w
                if k == 0 or e < m or e != e:
                    m = e
            tot, sq = 0.0, 0.0
            for k in range(n_rules):
                d1, d2 = a - centers[k, r, i], b - centers[k, r, i]
                s = math.exp(m - (d1 * d1 + d2 * d2) * w)
                if k == 0:
                    tot, sq = s, s * s
                else:
                    tot, sq = tot + s, sq + s * s
            out[r, i] = sq / (tot * tot)


norm2_kernel = (numba.njit(cache=True, parallel=True, error_model="numpy")(_norm2_kernel)
                if numba is not None else None)


def jit_default() -> bool:
    """As ``BatchPlant``: compiled where numba is installed, unless GVAC_BATCH_JIT=0."""
    return norm2_kernel is not None and os.environ.get("GVAC_BATCH_JIT", "1") != "0"
