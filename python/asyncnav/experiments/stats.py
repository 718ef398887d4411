"""Intervals and tests for success rates (scipy.stats).

Every model of an experiment flies the same numbered worlds (trial t of a seed is the same
world for every pilot), so two models' outcomes at a condition are *paired*: McNemar's exact
test on the discordant trials is the right test, and is reported beside the two-proportion
z-test the paper's style of comparison would use on independent samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy import stats

#: Two-sided level of every interval and the threshold of "significant".
CONFIDENCE = 0.95


def wilson_interval(
    successes: int, trials: int, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """The Wilson score interval (low, high) of a binomial proportion."""
    if trials < 1:
        raise ValueError(f"trials must be >= 1, got {trials}")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must lie in [0, {trials}], got {successes}")
    ci = stats.binomtest(successes, trials).proportion_ci(confidence, method="wilson")
    return float(ci.low), float(ci.high)


def mean_interval(values: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The t interval (low, high) of the mean of ``values`` (nan, nan with fewer than two)."""
    values = np.asarray(values, np.float64)
    if len(values) < 2:
        return math.nan, math.nan
    sem = stats.sem(values)
    if sem == 0:
        m = float(values.mean())
        return m, m
    low, high = stats.t.interval(confidence, len(values) - 1, loc=values.mean(), scale=sem)
    return float(low), float(high)


def two_proportion_test(k1: int, n1: int, k2: int, n2: int) -> tuple[float, float]:
    """(z, two-sided p) of the pooled two-proportion z-test of k1/n1 against k2/n2; (0, 1)
    when both proportions are 0 or both 1 (no variance to test against)."""
    if min(n1, n2) < 1:
        raise ValueError(f"both samples need trials, got {n1} and {n2}")
    pooled = (k1 + k2) / (n1 + n2)
    se = math.sqrt(pooled * (1 - pooled) * (1 / n1 + 1 / n2))
    if se == 0:
        return 0.0, 1.0
    z = (k1 / n1 - k2 / n2) / se
    return float(z), float(2 * stats.norm.sf(abs(z)))


def mcnemar_test(success_a: np.ndarray, success_b: np.ndarray) -> tuple[int, int, float]:
    """McNemar's exact test on paired outcomes (T,) bool: (trials only a succeeded, trials
    only b succeeded, two-sided p from the binomial on the discordant pairs)."""
    a, b = np.asarray(success_a, bool), np.asarray(success_b, bool)
    if a.shape != b.shape:
        raise ValueError(f"paired outcomes must have one shape, got {a.shape} and {b.shape}")
    only_a, only_b = int(np.sum(a & ~b)), int(np.sum(~a & b))
    if only_a + only_b == 0:
        return 0, 0, 1.0
    p = stats.binomtest(only_a, only_a + only_b, 0.5).pvalue
    return only_a, only_b, float(p)


def holm_adjusted(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values of a family of tests, in their order: the i-th
    smallest (from 0) of the m p-values times m - i, made non-decreasing in that order and
    capped at 1. A test is significant at level alpha over the whole family (the chance of any
    false "significant" at most alpha) when its adjusted p is below alpha. NaN entries (no
    test) stay NaN and are not counted in m. Written out: scipy has no Holm correction, and
    statsmodels, which has, is a large dependency for these lines."""
    values = np.asarray(p_values, np.float64)
    out = np.full(values.shape, math.nan)
    tested = np.flatnonzero(~np.isnan(values))
    order = tested[np.argsort(values[tested], kind="stable")]
    m = len(order)
    running = 0.0
    for i, k in enumerate(order):
        running = max(running, min(1.0, (m - i) * values[k]))
        out[k] = running
    return out.tolist()
