"""Success on a real robot, attached to the trial run that trained the policy (Table II).

A lab runs a trained policy on its robot (e.g. `wam run` with its own Robot adapter) and
records what happened: `wam trials record` writes, on the trial's MLflow run,

    tag  wam.robot.<task>        {"successes": k, "episodes": n, "checkpoint": path, "recorded": ISO time}
    artifact robot/<task>.json   the same with the per-episode notes

A second record of the same task replaces the first (the tag holds the latest evaluation, the
artifact of each is kept under its time). The report reads the tags (wam.report.collect).
"""

from __future__ import annotations

import datetime as dt
import json
import re
import tempfile
from pathlib import Path
from typing import Any

from mlflow.tracking import MlflowClient

from wam import schema

TASK_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def outcome_tag(task: str) -> str:
    return f"{schema.ROBOT_OUTCOME}{task}"


def find_trial_run(client: MlflowClient, experiment: str, trial_id: str) -> str:
    """The run id of the FINISHED trial run `trial_id` of `experiment` (its latest, if rerun);
    ValueError naming what was looked for otherwise."""
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        raise ValueError(f"no MLflow experiment {experiment!r} at {client.tracking_uri}")
    query = f"tags.`{schema.ROLE}` = '{schema.ROLE_TRIAL}' and tags.`{schema.TRIAL_ID}` = '{trial_id}'"
    runs = [
        r
        for r in client.search_runs([exp.experiment_id], query, order_by=["start_time DESC"])
        if r.info.status == "FINISHED"
    ]
    if not runs:
        raise ValueError(f"experiment {experiment!r} has no FINISHED trial run {trial_id!r} (see `wam sweep status`)")
    return runs[0].info.run_id


def record_outcome(
    client: MlflowClient,
    run_id: str,
    task: str,
    successes: int,
    episodes: int,
    checkpoint: str = "",
    notes: tuple[str, ...] = (),
) -> dict[str, Any]:
    """Attach k successes of n episodes on the robot task `task` to trial run `run_id` (module
    docstring); ValueError for counts that cannot be, a task name that is not a plain word, or
    a run that is not a trial run. Returns the record."""
    if not TASK_PATTERN.match(task):
        raise ValueError(f"--task {task!r}: letters, digits, '_', '.', '-' only (it becomes an MLflow tag name)")
    if episodes < 1 or not 0 <= successes <= episodes:
        raise ValueError(
            f"--successes {successes} of --episodes {episodes}: need 0 <= successes <= episodes and episodes >= 1"
        )
    run = client.get_run(run_id)
    if run.data.tags.get(schema.ROLE) != schema.ROLE_TRIAL:
        raise ValueError(f"run {run_id} is not a trial run (tag {schema.ROLE}={run.data.tags.get(schema.ROLE)!r})")
    recorded = dt.datetime.now(dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    record = {"successes": successes, "episodes": episodes, "checkpoint": checkpoint, "recorded": recorded}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{task}.{recorded.replace(':', '')}.json"
        path.write_text(json.dumps({**record, "task": task, "notes": list(notes)}, indent=2))
        client.log_artifact(run_id, str(path), "robot")
    client.set_tag(run_id, outcome_tag(task), json.dumps(record))
    return record


def outcomes_of(tags: dict[str, str]) -> dict[str, tuple[int, int]]:
    """{robot task: (successes, episodes)} from a run's tags (malformed records are skipped)."""
    out = {}
    for key, value in tags.items():
        if key.startswith(schema.ROBOT_OUTCOME):
            try:
                record = json.loads(value)
                out[key[len(schema.ROBOT_OUTCOME) :]] = (int(record["successes"]), int(record["episodes"]))
            except (ValueError, KeyError, TypeError):
                continue
    return out
