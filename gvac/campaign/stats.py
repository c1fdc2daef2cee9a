"""The campaign report's statistics: Wilson score intervals of failure rates, percentile
bootstrap intervals of medians (of a sample, or of paired differences), quantiles that keep
``inf`` (a run that never recovered) as a value."""
from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion k/n."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / den
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (lo, hi)


def bootstrap_median_ci(x: np.ndarray, rng: np.random.Generator, n_boot: int = 2000,
                        level: float = 0.95) -> tuple[float, float, float]:
    """(median, lower, upper): percentile bootstrap of the median."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    idx = rng.integers(0, x.size, (n_boot, x.size))
    meds = np.median(x[idx], axis=1)
    a = (1.0 - level) / 2.0
    return (float(np.median(x)), float(np.quantile(meds, a)), float(np.quantile(meds, 1.0 - a)))


def quantiles(x, qs=(0.25, 0.5, 0.75, 0.95)) -> list[float]:
    """Sample quantiles of x (NaN dropped; ``inf`` kept: with ``inverted_cdf`` each quantile
    is one of the values, so a quantile among the runs that never recovered is ``inf``)."""
    x = np.asarray(x, dtype=float)
    x = x[~np.isnan(x)]
    if x.size == 0:
        return [math.nan] * len(qs)
    return [float(v) for v in np.quantile(x, qs, method="inverted_cdf")]


def paired_differences(a: dict, b: dict) -> np.ndarray:
    """b[d] − a[d] over the draws d both have a finite value for, in draw order."""
    both = sorted(d for d in a if d in b and math.isfinite(a[d]) and math.isfinite(b[d]))
    return np.array([b[d] - a[d] for d in both], dtype=float)
