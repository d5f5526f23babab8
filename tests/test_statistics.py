"""The comparison statistics against hand-computed values."""

import numpy as np
import pytest
from scipy import stats

from sb3_meta.common.statistics import (
    Interval,
    difference_interval,
    interquartile_mean,
    mean_interval,
    probability_of_improvement,
    variance_ratio_interval,
    verdict,
    welch_difference_interval,
)


def test_interquartile_mean_drops_a_quarter_at_each_end():
    assert interquartile_mean([8, 1, 7, 2, 6, 3, 5, 4]) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert interquartile_mean([0, 0, 1, 1, 100]) == pytest.approx(2 / 3)  # the outlier and one 0 cut: 0, 1, 1
    with pytest.raises(ValueError, match="at least 5"):
        interquartile_mean([1, 2, 3, 4])


def test_probability_of_improvement_counts_pairs_and_half_ties():
    assert probability_of_improvement([3, 4], [1, 2]) == 1.0
    assert probability_of_improvement([1, 2], [3, 4]) == 0.0
    # pairs (2 vs 1, 2 vs 2, 0 vs 1, 0 vs 2): one win, one tie, two losses
    assert probability_of_improvement([2, 0], [1, 2]) == pytest.approx((1 + 0.5) / 4)


def test_mean_interval_is_seeded_and_brackets_the_mean():
    values = [1.0, 2.0, 3.0, 4.0, 10.0]
    interval = mean_interval(values, seed=3)
    assert interval.estimate == pytest.approx(4.0)
    assert interval.low < 4.0 < interval.high
    # a percentile bootstrap's bounds are means of resamples: within the data's range
    assert 1.0 <= interval.low and interval.high <= 10.0
    assert mean_interval(values, seed=3) == interval
    assert mean_interval([2.0, 2.0, 2.0]) == Interval(2.0, 2.0, 2.0)
    single = mean_interval([5.0])
    assert single.estimate == 5.0 and np.isnan(single.low) and str(single) == "5.00 (no interval)"


def test_difference_interval_and_its_verdict():
    apart = difference_interval([10.0, 11.0, 12.0], [1.0, 2.0, 3.0])
    assert apart.estimate == pytest.approx(9.0) and apart.low > 0
    assert verdict(apart) == "better" and verdict(apart, higher_is_better=False) == "worse"
    overlapping = difference_interval([1.0, 5.0, 9.0], [2.0, 4.0, 8.0])
    assert overlapping.low < 0 < overlapping.high and verdict(overlapping) == "not significant"
    assert verdict(difference_interval([1.0], [0.0, 1.0])) == "not significant"  # no interval from one seed


def test_no_interval_from_two_values():
    # Two seeds a side, both far apart in the same direction: a percentile bootstrap would span only the
    # range of the resampled means, a "95%" interval excluding zero from two numbers.
    pair = difference_interval([10.0, 11.0], [1.0, 2.0])
    assert pair.estimate == pytest.approx(9.0) and np.isnan(pair.low) and verdict(pair) == "not significant"
    assert np.isnan(mean_interval([1.0, 3.0]).low)
    assert not np.isnan(mean_interval([1.0, 2.0, 3.0]).low)


@pytest.mark.parametrize("bad", [[], [1.0, float("nan")]])
def test_bad_values_name_the_problem(bad):
    with pytest.raises(ValueError, match="empty|non-finite"):
        mean_interval(bad)


def test_welch_interval_from_summary_statistics_matches_scipy_on_the_values():
    a, b = np.array([-30.0, -25.0, -28.0, -35.0, -22.0]), np.array([-31.0, -33.0, -29.0, -30.0])
    expected = stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
    interval = welch_difference_interval(a.mean(), a.std(), 5, b.mean(), b.std(), 4)  # np.std: ddof 0
    assert interval.estimate == pytest.approx(a.mean() - b.mean())
    assert (interval.low, interval.high) == pytest.approx((expected.low, expected.high))
    sample = welch_difference_interval(a.mean(), a.std(ddof=1), 5, b.mean(), b.std(ddof=1), 4, ddof=1)
    assert (sample.low, sample.high) == pytest.approx((expected.low, expected.high))
    assert np.isnan(welch_difference_interval(1.0, 0.0, 1, 0.0, 1.0, 5).low)


def test_variance_ratio_interval_against_the_f_distribution():
    # Ratio 4 with 5 and 5 seeds: F(4, 4) quantiles 0.104 and 9.605 give [4 / 9.605, 4 / 0.104].
    interval = variance_ratio_interval(2.0, 5, 1.0, 5)
    assert interval.estimate == pytest.approx(4.0)
    assert interval.low == pytest.approx(4 / stats.f.ppf(0.975, 4, 4)) and interval.low == pytest.approx(0.4165, abs=1e-3)
    assert interval.high == pytest.approx(4 / stats.f.ppf(0.025, 4, 4)) and interval.high == pytest.approx(38.42, abs=0.01)
    assert interval.low < 1 < interval.high  # 4x the spread, yet not significant with 5 seeds each
