"""The verdict an ablation line gives (wam/report/build.py): resolved exactly when the paired
t interval excludes 0, on either side."""

from __future__ import annotations

import pytest

from wam.report.build import _sizing


@pytest.mark.parametrize(
    "low, high, verdict",
    [
        (0.005, 0.10, "resolved"),  # all above 0, by less than one point
        (-0.10, -0.005, "resolved"),  # all below 0
        (0.0, 0.10, "not resolved"),  # touches 0
        (-0.10, 0.0, "not resolved"),
        (-0.10, 0.10, "not resolved"),
    ],
)
def test_a_difference_is_resolved_only_when_its_interval_excludes_zero(low, high, verdict):
    line = _sizing({"delta": (low + high) / 2 or 0.01, "sd": 0.05, "t_low": low, "t_high": high})
    assert f": {verdict}" in line and (verdict == "not resolved" or ": not resolved" not in line)
