"""Statistics for comparisons over seeds that a reviewer accepts: means with bootstrap confidence intervals, the
interquartile mean, the probability of improvement, and a verdict that needs the interval of a difference to
exclude zero.

After Agarwal et al. (2021), "Deep Reinforcement Learning at the Edge of the Statistical Precipice"
(https://arxiv.org/abs/2108.13264): few seeds call for interval estimates, not point estimates; the interquartile
mean is robust to one outlying seed; the probability of improvement says how often one method beats the other.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

#: the interquartile mean needs this many values to mean something (with fewer it drops half of very few seeds)
MIN_VALUES_FOR_IQM = 5


@dataclass(frozen=True)
class Interval:
    """
    An estimate with its confidence interval.

    :param estimate: the statistic on the data (a mean, or a difference of means)
    :param low: lower bound of the interval (``nan`` with fewer than 2 values: no interval)
    :param high: upper bound
    :param confidence: the interval's confidence level
    """

    estimate: float
    low: float
    high: float
    confidence: float = 0.95

    def excludes_zero(self) -> bool:
        """:return: whether the whole interval lies on one side of zero"""
        return bool(self.low > 0 or self.high < 0)

    def __str__(self) -> str:
        if np.isnan(self.low):
            return f"{self.estimate:.2f} (no interval)"
        return f"{self.estimate:.2f} [{self.low:.2f}, {self.high:.2f}]"


#: the fewest values a side that get a bootstrap interval: the percentile bootstrap of two values spans the range of
#: their resampled means, which excludes zero whenever both agree in sign, a "95%" claim from two numbers
MIN_VALUES_FOR_INTERVAL = 3


def _values(values: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    array = np.asarray(values, dtype=np.float64).ravel()
    if array.size == 0:
        raise ValueError(f"{name} is empty: a statistic needs at least one value.")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} holds non-finite values ({array.tolist()}): drop failed runs before comparing.")
    return array


def mean_interval(
    values: Sequence[float] | np.ndarray, confidence: float = 0.95, n_resamples: int = 10_000, seed: int = 0
) -> Interval:
    """
    The mean with a bootstrap confidence interval (scipy's ``stats.bootstrap``, percentile method, which stays
    defined for the few values of a seed sweep).

    :param values: one value per seed; with fewer than :data:`MIN_VALUES_FOR_INTERVAL`, no interval (NaN bounds)
    :param confidence: confidence level
    :param n_resamples: bootstrap resamples
    :param seed: seed of the resampling (the same data and seed give the same interval)
    """
    array = _values(values, "values")
    mean = float(array.mean())
    if array.size < MIN_VALUES_FOR_INTERVAL:
        return Interval(mean, np.nan, np.nan, confidence)
    if np.all(array == array[0]):
        return Interval(mean, mean, mean, confidence)
    result = stats.bootstrap(
        (array,), np.mean, confidence_level=confidence, n_resamples=n_resamples, method="percentile", rng=seed
    )
    return Interval(mean, float(result.confidence_interval.low), float(result.confidence_interval.high), confidence)


def difference_interval(
    values: Sequence[float] | np.ndarray,
    baseline: Sequence[float] | np.ndarray,
    confidence: float = 0.95,
    n_resamples: int = 10_000,
    seed: int = 0,
) -> Interval:
    """
    ``mean(values) - mean(baseline)`` with a bootstrap confidence interval, the two samples resampled independently
    (separate seeds of two methods are not paired).

    :param values: one value per seed of the method; with fewer than :data:`MIN_VALUES_FOR_INTERVAL` on either
        side, no interval (NaN bounds, so no verdict but "not significant")
    :param baseline: one value per seed of the baseline
    """
    a, b = _values(values, "values"), _values(baseline, "baseline")
    difference = float(a.mean() - b.mean())
    if min(a.size, b.size) < MIN_VALUES_FOR_INTERVAL:
        return Interval(difference, np.nan, np.nan, confidence)
    if np.all(a == a[0]) and np.all(b == b[0]):
        return Interval(difference, difference, difference, confidence)
    result = stats.bootstrap(
        (a, b),
        lambda x, y, axis=-1: np.mean(x, axis=axis) - np.mean(y, axis=axis),
        confidence_level=confidence,
        n_resamples=n_resamples,
        method="percentile",
        paired=False,
        rng=seed,
    )
    return Interval(difference, float(result.confidence_interval.low), float(result.confidence_interval.high), confidence)


def welch_difference_interval(
    mean: float,
    std: float,
    n: int,
    baseline_mean: float,
    baseline_std: float,
    baseline_n: int,
    confidence: float = 0.95,
    ddof: int = 0,
) -> Interval:
    """
    ``mean - baseline_mean`` with Welch's t confidence interval, from summary statistics only: for reports that kept
    each cell's mean and spread over seeds but not the seeds' values (where the values are at hand, prefer
    :func:`difference_interval`).

    :param mean: the method's mean over its ``n`` seeds
    :param std: their standard deviation, computed with ``ddof``
    :param n: number of seeds
    :param baseline_mean: likewise for the baseline
    :param baseline_std: likewise
    :param baseline_n: likewise
    :param confidence: confidence level
    :param ddof: the delta degrees of freedom the stds were computed with (0: ``np.std``'s default, as in the sweep
        reports; 1: the sample standard deviation)
    """
    difference = float(mean - baseline_mean)
    if n < 2 or baseline_n < 2:
        return Interval(difference, np.nan, np.nan, confidence)
    # The squared standard errors, from the sample variances s^2 = std^2 (n - ddof) / (n - 1).
    var_a = std**2 * (n - ddof) / (n - 1) / n
    var_b = baseline_std**2 * (baseline_n - ddof) / (baseline_n - 1) / baseline_n
    se = float(np.sqrt(var_a + var_b))
    if se == 0:
        return Interval(difference, difference, difference, confidence)
    dof = (var_a + var_b) ** 2 / (var_a**2 / (n - 1) + var_b**2 / (baseline_n - 1))
    half = float(stats.t.ppf(0.5 + confidence / 2, dof)) * se
    return Interval(difference, difference - half, difference + half, confidence)


def variance_ratio_interval(std: float, n: int, baseline_std: float, baseline_n: int, confidence: float = 0.95) -> Interval:
    """
    ``std^2 / baseline_std^2`` with the F-distribution confidence interval of a ratio of two normal variances (the
    ``ddof`` of the stds cancels when both use the same one and the same ``n``; pass sample stds otherwise).

    :return: the ratio's interval; below 1 throughout means a significantly smaller spread
    """
    if n < 2 or baseline_n < 2 or baseline_std == 0:
        return Interval(np.nan, np.nan, np.nan, confidence)
    ratio = float(std**2 / baseline_std**2)
    tail = (1 - confidence) / 2
    low = ratio / float(stats.f.ppf(1 - tail, n - 1, baseline_n - 1))
    high = ratio / float(stats.f.ppf(tail, n - 1, baseline_n - 1))
    return Interval(ratio, low, high, confidence)


def interquartile_mean(values: Sequence[float] | np.ndarray) -> float:
    """
    The mean of the middle 50% of the values (scipy's ``trim_mean`` cutting a quarter at each end).

    :raises ValueError: with fewer than :data:`MIN_VALUES_FOR_IQM` values
    """
    array = _values(values, "values")
    if array.size < MIN_VALUES_FOR_IQM:
        raise ValueError(f"the interquartile mean needs at least {MIN_VALUES_FOR_IQM} values, got {array.size}.")
    return float(stats.trim_mean(array, 0.25))


def probability_of_improvement(values: Sequence[float] | np.ndarray, baseline: Sequence[float] | np.ndarray) -> float:
    """
    ``P(X > Y) + P(X = Y) / 2`` for ``X`` a seed of the method and ``Y`` one of the baseline, over all pairs (the
    Mann-Whitney statistic divided by the number of pairs): 0.5 is no difference, 1 always better.
    """
    a, b = _values(values, "values"), _values(baseline, "baseline")
    greater = (a[:, None] > b[None, :]).sum()
    ties = (a[:, None] == b[None, :]).sum()
    return float((greater + 0.5 * ties) / (a.size * b.size))


def verdict(difference: Interval, higher_is_better: bool = True) -> str:
    """
    :param difference: the interval of ``method - baseline``
    :param higher_is_better: whether a larger value is an improvement (returns) or not (losses, spreads)
    :return: ``"better"`` or ``"worse"`` when the interval excludes zero, ``"not significant"`` otherwise (also
        when there is no interval)
    """
    if np.isnan(difference.low) or not difference.excludes_zero():
        return "not significant"
    above = difference.low > 0
    return "better" if above == higher_is_better else "worse"
