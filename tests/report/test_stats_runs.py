"""Which run a table cell counts when a (variant, task, seed) was run more than once, e.g.
agile_wam as the reference of every study (wam/report/stats.py unique_runs): a run of the
preferred study first, else a FINISHED one."""

from __future__ import annotations

import pandas as pd
import pytest

from wam.report.stats import unique_runs


def _run(study: str, status: str) -> dict:
    best = 0.9 if status == "FINISHED" else None
    return {
        "variant": "agile_wam",
        "task": "peg_insertion",
        "seed": 0,
        "study": study,
        "status": status,
        "success_rate_best": best,
    }


@pytest.mark.parametrize(
    "runs, kept",
    [
        ([("world_model", "FINISHED"), ("policies", "FAILED")], ("policies", "FAILED")),  # the study wins
        ([("world_model", "FAILED"), ("horizons", "FINISHED")], ("horizons", "FINISHED")),  # then FINISHED
        ([("world_model", "RUNNING"), ("horizons", "FINISHED")], ("horizons", "FINISHED")),  # any other status
        ([("world_model", "KILLED"), ("horizons", "FINISHED")], ("horizons", "FINISHED")),
        ([("a_study", "FINISHED"), ("policies", "FINISHED")], ("policies", "FINISHED")),  # not by name order
        ([("z_study", "FINISHED"), ("policies", "FINISHED")], ("policies", "FINISHED")),
    ],
)
def test_one_run_per_variant_task_seed_preferring_the_study_then_finished(runs, kept):
    """Two runs of the same (variant, task, seed), prefer_study="policies". Checks: one row is
    left, the preferred study's run if there is one, otherwise the FINISHED one."""
    rows = unique_runs(pd.DataFrame([_run(*r) for r in runs]), prefer_study="policies")
    assert [(r.study, r.status) for r in rows.itertuples()] == [kept]
