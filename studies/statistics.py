"""Interval estimates the studies share (numpy only, no plotting): the Wilson score interval of
a success rate, and a percentile bootstrap that resamples whole groups (runs) of values."""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

CONFIDENCE = 0.95
"""-. Coverage of every interval here."""
Z95 = 1.959963984540054
"""-. The standard normal quantile of (1 + CONFIDENCE) / 2."""
BOOTSTRAP_SAMPLES = 2000
"""Resamples of `bootstrap_interval` by default."""


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float | None, float | None]:
    """Wilson score interval of a binomial proportion (None, None) for n = 0."""
    if n <= 0:
        return None, None
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_interval(groups: Sequence[Sequence[float]], statistic: Callable[[np.ndarray], float],
                       seed: int = 0, samples: int = BOOTSTRAP_SAMPLES) -> tuple[float | None, ...]:
    """(estimate, low, high): `statistic` of the pooled values of `groups`, and its percentile
    bootstrap 95% interval resampling whole groups (runs) with replacement. None without values."""
    groups = [np.asarray(g, dtype=float) for g in groups if len(g)]
    if not groups:
        return None, None, None
    estimate = float(statistic(np.concatenate(groups)))
    rng = np.random.default_rng(seed)
    stats = np.empty(samples)
    for b in range(samples):
        pick = rng.integers(0, len(groups), len(groups))
        stats[b] = statistic(np.concatenate([groups[i] for i in pick]))
    alpha = (1.0 - CONFIDENCE) / 2
    low, high = np.quantile(stats, (alpha, 1.0 - alpha))
    return estimate, float(low), float(high)
