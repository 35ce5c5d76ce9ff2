"""Which attempt of a retried trial the report counts (wam/report/collect.py): the best
status wins whatever the order: FINISHED, RUNNING, SCHEDULED, FAILED, KILLED."""

from __future__ import annotations

import time

import pytest
from conftest import TrialSpec, log_sweep

from wam.report.collect import collect_sweep, resolve_sweep


@pytest.mark.parametrize(
    "earlier, later",
    [
        ("FINISHED", "FAILED"),
        ("FINISHED", "KILLED"),
        ("FINISHED", "RUNNING"),
        ("RUNNING", "FAILED"),
        ("RUNNING", "SCHEDULED"),
        ("SCHEDULED", "FAILED"),
        ("FAILED", "KILLED"),
    ],
)
def test_a_worse_later_attempt_does_not_replace_a_better_earlier_one(store, earlier, later):
    """The trial ran once (`earlier`), then a second sweep run attempted it again and ended
    `later`. Checks: the report's trial row has the earlier attempt's status and success
    rate, and counts two attempts."""
    client, _, root = store
    name = f"again-{earlier}-{later}".lower()

    def attempt(status: str, best: float | None) -> TrialSpec:
        return TrialSpec(
            "vita",
            "peg_insertion",
            0,
            best=best,
            final=best,
            status=status,
            failure="ray worker died" if status in ("FAILED", "KILLED") else "",
        )

    log_sweep(client, root, name, name, [attempt(earlier, 0.7 if earlier == "FINISHED" else None)])
    time.sleep(0.01)  # the later attempt starts strictly later
    log_sweep(client, root, name, name, [attempt(later, None)])
    trials = collect_sweep(client, resolve_sweep(name, name)).trials.set_index("trial_id")
    row = trials.loc["main-vita-peg_insertion-s0"]
    assert (row["status"], row["attempts"]) == (earlier, 2)
    if earlier == "FINISHED":
        assert row["success_rate_best"] == pytest.approx(0.7)


def test_of_two_attempts_with_the_same_status_the_later_one_counts(store):
    """Two FAILED attempts: the report names the later failure, the one a rerun would fix."""
    client, _, root = store
    for failure in ("OOM at step 10", "loss is nan at step 20"):
        attempt = TrialSpec("vita", "peg_insertion", 0, status="FAILED", failure=failure)
        log_sweep(client, root, "again-failed", "again-failed", [attempt])
        time.sleep(0.01)  # the later attempt starts strictly later
    row = collect_sweep(client, resolve_sweep("again-failed", "again-failed")).trials.iloc[0]
    assert (row["failure"], row["attempts"]) == ("loss is nan at step 20", 2)
