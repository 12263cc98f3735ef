"""Small exact tests for comparing our counts with the thesis's (no scipy needed)."""
from __future__ import annotations

import math


def binomial_pmf(k: int, n: int, p: float) -> float:
    return math.comb(n, k) * p ** k * (1.0 - p) ** (n - k)


def binomial_p(k: int, n: int, p: float) -> float:
    """Two-sided exact binomial test: P(a count at most as probable as k | n, p), the usual definition.

    Answers "would a sample of n runs of our model give a count as far from ours as k?", e.g. k the
    thesis's 4 failed chains of 10 and p our pooled failure rate.
    """
    if not 0 <= k <= n:
        raise ValueError(f"k must lie in 0..{n}, got {k}")
    observed = binomial_pmf(k, n, p)
    tail = sum(q for q in (binomial_pmf(i, n, p) for i in range(n + 1)) if q <= observed * (1 + 1e-9))
    return min(1.0, tail)


def sign_test(later: int, earlier: int) -> float:
    """Two-sided exact sign test: ``later`` of ``later + earlier`` paired comparisons under p = 1/2 (ties dropped)."""
    n = later + earlier
    return 1.0 if n == 0 else binomial_p(min(later, earlier), n, 0.5)


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval (95% by default) of a proportion k / n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)
