"""The interquartile mean of the statistics table (wam/report/stats.py): int(n/4) scores are
cut from each end, truncated, so a 3-seed cell keeps all three and a skewed sample shows it."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from wam.report.stats import iqm, method_intervals


@pytest.mark.parametrize(
    "scores, expected",
    [
        ([0.0, 0.1, 1.0], (0.0 + 0.1 + 1.0) / 3),  # n=3: nothing cut (not 0.1, the median)
        ([0.0, 0.1, 0.2, 0.3, 0.9, 1.0], (0.1 + 0.2 + 0.3 + 0.9) / 4),  # n=6: one cut each end
        ([0.0, 0.0, 0.1, 0.2, 0.3, 0.9, 1.0], (0.0 + 0.1 + 0.2 + 0.3 + 0.9) / 5),  # n=7: one each end
    ],
)
def test_iqm_of_skewed_small_samples_truncates_the_cut(scores, expected):
    """Skewed samples of 3, 6 and 7 scores, where cutting round(n/4) instead of int(n/4)
    gives another number; the order of the scores does not matter."""
    assert iqm(np.array(scores[::-1])) == pytest.approx(expected)
    rows = np.array([scores, scores[::-1]])
    np.testing.assert_allclose(iqm(rows, axis=1), [expected, expected])


def test_statistics_table_iqm_of_three_seeds_is_their_mean():
    """What the report prints for a method with three seeds on one task, 0 %, 10 % and 100 %:
    IQM 36.7 %, not the median."""
    trials = pd.DataFrame(
        [
            {"variant": "agile_wam", "task": "peg_insertion", "seed": s, "status": "FINISHED", "success_rate_best": x}
            for s, x in enumerate((0.0, 0.1, 1.0))
        ]
    )
    row = method_intervals(trials, "success_rate_best", n_boot=200).iloc[0]
    assert row["iqm"] == pytest.approx(1.1 / 3) and row["n_runs"] == 3
