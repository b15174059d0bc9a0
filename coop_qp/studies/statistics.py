"""The statistics of a campaign: how sure a success rate is, and whether two strategies differ.

Closed forms over counts, with the standard library only (no statistics package):

- :func:`wilson_interval`: the Wilson score interval of a binomial proportion (Wilson 1927).
  Unlike the normal ("Wald") interval it stays inside [0, 1] and is not empty at 0 or N
  successes out of N, which is where a good strategy on an easy task lives.
- :func:`mcnemar_exact`: the exact McNemar test on paired successes: of the trials where only
  one of two strategies succeeded (the discordant pairs, ``b`` and ``c``), the two-sided
  binomial test of ``b`` out of ``b + c`` against 1/2. The trials where both succeeded or both
  failed say nothing about which is better and do not enter.
- :func:`paired_differences` and :func:`median`: the median of ``x_k - y_k`` over the trials
  where both values are finite (same seed, same world), the robust paired effect size.
- :func:`summarize`: median, 90th percentile and worst value of one metric over trials.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

CONFIDENCE = 0.95  # of every interval a campaign reports


@dataclass(frozen=True)
class Interval:
    """A confidence interval of a proportion.

    Attributes:
        low: lower end [-], in [0, 1].
        high: upper end [-], in [0, 1].
        confidence: its nominal coverage [-] (0.95).
    """

    low: float
    high: float
    confidence: float = CONFIDENCE


def _check_counts(successes: int, trials: int) -> None:
    for name, v in (("successes", successes), ("trials", trials)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
            raise ValueError(f"{name} must be a non-negative whole number, got {v!r}.")
    if successes > trials:
        raise ValueError(f"successes ({successes}) cannot exceed trials ({trials}).")


def normal_quantile(confidence: float) -> float:
    """The two-sided standard normal quantile ``z`` of a confidence level (1.96 for 0.95)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"a confidence level is between 0 and 1, got {confidence!r}.")
    return statistics.NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson_interval(successes: int, trials: int, confidence: float = CONFIDENCE) -> Interval:
    """The Wilson score interval of ``successes`` out of ``trials``.

    With ``p = k / n`` and ``z`` the normal quantile of the confidence::

        centre = (p + z^2 / (2 n)) / (1 + z^2 / n)
        half   = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / (4 n^2))

    Zero trials give the uninformative [0, 1].

    Raises:
        ValueError: negative or non-integer counts, more successes than trials, or a
            confidence outside (0, 1).
    """
    _check_counts(successes, trials)
    z = normal_quantile(confidence)
    if trials == 0:
        return Interval(0.0, 1.0, confidence)
    n = float(trials)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2.0 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n))
    # The closed form is exact at the ends; clip the rounding of k = 0 and k = n.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return Interval(low, high, confidence)


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """The two-sided p-value of the exact McNemar test.

    Args:
        only_a: paired trials where the first strategy succeeded and the second did not.
        only_b: paired trials where the second succeeded and the first did not.

    Returns:
        ``min(1, 2 * P[X <= min(b, c)])`` for ``X ~ Binomial(b + c, 1/2)``; 1 when there is
        no discordant pair (nothing tells the strategies apart).

    Raises:
        ValueError: a negative or non-integer count.
    """
    _check_counts(0, only_a)
    _check_counts(0, only_b)
    n = only_a + only_b
    if n == 0:
        return 1.0
    k = min(only_a, only_b)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


def paired_differences(x: Sequence[float | None], y: Sequence[float | None]) -> np.ndarray:
    """``x_k - y_k`` for the pairs where both are finite numbers (None: no value).

    Raises:
        ValueError: ``x`` and ``y`` have different lengths (they are not paired).
    """
    if len(x) != len(y):
        raise ValueError(f"paired values need equal lengths, got {len(x)} and {len(y)}.")
    a = np.array([np.nan if v is None else float(v) for v in x], dtype=float)
    b = np.array([np.nan if v is None else float(v) for v in y], dtype=float)
    d = a - b
    return d[np.isfinite(d)]


def median(values: Sequence[float] | np.ndarray) -> float | None:
    """The median of the values (the mean of the two middle ones for an even count); None
    for no value."""
    v = np.asarray(values, dtype=float)
    return float(np.median(v)) if v.size else None


@dataclass(frozen=True)
class Spread:
    """One metric over the trials that have it.

    Attributes:
        n: trials with a finite value.
        median: the median.
        p90: the 90th percentile (linear interpolation between order statistics).
        worst: the largest value (every metric summarized is "smaller is better").
    """

    n: int
    median: float | None
    p90: float | None
    worst: float | None


def summarize(values: Sequence[float | None]) -> Spread:
    """Median, 90th percentile and worst (largest) of the finite values (None: no value)."""
    v = np.array([np.nan if x is None else float(x) for x in values], dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return Spread(0, None, None, None)
    return Spread(int(v.size), float(np.median(v)), float(np.percentile(v, 90.0)), float(np.max(v)))
