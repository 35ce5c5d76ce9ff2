"""collect.metric_histories reads the histories a report draws many runs at a time: from a
sqlite store in as many SQL statements for 40 runs as for 4, from a tracking server (`wam server`
on PostgreSQL, with and without basic-auth) in one request per 100 runs and key; what it
reads is MLflow's own history of each run, also where the store cuts an answer off."""

from __future__ import annotations

import time

import pandas as pd
import pytest
from mlflow import MlflowClient
from mlflow.entities import Metric

from tests.lab_servers import LAB_ADMIN
from tests.statements import Statements
from wam import schema
from wam.report import collect

STEPS = (0, 100, 200, 300)


def log_runs(client: MlflowClient, experiment: str, n: int, steps=STEPS) -> pd.DataFrame:
    """`n` trial runs, each with a history of every HISTORY_KEYS metric at `steps` (and one
    metric no report draws); the trials table collect_sweep would give for them."""
    exp_id = client.create_experiment(f"{experiment}-{time.time_ns()}")
    now, rows = schema.now_ms(), []
    for i in range(n):
        run_id = client.create_run(exp_id, tags={schema.ROLE: schema.ROLE_TRIAL}).info.run_id
        keys = (*collect.HISTORY_KEYS, schema.GRAD_NORM)
        points = [Metric(k, 0.01 * i + j, now + j, step) for j, step in enumerate(steps) for k in keys]
        client.log_batch(run_id, metrics=points)
        rows.append({"trial_id": f"t{i}", "variant": "v", "study": "", "task": "peg", "seed": i, "status": "FINISHED"})
        rows[-1]["run_id"] = run_id
    return pd.DataFrame(rows)


def per_run(client: MlflowClient, trials: pd.DataFrame) -> list[tuple]:
    """(trial, key, step, value) of MLflow's per-run history of every report key."""
    return sorted(
        (t.trial_id, key, m.step, m.value)
        for t in trials.itertuples()
        for key in collect.HISTORY_KEYS
        for m in client.get_metric_history(t.run_id, key)
    )


def read(client: MlflowClient, trials: pd.DataFrame) -> list[tuple]:
    found = collect.metric_histories(client, trials)
    return sorted(zip(found["trial_id"], found["key"], found["step"], found["value"]))


def test_a_sqlite_stores_histories_take_as_many_statements_for_40_runs_as_for_4(tmp_path):
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    counts = []
    for n in (4, 40):
        trials = log_runs(client, "sqlite", n)
        with Statements() as statements:
            found = read(client, trials)
        assert found == per_run(client, trials) and len(found) == n * len(collect.HISTORY_KEYS) * len(STEPS)
        counts.append(statements.count)
    assert counts[0] == counts[1], counts


def test_an_answer_the_store_cut_off_is_read_again_for_fewer_runs(tmp_path, monkeypatch):
    """With a database's answers cut at 10 points, three runs of 4 points are read again fewer at
    a time, and a run of 12 points alone through its own history."""
    client = MlflowClient(f"sqlite:///{tmp_path / 'mlflow.db'}")
    trials = pd.concat([log_runs(client, "short", 3), log_runs(client, "long", 1, steps=range(12))])
    trials["trial_id"] = [f"t{i}" for i in range(len(trials))]
    monkeypatch.setattr(collect, "DATABASE_BULK", (collect.DATABASE_BULK[0], 10))
    assert read(client, trials) == per_run(client, trials)


def server_requests(log) -> int:
    """Requests a tracking server logged so far (uvicorn's access lines)."""
    return sum('"GET /' in line or '"POST /' in line for line in log.read_text().splitlines())


@pytest.mark.slow
@pytest.mark.parametrize(("auth", "n"), [(False, collect.SERVER_BULK[0] + 5), (True, 3)], ids=["open", "basic-auth"])
def test_a_tracking_servers_histories_take_one_request_per_hundred_runs_and_key(request, auth, n, monkeypatch):
    """Basic-auth checks a password per request (~0.3 s here): three runs show its bulk reads pass."""
    server = request.getfixturevalue("lab_auth_server" if auth else "lab_server")
    if auth:
        monkeypatch.setenv("MLFLOW_TRACKING_USERNAME", LAB_ADMIN["admin"])
        monkeypatch.setenv("MLFLOW_TRACKING_PASSWORD", LAB_ADMIN["password"])
    client = MlflowClient(server.uri)
    trials = log_runs(client, "server", n)
    before = server_requests(server.log)
    found = read(client, trials)
    assert server_requests(server.log) - before == -(-n // collect.SERVER_BULK[0]) * len(collect.HISTORY_KEYS)
    assert found == per_run(client, trials)
