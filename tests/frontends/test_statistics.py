"""The campaign statistics against scipy and against published values."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from coop_qp.studies.statistics import (
    mcnemar_exact,
    median,
    normal_quantile,
    paired_differences,
    summarize,
    wilson_interval,
)


@pytest.mark.parametrize(
    ("k", "n"), [(0, 1), (1, 1), (0, 10), (3, 10), (10, 10), (57, 200), (199, 200), (1, 3)]
)
@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_wilson_matches_scipy(k: int, n: int, confidence: float) -> None:
    """The Wilson interval equals scipy's binomtest(...).proportion_ci(method='wilson')."""
    ours = wilson_interval(k, n, confidence)
    ref = stats.binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    assert ours.low == pytest.approx(ref.low, abs=1e-12)
    assert ours.high == pytest.approx(ref.high, abs=1e-12)
    assert 0.0 <= ours.low <= k / n <= ours.high <= 1.0


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
    ],
)
def test_wilson_textbook_values(k: int, n: int, low: float, high: float) -> None:
    """The Wilson 95 % intervals of Newcombe (1998), Table II, to four decimals."""
    ci = wilson_interval(k, n)
    assert (round(ci.low, 4), round(ci.high, 4)) == (low, high)


def test_wilson_zero_trials_and_bad_counts() -> None:
    """No trial gives [0, 1]; impossible counts are refused with the reason."""
    assert (wilson_interval(0, 0).low, wilson_interval(0, 0).high) == (0.0, 1.0)
    with pytest.raises(ValueError, match=r"successes \(3\) cannot exceed trials \(2\)"):
        wilson_interval(3, 2)
    with pytest.raises(ValueError, match="trials must be a non-negative whole number"):
        wilson_interval(0, -1)
    assert normal_quantile(0.95) == pytest.approx(stats.norm.ppf(0.975), rel=1e-12)


@pytest.mark.parametrize(("b", "c"), [(0, 1), (0, 5), (3, 3), (2, 9), (17, 4), (40, 61), (0, 0)])
def test_mcnemar_matches_binomial_test(b: int, c: int) -> None:
    """The exact McNemar p-value is scipy's two-sided binomial test of b of b + c at 1/2."""
    ref = 1.0 if b + c == 0 else stats.binomtest(b, b + c, 0.5).pvalue
    assert mcnemar_exact(b, c) == pytest.approx(ref, rel=1e-12)
    assert mcnemar_exact(b, c) == mcnemar_exact(c, b)


def test_mcnemar_known_value() -> None:
    """Five discordant pairs all one way: p = 2 / 2^5 = 0.0625 (not significant at 5 %)."""
    assert mcnemar_exact(0, 5) == 0.0625
    assert mcnemar_exact(0, 6) == pytest.approx(2 / 64)


def test_paired_differences_skip_missing_pairs() -> None:
    """A pair with a missing or non-finite side is left out; the median is numpy's."""
    d = paired_differences([1.0, 2.0, None, 4.0, float("nan")], [0.5, 3.0, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(d, [0.5, -1.0, 3.0])
    assert median(d) == 0.5
    assert median([]) is None
    with pytest.raises(ValueError, match="equal lengths"):
        paired_differences([1.0], [1.0, 2.0])


def test_summarize_against_sorted_values() -> None:
    """Median, p90 and worst equal numpy's on the finite values; None values do not count."""
    rng = np.random.default_rng(4)
    x = rng.exponential(size=37)
    s = summarize([*x.tolist(), None, float("inf")])
    assert s.n == 37
    assert s.median == pytest.approx(np.sort(x)[18])
    assert s.p90 == pytest.approx(np.quantile(x, 0.9))
    assert s.worst == x.max()
    assert summarize([None]).median is None
