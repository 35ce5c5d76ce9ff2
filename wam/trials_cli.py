"""`wam trials record`: attach a trial's success on a real robot to its MLflow run (Table II)."""

from __future__ import annotations

import click

from wam.cli_support import clean_errors


@click.group("trials")
def trials() -> None:
    """Outcomes of trained policies outside the simulator."""


@trials.command("record")
@click.argument("trial")
@click.option("--experiment", default=None, help="MLflow experiment of the trial (with a trial id; not with --run-id).")
@click.option("--run-id", "run_id", is_flag=True, help="TRIAL is an MLflow run id, not a trial id.")
@click.option("--task", required=True, help="The robot task, e.g. peg_insertion_real (a column of Table II).")
@click.option("--successes", type=int, required=True)
@click.option("--episodes", type=int, required=True)
@click.option("--checkpoint", default="", help="The checkpoint or export that ran on the robot.")
@click.option("--note", "notes", multiple=True, help="A per-episode note, repeatable (kept in the run's artifacts).")
@click.option(
    "--tracking-uri", default=None, help="MLflow store (default: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db)."
)
@clean_errors
def record_command(trial, experiment, run_id, task, successes, episodes, checkpoint, notes, tracking_uri):
    """Record SUCCESSES of EPISODES on the robot for TRIAL (a trial id such as
    agile_wam.peg_real.s0 with --experiment, or a run id with --run-id); `wam report` draws
    Table II from the records."""
    from wam.tracking.outcomes import find_trial_run, record_outcome
    from wam.tracking.store import connect, resolve_uri

    client = connect(resolve_uri(tracking_uri))
    if not run_id and experiment is None:
        raise ValueError("give --experiment with a trial id, or --run-id with a run id")
    run = trial if run_id else find_trial_run(client, experiment, trial)
    record = record_outcome(client, run, task, successes, episodes, checkpoint, tuple(notes))
    click.echo(f"recorded {task}: {record['successes']}/{record['episodes']} on run {run}")
