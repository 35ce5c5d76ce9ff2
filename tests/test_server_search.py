"""wam.tracking.server_search against a real `wam server` on PostgreSQL (tests/lab_servers.py): the
parallel, JSON-parsed search must read exactly what MlflowClient's search reads."""

from __future__ import annotations

import uuid

import pytest
from mlflow.entities import Metric, Param, RunTag
from mlflow.tracking import MlflowClient

from wam.tracking import runs as runs_module
from wam.tracking.runs import search_all
from wam.tracking.server_search import PARTITIONS, ServerSearch
from wam.tracking.store import TrackingError, connect

pytestmark = pytest.mark.timeout(300)

TRIAL = "tags.`wam.role` = 'trial'"
RUNS = 23  # more than the partitions: some hold several runs, so some of them page


def _comparable(runs) -> list[dict]:
    return sorted(
        ({"info": dict(r.info), "data": r.data.to_dictionary()} for r in runs), key=lambda d: d["info"]["run_id"]
    )


@pytest.fixture(scope="module")
def experiment(lab_server) -> str:
    """An experiment of RUNS trial runs with params, tags and metrics (an infinite one, steps
    and times of their own), and one run of another role; some runs still RUNNING."""
    client = MlflowClient(lab_server.uri)
    experiment_id = client.create_experiment(f"search-{uuid.uuid4().hex[:8]}")
    for i in range(RUNS):
        run = client.create_run(experiment_id, start_time=1_700_000_000_000 + 1000 * i, tags={"wam.role": "trial"})
        client.log_batch(
            run.info.run_id,
            metrics=[Metric("loss", 1.0 / (i + 1), 1_700_000_000_500 + i, 7), Metric("grad", float("inf"), 5, 3)],
            params=[Param("seed", str(i)), Param("task", "peg_insertion")],
            tags=[RunTag("wam.trial_id", f"t.s{i}")],
        )
        if i % 3:
            client.set_terminated(run.info.run_id, "FINISHED", end_time=1_700_000_100_000 + i)
    client.create_run(experiment_id, tags={"wam.role": "sweep"})
    return experiment_id


def test_a_server_search_reads_every_run_mlflow_client_reads(lab_server, experiment, monkeypatch):
    monkeypatch.setattr(runs_module, "SEARCH_PAGE", 2)  # the partitions page
    theirs = MlflowClient(lab_server.uri).search_runs([experiment], TRIAL, max_results=1000)
    ours = search_all(connect(lab_server.uri), experiment, TRIAL)
    assert len(theirs) == RUNS and len(ours) == RUNS
    assert _comparable(ours) == _comparable(theirs)
    finished = search_all(connect(lab_server.uri), experiment, f"{TRIAL} and attributes.status = 'FINISHED'")
    assert len(finished) == sum(1 for i in range(RUNS) if i % 3)


def test_the_partitions_cover_every_run_id_once():
    run_ids = [uuid.uuid4().hex for _ in range(200)]
    assert sorted(r for digit in PARTITIONS for r in run_ids if r.startswith(digit)) == sorted(run_ids)


def test_a_server_search_refused_names_the_server_and_the_user(lab_auth_server, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_USERNAME", "nobody")
    monkeypatch.setenv("MLFLOW_TRACKING_PASSWORD", "wrong")
    with pytest.raises(TrackingError, match=f"tracking server {lab_auth_server.uri} refused the credentials of user "):
        ServerSearch(lab_auth_server.uri, "0", 500).all(TRIAL)
