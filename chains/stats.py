"""Exact tests for comparing our counts with the thesis's, from scipy.stats."""
from __future__ import annotations

from scipy.stats import binomtest


def binomial_p(k: int, n: int, p: float) -> float:
    """Two-sided exact binomial test: P(a count at most as probable as k | n, p) (scipy.stats.binomtest).

    Answers "would a sample of n runs of our model give a count as far from ours as k?", e.g. k the
    thesis's 4 failed chains of 10 and p our pooled failure rate. n = 0: nothing to test, 1.
    """
    if not 0 <= k <= n:
        raise ValueError(f"k must lie in 0..{n}, got {k}")
    return 1.0 if n == 0 else float(binomtest(k, n, p).pvalue)


def sign_test(later: int, earlier: int) -> float:
    """Two-sided exact sign test: ``later`` of ``later + earlier`` paired comparisons under p = 1/2 (ties dropped)."""
    return binomial_p(later, later + earlier, 0.5)


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a proportion k / n (scipy.stats.binomtest(...).proportion_ci); n = 0: (0, 1)."""
    if n == 0:
        return 0.0, 1.0
    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)
