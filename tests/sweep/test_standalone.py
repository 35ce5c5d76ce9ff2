"""A stand-alone `wam train --tracking-uri` run (wam.tracking.standalone), on a real sqlite store:
one trial run in the sweep schema, its metrics as logged, its deployable checkpoint, and how it
ends (finished, failed, interrupted)."""

from __future__ import annotations

import pytest
from mlflow.tracking import MlflowClient

from wam import schema
from wam.config import config_hash
from wam.configure import load_config
from wam.tracking.standalone import MlflowTrialLogger
from wam.train import TrialResult


@pytest.fixture
def logger(store):
    return MlflowTrialLogger(store, "solo", load_config("cpu_small"), "my-run")


def test_a_finished_run_holds_its_tags_metrics_and_deployable(tmp_path, store, logger):
    config = load_config("cpu_small")
    logger.on_metrics(5, {"train/loss": 0.5})
    logger.on_metrics(6, {})  # nothing to log: no write
    logger.on_metrics(10, {"train/loss": 0.25})
    deployable = tmp_path / "best.pt"
    deployable.write_bytes(b"weights")
    logger.close(TrialResult(10, 0.5, 0.5, deployable, deployable, {}))
    client = MlflowClient(store)
    run = client.get_run(logger.run_id)
    tags = run.data.tags
    assert run.info.status == "FINISHED" and schema.FAILURE not in tags
    assert tags[schema.ROLE] == schema.ROLE_TRIAL and tags[schema.RUN_NAME] == "my-run"
    assert tags[schema.CONFIG_HASH] == config_hash(config) and schema.PARENT_RUN not in tags
    assert [(m.step, m.value) for m in client.get_metric_history(logger.run_id, "train/loss")] == [(5, 0.5), (10, 0.25)]
    assert [a.path for a in client.list_artifacts(logger.run_id, "checkpoints")] == ["checkpoints/best.pt"]
    assert run.data.params == {k: str(v) for k, v in config.flat().items()}


@pytest.mark.parametrize(
    ("error", "status", "reason"),
    [
        (ValueError("bad batch"), "FAILED", "exception: ValueError: bad batch"),
        (KeyboardInterrupt(), "KILLED", "interrupted: wam train was stopped; re-run to resume"),
    ],
    ids=["failed", "interrupted"],
)
def test_a_run_that_did_not_finish_says_why(store, logger, error, status, reason):
    logger.close(None, error)
    run = MlflowClient(store).get_run(logger.run_id)
    assert run.info.status == status and run.data.tags[schema.FAILURE] == reason
    assert MlflowClient(store).list_artifacts(logger.run_id, "checkpoints") == []


def test_a_failure_reason_is_at_most_2000_characters(store, logger):
    logger.close(None, RuntimeError("x" * 5000))
    assert len(MlflowClient(store).get_run(logger.run_id).data.tags[schema.FAILURE]) == 2000
