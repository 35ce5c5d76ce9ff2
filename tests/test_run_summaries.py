"""The run summaries `wam server` serves (wam.tracking.server_app), against the real PostgreSQL
server of tests/lab_servers.py and a plain `mlflow server`: what the sweep commands read of the
trial runs is the same from the summaries as from a search, a plain server falls back to the
search, and on a basic-auth server the summaries need read permission on the experiment."""

from __future__ import annotations

import base64
import json
import os
import subprocess
import sys
import urllib.error
import urllib.request
import uuid

import pytest
from mlflow.entities import Metric, RunTag
from mlflow.server.auth.client import AuthServiceClient
from mlflow.tracking import MlflowClient

from tests.lab_servers import LAB_ADMIN, _healthy, free_port, stop_group, wait_until
from wam import schema
from wam.tracking.runs import Runs
from wam.tracking.server_app import SUMMARIES_PATH
from wam.tracking.server_search import ServerSearch
from wam.tracking.store import TrackingError, connect

pytestmark = pytest.mark.timeout(300)

STATUSES = ("FINISHED", "FINISHED", "RUNNING", "FAILED")


def _record(uri: str, experiment: str) -> MlflowClient:
    """Trial runs of every status (some with a speed, some with a failure), a deleted trial run,
    a run of another role, and a trial run of another experiment."""
    client = connect(uri)
    experiment_id = client.create_experiment(experiment)
    for i in range(9):
        run = client.create_run(
            experiment_id,
            start_time=1_700_000_000_000 + 1000 * i,
            tags={schema.ROLE: schema.ROLE_TRIAL, schema.CONFIG_HASH: f"hash{i % 7}", schema.TRIAL_ID: f"t.s{i}"},
        )
        run_id, status = run.info.run_id, STATUSES[i % len(STATUSES)]
        tags = [RunTag(schema.DRIVER, f"node{i}:{100 + i}"), RunTag("wam.variant", "vita")]
        if status == "FAILED":
            tags.append(RunTag(schema.FAILURE, f"diverged at step {i}"))
        metrics = [Metric("train/loss", 1.0 / (i + 1), 5, 1)]
        if i % 2:
            metrics += [Metric(schema.STEPS_PER_S, 0.5, 5, 1), Metric(schema.STEPS_PER_S, 1.0 + i, 6, 2)]
        client.log_batch(run_id, metrics=metrics, tags=tags)
        if status != "RUNNING":
            client.set_terminated(run_id, status)
    deleted = client.create_run(experiment_id, tags={schema.ROLE: schema.ROLE_TRIAL, schema.CONFIG_HASH: "gone"})
    client.set_terminated(deleted.info.run_id, "FINISHED")
    client.delete_run(deleted.info.run_id)
    client.create_run(experiment_id, tags={schema.ROLE: schema.ROLE_SWEEP, schema.CONFIG_HASH: "parent"})
    other = client.create_experiment(f"{experiment}-other")
    client.create_run(other, tags={schema.ROLE: schema.ROLE_TRIAL, schema.CONFIG_HASH: "elsewhere"})
    return client


def _searched(runs: Runs, status: str | None, monkeypatch) -> list:
    """What trial_runs reads through a search for whole runs (as from a server without summaries)."""
    with monkeypatch.context() as patch:
        patch.setattr(Runs, "_trial_summaries", lambda self, status: None)
        return runs.trial_runs(status)


def test_the_summaries_read_what_a_search_reads_of_the_trial_runs(lab_server, monkeypatch):
    name = f"summaries-{uuid.uuid4().hex[:8]}"
    _record(lab_server.uri, name)
    runs = Runs(lab_server.uri, name)
    assert runs._trial_summaries(None) is not None  # served by `wam server`
    every = runs.trial_runs()
    assert every == _searched(runs, None, monkeypatch)
    assert [r.metrics for r in every] == [r.metrics for r in _searched(runs, None, monkeypatch)]
    assert sorted(r.config_hash for r in every) == sorted(f"hash{i % 7}" for i in range(9))  # not the deleted one
    assert [r.trial_id for r in every] == [f"t.s{i}" for i in reversed(range(9))]  # newest first
    assert {r.trial_id: r.metrics for r in every if r.metrics} == {
        f"t.s{i}": {schema.STEPS_PER_S: 1.0 + i} for i in (1, 3, 5, 7)
    }
    assert {r.trial_id: r.failure for r in every if r.failure} == {
        "t.s3": "diverged at step 3",
        "t.s7": "diverged at step 7",
    }
    finished = runs.trial_runs("FINISHED")
    assert finished == _searched(runs, "FINISHED", monkeypatch)
    assert {r.status for r in finished} == {"FINISHED"} and len(finished) == 5


