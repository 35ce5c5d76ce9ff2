"""What a rerun skips (wam/sweep/tracking.py): only trials whose config FINISHED in the
experiment; FAILED and KILLED ones are run again. A real sqlite store, no Ray."""

from __future__ import annotations

from click.testing import CliRunner

from wam.sweep import expand, load_sweep
from wam.sweep.commands import sweep as sweep_cli
from wam.sweep.runner import make_plan
from wam.sweep.tracking import Tracker

from .conftest import write_sweep


def test_a_rerun_retries_failed_and_killed_trials_and_skips_only_finished_ones(tmp_path, store):
    """Three seeds recorded as FINISHED, FAILED and KILLED (the driver's own Tracker writes
    the runs). Checks: the next run's plan keeps seeds 1 and 2, and `wam sweep plan` shows
    seed 0 as finished and the other two as will run."""
    path = write_sweep(tmp_path, name="rerun", seeds=[0, 1, 2])
    sweep = load_sweep(path)
    tracker = Tracker(store, sweep)
    trials = expand(sweep)
    parent = tracker.start_sweep(trials)
    for trial, status in zip(trials, ("FINISHED", "FAILED", "KILLED")):
        tracker.end(tracker.start_trial(parent, trial), status, None if status == "FINISHED" else "worker died")

    todo = make_plan(load_sweep(path), Tracker(store, sweep)).todo
    assert [t.seed for t in todo] == [1, 2]
    result = CliRunner().invoke(sweep_cli, ["plan", str(path), "--tracking-uri", store])
    assert result.exit_code == 0, result.output
    rows = [next(line for line in result.output.splitlines() if line.startswith(t.trial_id + " ")) for t in trials]
    assert [row.endswith(state) for row, state in zip(rows, ("finished", "will run", "will run"))] == [True] * 3, rows
    assert "3 planned, 1 already FINISHED in MLflow, 2 will run." in result.output
