"""The report's confidence intervals (wam/report/stats.py) against independent references:
Wilson's interval of a success rate (scipy) and the bootstrap's percentile interval of a mean
(the normal approximation)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binomtest, norm

from wam.report.stats import stratified_bootstrap, wilson_interval


@pytest.mark.parametrize("k, n", [(0, 10), (1, 1), (5, 10), (3, 20), (17, 20), (10, 10), (1, 50)])
def test_wilson_interval_is_scipys_wilson_score_interval(k, n):
    """The binomial band of the learning curves, k successes of n rollouts: the same interval as
    scipy's binomtest(k, n).proportion_ci(method="wilson"), clipped to [0, 1] at 0 or n successes."""
    reference = binomtest(k, n).proportion_ci(0.95, method="wilson")
    assert wilson_interval(k, n) == pytest.approx((reference.low, reference.high), abs=1e-9)


def test_wilson_interval_of_the_docstring_and_of_no_rollouts():
    """10 of 20 rollouts give (0.30, 0.70) as the docstring says; no rollouts give no interval."""
    assert wilson_interval(10, 20) == pytest.approx((0.2993, 0.7007), abs=1e-4)
    assert np.isnan(wilson_interval(0, 0)).all()


@pytest.mark.parametrize("confidence", [None, 0.8, 0.99])
def test_bootstrap_interval_of_a_mean_spans_the_normal_quantiles(confidence):
    """One task, 40 evenly spread scores, the mean as statistic: the bootstrap means are close
    to normal with sd = population sd / sqrt(40), so the interval spans 2 z standard errors,
    z the normal quantile of the confidence (default 95 %: z = 1.96) within 3 %; the wrong tail
    share (e.g. 10 % or 1.7 % per side for a 95 % interval) is 17 % narrower or 8 % wider."""
    scores = np.linspace(0.0, 1.0, 40)
    kwargs = {} if confidence is None else {"confidence": confidence}
    point, low, high = stratified_bootstrap(
        [scores], statistic=lambda x, axis=-1: np.mean(x, axis=axis), n_boot=20000, seed=0, **kwargs
    )
    z = norm.ppf(0.5 + (confidence or 0.95) / 2)
    assert high - low == pytest.approx(2 * z * scores.std() / np.sqrt(len(scores)), rel=0.03)
    assert low < point < high and point == pytest.approx(0.5)


def test_wilson_interval_stays_a_proportion_for_every_count():
    """All successes or none put a bound exactly on 1 or 0 (not 1.0000000000000002, which the
    formula gives for 16 of 16 in floating point): a band a plot clips, a table prints as 100.00."""
    for n in range(1, 101):
        for k in range(n + 1):
            low, high = wilson_interval(k, n)
            assert 0.0 <= low <= k / n <= high <= 1.0, (k, n)


@pytest.mark.parametrize(
    "k, n, expected",
    [
        (0, 10, (0.0, 0.2775328)),
        (3, 20, (0.0523687, 0.3604189)),
        (17, 20, (0.6395811, 0.9476313)),
        (1, 50, (0.0035393, 0.1049544)),
        (12.000000000000002, 20.0, (0.3865815, 0.7811935)),  # a pooled rate x rollouts sum: 12 of 20
    ],
)
def test_wilson_interval_keeps_the_values_of_the_score_formula(k, n, expected):
    """Fixed values of Wilson's formula (centre +- z sqrt(p(1-p)/n + z^2/4n^2), over 1 + z^2/n, z = 1.96),
    as the hand-written interval gave them before scipy computed it."""
    assert wilson_interval(k, n) == pytest.approx(expected, abs=1e-7)


def test_the_normal_quantiles_and_a_sizing_keep_their_values():
    from wam.report.stats import Z_95, Z_POWER_80, pairs_needed

    assert (Z_95, Z_POWER_80) == pytest.approx((1.959963984540054, 0.8416212335729143), abs=1e-12)
    assert (pairs_needed(0.1, 0.2), pairs_needed(0.05, 0.3)) == (32, 283)