def test_an_embedded_store_reads_the_summaries_from_its_database(tmp_path, monkeypatch):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    _record(uri, "local")
    runs = Runs(uri, "local")
    assert runs._trial_summaries(None) is not None
    assert runs.trial_runs() == _searched(runs, None, monkeypatch)
    assert runs.trial_runs("FAILED") == _searched(runs, "FAILED", monkeypatch)
    assert [r.metrics for r in runs.trial_runs()] == [r.metrics for r in _searched(runs, None, monkeypatch)]


def _post(uri: str, body: object, login: str | None = None) -> tuple[int, dict]:
    headers = {"Content-Type": "application/json"}
    if login is not None:
        headers["Authorization"] = "Basic " + base64.b64encode(login.encode()).decode()
    request = urllib.request.Request(uri + SUMMARIES_PATH, json.dumps(body).encode(), headers, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=30) as answer:
            return answer.status, json.load(answer)
    except urllib.error.HTTPError as error:
        text = error.read().decode()
        return error.code, json.loads(text) if text.startswith("{") else {"message": text}


@pytest.mark.parametrize(
    ("body", "names"),
    [
        ([], "a JSON object"),
        ({"experiment_id": "1; drop table runs"}, "experiment_id"),
        ({"experiment_id": "1", "status": 3}, "status"),
        ({"experiment_id": "1", "match_tags": {"wam.role": 1}}, "match_tags"),
        ({"experiment_id": "1", "tags": "wam.config_hash"}, "tags and metrics"),
    ],
)
def test_a_malformed_summaries_request_is_refused_naming_the_key(lab_server, body, names):
    status, answer = _post(lab_server.uri, body)
    assert status == 400 and names in answer["message"]


def test_a_plain_mlflow_server_is_read_through_the_search(tmp_path, monkeypatch):
    port = free_port()
    uri = f"http://127.0.0.1:{port}"
    log = tmp_path / "mlflow.log"
    argv = [sys.executable, "-m", "mlflow", "server", "--backend-store-uri", f"sqlite:///{tmp_path / 'm.db'}"]
    argv += ["--port", str(port), "--workers", "1", "--artifacts-destination", str(tmp_path / "artifacts")]
    env = {**os.environ, "MLFLOW_SERVER_ENABLE_JOB_EXECUTION": "false"}
    with open(log, "w") as out:
        server = subprocess.Popen(
            argv, stdout=out, stderr=subprocess.STDOUT, cwd=tmp_path, env=env, start_new_session=True
        )
    try:
        wait_until(lambda: _healthy(uri), f"mlflow server on {uri}", 120, server, log)
        _record(uri, "plain")
        runs = Runs(uri, "plain")
        assert ServerSearch(uri, runs.experiment_id, 500).summaries({}, None, [], []) is None
        assert runs.trial_runs() == _searched(runs, None, monkeypatch)
        assert len(runs.trial_runs("FINISHED")) == 5
    finally:
        stop_group(server)


def test_the_summaries_of_an_experiment_need_read_permission_on_it(lab_auth_server, monkeypatch):
    server = lab_auth_server
    owner, stranger = f"owner-{uuid.uuid4().hex[:6]}", f"stranger-{uuid.uuid4().hex[:6]}"
    server.create_user(owner, "owner-password-1")
    server.create_user(stranger, "stranger-password-1")
    name = f"private-{uuid.uuid4().hex[:8]}"
    monkeypatch.setenv("MLFLOW_TRACKING_USERNAME", owner)
    monkeypatch.setenv("MLFLOW_TRACKING_PASSWORD", "owner-password-1")
    _record(server.uri, name)
    runs = Runs(server.uri, name)
    assert len(runs.trial_runs()) == 9
    with monkeypatch.context() as admin:
        admin.setenv("MLFLOW_TRACKING_USERNAME", LAB_ADMIN["admin"])
        admin.setenv("MLFLOW_TRACKING_PASSWORD", LAB_ADMIN["password"])
        AuthServiceClient(server.uri).grant_user_permission(stranger, "experiment", runs.experiment_id, "DENY")
    status, _ = _post(server.uri, {"experiment_id": runs.experiment_id}, f"{stranger}:stranger-password-1")
    assert status == 403
    status, answer = _post(server.uri, {"experiment_id": runs.experiment_id}, f"{owner}:owner-password-1")
    assert status == 200 and len(answer["runs"]) == 10  # every active run (9 trials, 1 sweep): no tag asked to match
    monkeypatch.setenv("MLFLOW_TRACKING_USERNAME", stranger)
    monkeypatch.setenv("MLFLOW_TRACKING_PASSWORD", "stranger-password-1")
    with pytest.raises(TrackingError, match=stranger):
        ServerSearch(server.uri, runs.experiment_id, 500).summaries({}, None, [], [])
